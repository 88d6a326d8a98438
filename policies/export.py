"""Export a trained SB3 PPO or SAC actor to TorchScript or ONNX, for a robot runtime without
stable-baselines3.

::

    python -m policies.export --model runs/ppo-trot/model.zip --out runs/ppo-trot/policy.pt
        [--vecnormalize PATH]
    python -m policies.export --model runs/ppo-trot/model.zip --out runs/ppo-trot/policy.onnx

An ``--out`` ending in ``.onnx`` writes ONNX (opset 17, input ``observation``, output ``action``,
the batch dimension dynamic; run it with onnxruntime), anything else TorchScript.

The exported module maps a batch of raw observations (B, 68) float32 to the deterministic action
(B, 17) float32 in [-1, 1], as ``model.predict(obs, deterministic=True)`` computes it: for PPO the
Gaussian policy's mean, clipped to the action space; for SAC the tanh of the squashed Gaussian's
mean, scaled from [-1, 1] to the action space (gSDE or not). If the model was trained with
observation normalisation (``vecnormalize.pkl`` beside ``model.zip``, or
``<algo>_vecnormalize_<N>_steps.pkl`` beside a checkpoint ``<algo>_<N>_steps.zip``, with
``norm_obs``), the normalisation ``clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs)`` is
part of the module, computed in float64 as SB3 does.

Load a TorchScript file with :func:`load_policy` or ``torch.jit.load(path)`` (libtorch in C++ as
well), an ONNX file with :func:`load_onnx_policy` or any ONNX runtime; ``policy.json`` in the
TorchScript file's extra files (in the ONNX model's metadata) holds the observation and action
sizes, the action bounds, whether observations are normalised, the source model and what the model
was trained on (``training``: the env id, task, backend, action parameterisation and algorithm
``python -m train`` stores in the zip, or null).

Bad input (a missing ``--model``, a file that is not a stable-baselines3 PPO or SAC zip, unreadable or
mismatched ``--vecnormalize`` statistics, an ``--out`` that is a folder or the model itself) exits
with status 2 and a one-line message on stderr; the module is written to a temporary file and
renamed, so nothing is left half-written.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import pickle
import re
import sys
import warnings
import zipfile
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from rfmpc.errors import ConfigError

VECNORMALIZE_NAME = "vecnormalize.pkl"
METADATA_NAME = "policy.json"
TRAINING_METADATA_ATTRIBUTE = "panther_metadata"
"""Attribute of an SB3 model (saved in its zip's ``data``) with what ``python -m train`` trained it on."""
SB3_POLICY_MODULES = {
    "stable_baselines3.common.policies": "PPO",
    "stable_baselines3.sac.policies": "SAC",
}
"""The SB3 algorithm of a saved model, by the module of its policy class (the zip's ``data`` names it):
PPO's ``ActorCriticPolicy`` and SAC's ``SACPolicy``."""
KNOWN_MODELS = " or ".join(sorted(set(SB3_POLICY_MODULES.values())))
CHECKPOINT_PATTERN = re.compile(r"(\w+?)_(\d+)_steps\.zip")
"""SB3's ``CheckpointCallback`` names, ``<prefix>_<N>_steps.zip`` (``python -m train``: the algorithm)."""


class PolicyFileError(ConfigError):
    """A policy file (SB3 zip, VecNormalize statistics) is missing, unreadable or of the wrong kind.

    A ``ValueError`` with a one-line message naming the path as the user gave it.
    """


def one_line(message: object) -> str:
    """``message`` as a single line (runs of whitespace, newlines included, become one space)."""
    return " ".join(str(message).split())


class OneLineArgumentParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr, ``PROG: error: MESSAGE``, exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


def resolve_model_path(path: str | os.PathLike) -> Path:
    """The SB3 zip ``path`` names: ``path`` itself, or ``path + ".zip"`` (SB3's own convention).

    Raises:
        PolicyFileError: neither is a file (the message names ``path`` as given).
    """
    given = Path(path)
    if given.is_file():
        return given
    with_suffix = Path(f"{os.fspath(path)}.zip")
    if given.suffix != ".zip" and with_suffix.is_file():
        return with_suffix
    if given.is_dir():
        raise PolicyFileError(f"{os.fspath(path)} is a directory, not a stable-baselines3 PPO zip")
    raise PolicyFileError(f"{os.fspath(path)} does not exist")


def load_sb3_model(path: str | os.PathLike):
    """The SB3 PPO or SAC model saved at ``path`` (see :func:`resolve_model_path`), on the CPU, without
    an env; which algorithm it is comes from the zip (:data:`SB3_POLICY_MODULES`).

    Raises:
        PolicyFileError: a missing file, or one that is not a stable-baselines3 PPO or SAC zip.
    """
    import stable_baselines3

    resolved = resolve_model_path(path)
    shown = os.fspath(path)
    not_a_model = f"{shown} is not a stable-baselines3 {KNOWN_MODELS} zip"
    try:
        with zipfile.ZipFile(resolved) as archive:
            names = set(archive.namelist())
            data = json.loads(archive.read("data")) if "data" in names else None
    except (zipfile.BadZipFile, OSError):
        raise PolicyFileError(f"{not_a_model} (not a zip file)") from None
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise PolicyFileError(f"{not_a_model} (its 'data' is not JSON)") from None
    if data is None or "policy.pth" not in names:
        raise PolicyFileError(f"{not_a_model} (no 'data' and 'policy.pth' in it)")
    policy_module = (data.get("policy_class") or {}).get("__module__") if isinstance(data, dict) else None
    if policy_module not in SB3_POLICY_MODULES:
        raise PolicyFileError(f"{not_a_model} (its policy class comes from {policy_module!r})")
    algorithm = getattr(stable_baselines3, SB3_POLICY_MODULES[policy_module])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. SB3's version-mismatch notes
            return algorithm.load(resolved, device="cpu")
    except Exception as error:  # whatever SB3 or cloudpickle raise on a foreign zip
        raise PolicyFileError(
            f"{shown} is not a loadable stable-baselines3 {algorithm.__name__} zip "
            f"({type(error).__name__}: {one_line(error)})"
        ) from None


@contextmanager
def _torchscript_deprecation_silenced():
    """torch >= 2.10 marks ``torch.jit`` deprecated (in favour of ``torch.export``); TorchScript is
    still what a libtorch runtime loads, so its DeprecationWarnings are silenced here only."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, message=r".*torch\.jit")
        yield


def load_policy(path: str | os.PathLike) -> tuple[torch.jit.ScriptModule, dict]:
    """Load an exported policy: (module, metadata of ``policy.json``) - no stable-baselines3 needed."""
    extra = {METADATA_NAME: ""}
    with _torchscript_deprecation_silenced():
        module = torch.jit.load(os.fspath(path), map_location="cpu", _extra_files=extra)
    return module, json.loads(extra[METADATA_NAME])


def checkpoint_companion_path(model_path: str | os.PathLike, kind: str, final_name: str) -> Path:
    """A file SB3 saves with a model: ``final_name`` beside ``model.zip``, or
    ``<prefix>_<kind>_<N>_steps.pkl`` beside the checkpoint ``<prefix>_<N>_steps.zip`` (as SB3's
    ``CheckpointCallback`` names them; the file may not exist).

    Args:
        model_path: ``model.zip`` or a checkpoint.
        kind: ``"vecnormalize"`` or ``"replay_buffer"``.
        final_name: the file's name beside a model that is not a checkpoint.
    """
    path = Path(model_path)
    match = CHECKPOINT_PATTERN.fullmatch(path.name)
    if match:
        return path.with_name(f"{match.group(1)}_{kind}_{match.group(2)}_steps.pkl")
    return path.with_name(final_name)


def vecnormalize_path_for(model_path: str | os.PathLike) -> Path:
    """The VecNormalize statistics saved with a model: ``vecnormalize.pkl`` beside ``model.zip``, or
    ``<prefix>_vecnormalize_<N>_steps.pkl`` beside the checkpoint ``<prefix>_<N>_steps.zip`` (may not
    exist)."""
    return checkpoint_companion_path(model_path, "vecnormalize", VECNORMALIZE_NAME)


class DeterministicActor(nn.Module):
    """obs (B, n_obs) float32 -> the deterministic action of an SB3 policy, within the action bounds.

    PPO (``ActorCriticPolicy``): ``clip(action_net(policy_net(features(normalise(obs)))), low, high)``.
    SAC (``SACPolicy``): ``low + (tanh(mu(latent_pi(features(normalise(obs))))) + 1) (high - low) / 2``
    (SB3's ``unscale_action`` of the squashed mean).

    Args:
        policy: an SB3 ``ActorCriticPolicy`` with a diagonal Gaussian, or a ``SACPolicy``, over a Box
            action space (its layers are copied, so later training does not change this module).
        obs_mean, obs_var: (n_obs,) running statistics of VecNormalize, or None for raw observations.
        clip_obs: the normalised observations are clipped to +-clip_obs.
        epsilon: added to the variance before the square root.
    """

    def __init__(
        self,
        policy,
        obs_mean: np.ndarray | None = None,
        obs_var: np.ndarray | None = None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
    ) -> None:
        super().__init__()
        if not isinstance(policy.action_space, spaces.Box):
            raise ValueError(f"only Box action spaces are supported, got {policy.action_space}")
        self.mean_net, self.squash = _mean_action_net(policy)
        space = policy.action_space
        self.register_buffer("low", torch.as_tensor(np.asarray(space.low), dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(np.asarray(space.high), dtype=torch.float32))
        self.normalize = obs_mean is not None
        n_obs = int(np.prod(policy.observation_space.shape))
        mean = np.zeros(n_obs) if obs_mean is None else np.asarray(obs_mean, dtype=np.float64)
        var = np.ones(n_obs) if obs_var is None else np.asarray(obs_var, dtype=np.float64)
        self.register_buffer("obs_mean", torch.as_tensor(mean, dtype=torch.float64))
        self.register_buffer("obs_scale", torch.as_tensor(np.sqrt(var + epsilon), dtype=torch.float64))
        self.clip_obs = float(clip_obs)
        self.eval()

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, n_obs) float32 raw observations -> (B, n_act) float32 actions within the bounds."""
        if self.normalize:
            scaled = (obs.to(torch.float64) - self.obs_mean) / self.obs_scale
            obs = torch.clamp(scaled, -self.clip_obs, self.clip_obs).to(torch.float32)
        mean = self.mean_net(obs)
        if self.squash:
            return self.low + 0.5 * (torch.tanh(mean) + 1.0) * (self.high - self.low)
        return torch.maximum(torch.minimum(mean, self.high), self.low)


def _mean_action_net(policy) -> tuple[nn.Sequential, bool]:
    """Copies of the layers from an observation to the policy's mean action (before the bounds), and
    whether that mean is squashed by tanh (SAC) rather than clipped (PPO).

    Raises:
        ValueError: a PPO policy with gSDE or squashing, or a policy of another algorithm.
    """
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy

    if isinstance(policy, SACPolicy):
        actor = policy.actor  # with gSDE too: mu then ends in a Hardtanh, as SB3 computes the mean
        layers = (actor.features_extractor, actor.latent_pi, actor.mu)
        return nn.Sequential(*(copy.deepcopy(layer) for layer in layers)), True
    if not isinstance(policy, ActorCriticPolicy):
        raise ValueError(f"only PPO and SAC policies are supported, got {type(policy).__name__}")
    if getattr(policy, "use_sde", False) or getattr(policy, "squash_output", False):
        raise ValueError("gSDE / squashed PPO policies are not supported: export a plain Gaussian MlpPolicy")
    layers = (policy.pi_features_extractor, policy.mlp_extractor.policy_net, policy.action_net)
    return nn.Sequential(*(copy.deepcopy(layer) for layer in layers)), False


def load_obs_statistics(
    path: str | os.PathLike | None, n_obs: int | None = None
) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """(mean, var, clip_obs, epsilon) of a saved VecNormalize that normalises observations, else None
    (also when ``path`` is None or does not exist).

    Args:
        path: a ``VecNormalize.save`` pickle.
        n_obs: if given, the statistics must be for this many observation entries.

    Raises:
        PolicyFileError: the file is not a readable VecNormalize, or its statistics have the wrong size.
    """
    if path is None or not Path(path).exists():
        return None
    shown = os.fspath(path)
    try:
        with open(path, "rb") as f:
            stats = pickle.load(f)  # a VecNormalize without its venv (SB3's own save format)
        norm_obs = bool(stats.norm_obs)
        if not norm_obs:
            return None
        mean, var = (
            np.asarray(stats.obs_rms.mean, dtype=np.float64),
            np.asarray(stats.obs_rms.var, dtype=np.float64),
        )
        clip_obs, epsilon = float(stats.clip_obs), float(stats.epsilon)
    except Exception as error:  # unpickling arbitrary bytes raises anything
        raise PolicyFileError(
            f"{shown} is not readable VecNormalize statistics ({type(error).__name__}: {one_line(error)})"
        ) from None
    if mean.shape != var.shape or mean.ndim != 1 or (n_obs is not None and mean.size != n_obs):
        expected = f"({n_obs},)" if n_obs is not None else "matching 1-D"
        raise PolicyFileError(f"{shown} holds statistics of shape {mean.shape}, the model needs {expected}")
    return mean, var, clip_obs, epsilon


def actor_module(model, vecnormalize_path: str | os.PathLike | None = None) -> DeterministicActor:
    """The deterministic actor of an SB3 model (with the observation statistics, if they normalise)."""
    stats = load_obs_statistics(vecnormalize_path, int(np.prod(model.observation_space.shape)))
    if stats is None:
        return DeterministicActor(model.policy)
    mean, var, clip_obs, epsilon = stats
    return DeterministicActor(model.policy, mean, var, clip_obs, epsilon)


def export_policy(
    model_path: str | os.PathLike,
    out_path: str | os.PathLike,
    vecnormalize_path: str | os.PathLike | None = None,
) -> torch.jit.ScriptModule:
    """Trace the deterministic actor of the PPO or SAC model at ``model_path`` and save it to ``out_path``.

    Args:
        model_path: an SB3 PPO or SAC ``.zip`` (or the path without ``.zip``, as SB3 accepts).
        out_path: the TorchScript file to write (parent folders are created); written to a temporary
            file beside it and renamed, so a failure leaves no partial file.
        vecnormalize_path: VecNormalize statistics; default :func:`vecnormalize_path_for` the model
            (used only if it exists and normalises observations).

    Returns:
        The traced module (as saved).

    Raises:
        PolicyFileError: the model or the statistics are missing (an explicit ``vecnormalize_path``
            must exist) or unreadable.
        ValueError: the policy is not a plain Gaussian MLP (PPO) or a SAC actor over a Box action space.
    """
    model = load_sb3_model(model_path)
    if vecnormalize_path is None:
        vecnormalize_path = vecnormalize_path_for(resolve_model_path(model_path))
    elif not Path(vecnormalize_path).is_file():
        raise PolicyFileError(f"{os.fspath(vecnormalize_path)} does not exist")
    actor = actor_module(model, vecnormalize_path)
    n_obs = int(np.prod(model.observation_space.shape))
    example = torch.as_tensor(
        np.stack([model.observation_space.sample() for _ in range(4)]).reshape(4, n_obs), dtype=torch.float32
    )
    with torch.no_grad(), _torchscript_deprecation_silenced():
        traced = torch.jit.trace(actor, example)
    metadata = {
        "source_model": os.fspath(model_path),
        "observation_size": n_obs,
        "action_size": int(np.prod(model.action_space.shape)),
        "action_low": np.asarray(model.action_space.low).tolist(),
        "action_high": np.asarray(model.action_space.high).tolist(),
        "normalizes_observations": bool(actor.normalize),
        "training": _jsonable_metadata(getattr(model, TRAINING_METADATA_ATTRIBUTE, None)),
        "input": "(B, observation_size) float32 raw observations",
        "output": "(B, action_size) float32 deterministic action within the bounds "
        + ("(tanh of the mean, scaled)" if actor.squash else "(mean, clipped)"),
    }
    out = Path(out_path)
    created = _missing_parents(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.{os.getpid()}.partial")
    try:
        if out.suffix == ".onnx":
            _save_onnx(actor, example, partial, metadata)
        else:
            with _torchscript_deprecation_silenced():
                torch.jit.save(traced, str(partial), _extra_files={METADATA_NAME: json.dumps(metadata)})
        os.replace(partial, out)
    except BaseException:
        partial.unlink(missing_ok=True)
        for folder in created:  # innermost first; only the folders made here, and only if empty
            try:
                folder.rmdir()
            except OSError:
                break
        raise
    return traced


def _save_onnx(actor: DeterministicActor, example: torch.Tensor, path: Path, metadata: dict) -> None:
    """The actor as ONNX at ``path`` (the batch dimension dynamic), ``metadata`` as the model's
    ``policy.json`` metadata entry."""
    import onnx

    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript-based exporter
        torch.onnx.export(
            actor, (example,), str(path), input_names=["observation"], output_names=["action"],
            dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}}, opset_version=17,
            dynamo=False,
        )  # fmt: skip
    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    entry.key, entry.value = METADATA_NAME, json.dumps(metadata)
    onnx.save(model, str(path))


def load_onnx_policy(path: str | os.PathLike):
    """An ONNX file written by :func:`export_policy`: (``policy(obs) -> action`` on (B, n_obs)
    float32 arrays through onnxruntime, its metadata dict)."""
    import onnxruntime

    session = onnxruntime.InferenceSession(os.fspath(path), providers=["CPUExecutionProvider"])
    metadata = json.loads(session.get_modelmeta().custom_metadata_map[METADATA_NAME])

    def policy(obs: np.ndarray) -> np.ndarray:
        return session.run(None, {"observation": np.asarray(obs, dtype=np.float32)})[0]

    return policy, metadata


def _jsonable_metadata(value):
    """``value`` if it is JSON-serialisable (the training metadata of a zip), else None."""
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return None
    return value


def _missing_parents(path: Path) -> list[Path]:
    """The ancestors of ``path`` that do not exist yet, innermost first."""
    missing = []
    for parent in path.absolute().parents:
        if parent.exists():
            break
        missing.append(parent)
    return missing


def check_output_file(path: str | os.PathLike, option: str = "--out") -> Path:
    """``path`` as a file to write: not empty, not a directory, its nearest existing ancestor a
    writable directory. Returns it as a Path.

    Raises:
        ConfigError: with a one-line message naming ``option``.
    """
    text = os.fspath(path)
    if not text.strip():
        raise ConfigError(f"{option} must not be empty")
    out = Path(text)
    if out.is_dir() or text.endswith(("/", os.sep)):
        raise ConfigError(
            f"{option} {text} is a directory; give a file path (e.g. {text.rstrip('/')}/policy.pt)"
        )
    check_creatable_parent(out, option)
    return out


def check_creatable_parent(path: Path, option: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable directory (so ``mkdir -p`` works).

    Raises:
        ConfigError: an ancestor is a file, or the directory is not writable.
    """
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(f"{option} {os.fspath(path)}: {parent} is a file, not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ConfigError(f"{option} {os.fspath(path)}: {parent} is not writable")
            return


def build_parser() -> OneLineArgumentParser:
    """The command-line interface (see the module docstring)."""
    p = OneLineArgumentParser(prog="python -m policies.export", description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="an SB3 PPO or SAC .zip")
    p.add_argument("--out", required=True, help="file to write: DIR/policy.pt (TorchScript), DIR/policy.onnx")
    p.add_argument("--vecnormalize", default=None, help="VecNormalize .pkl (default: the one beside --model)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m policies.export``; returns the exit status (bad input: SystemExit 2)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        out = check_output_file(args.out)
        try:
            model_path = resolve_model_path(args.model)
            model = load_sb3_model(model_path)  # a foreign file fails here, before anything is written
        except PolicyFileError as error:
            raise PolicyFileError(f"--model {error}") from None
        if out.exists() and out.resolve() == model_path.resolve():
            raise ConfigError(f"--out {args.out} is the --model file; give another path")
        if args.vecnormalize is not None:
            if not Path(args.vecnormalize).is_file():
                raise PolicyFileError(f"--vecnormalize {args.vecnormalize} does not exist")
            try:
                load_obs_statistics(args.vecnormalize, int(np.prod(model.observation_space.shape)))
            except PolicyFileError as error:
                raise PolicyFileError(f"--vecnormalize {error}") from None
        export_policy(args.model, out, args.vecnormalize)
    except ValueError as error:  # PolicyFileError, ConfigError, an unsupported policy
        parser.error(str(error))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
