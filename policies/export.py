"""Export a trained SB3 PPO actor to TorchScript, for a robot runtime without stable-baselines3.

::

    python -m policies.export --model runs/ppo-trot/model.zip --out runs/ppo-trot/policy.pt
        [--vecnormalize PATH]

The exported module maps a batch of raw observations (B, 68) float32 to the deterministic action
(B, 17) float32 in [-1, 1]: the Gaussian policy's mean, clipped to the action space exactly as
``model.predict(obs, deterministic=True)`` does. If the model was trained with observation
normalisation (``vecnormalize.pkl`` beside ``model.zip``, or ``ppo_vecnormalize_<N>_steps.pkl``
beside a checkpoint, with ``norm_obs``), the normalisation ``clip((obs - mean) / sqrt(var + eps),
-clip_obs, clip_obs)`` is part of the module, computed in float64 as SB3 does.

Load it with :func:`load_policy` or ``torch.jit.load(path)`` (libtorch in C++ as well);
``policy.json`` in its extra files holds the observation and action sizes, the action bounds, whether
observations are normalised, and the source model.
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
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch
from torch import nn

CHECKPOINT_PREFIX = "ppo"
VECNORMALIZE_NAME = "vecnormalize.pkl"
METADATA_NAME = "policy.json"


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


def vecnormalize_path_for(model_path: str | os.PathLike) -> Path:
    """The VecNormalize statistics saved with a model: ``vecnormalize.pkl`` beside ``model.zip``, or
    ``ppo_vecnormalize_<N>_steps.pkl`` beside the checkpoint ``ppo_<N>_steps.zip`` (may not exist)."""
    path = Path(model_path)
    match = re.fullmatch(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip", path.name)
    if match:
        return path.with_name(f"{CHECKPOINT_PREFIX}_vecnormalize_{match.group(1)}_steps.pkl")
    return path.with_name(VECNORMALIZE_NAME)


class DeterministicActor(nn.Module):
    """obs (B, n_obs) float32 -> clip(action_net(policy_net(features(normalise(obs)))), low, high).

    Args:
        policy: an SB3 ``ActorCriticPolicy`` with a diagonal Gaussian over a Box action space (its
            layers are copied, so later training does not change this module).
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
        if getattr(policy, "use_sde", False) or getattr(policy, "squash_output", False):
            raise ValueError("gSDE / squashed policies are not supported: export a plain Gaussian MlpPolicy")
        self.features = copy.deepcopy(policy.pi_features_extractor)
        self.policy_net = copy.deepcopy(policy.mlp_extractor.policy_net)
        self.action_net = copy.deepcopy(policy.action_net)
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
        latent = self.policy_net(self.features(obs))
        return torch.maximum(torch.minimum(self.action_net(latent), self.high), self.low)


def load_obs_statistics(path: str | os.PathLike | None) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """(mean, var, clip_obs, epsilon) of a saved VecNormalize that normalises observations, else None."""
    if path is None or not Path(path).exists():
        return None
    with open(path, "rb") as f:
        stats = pickle.load(f)  # a VecNormalize without its venv (SB3's own save format)
    if not stats.norm_obs:
        return None
    return stats.obs_rms.mean, stats.obs_rms.var, float(stats.clip_obs), float(stats.epsilon)


def actor_module(model, vecnormalize_path: str | os.PathLike | None = None) -> DeterministicActor:
    """The deterministic actor of an SB3 model (with the observation statistics, if they normalise)."""
    stats = load_obs_statistics(vecnormalize_path)
    if stats is None:
        return DeterministicActor(model.policy)
    mean, var, clip_obs, epsilon = stats
    return DeterministicActor(model.policy, mean, var, clip_obs, epsilon)


def export_policy(
    model_path: str | os.PathLike,
    out_path: str | os.PathLike,
    vecnormalize_path: str | os.PathLike | None = None,
) -> torch.jit.ScriptModule:
    """Trace the deterministic actor of the PPO model at ``model_path`` and save it to ``out_path``.

    Args:
        model_path: an SB3 PPO ``.zip``.
        out_path: the TorchScript file to write (parent folders are created).
        vecnormalize_path: VecNormalize statistics; default :func:`vecnormalize_path_for` the model
            (used only if it exists and normalises observations).

    Returns:
        The traced module (as saved).
    """
    from stable_baselines3 import PPO

    if vecnormalize_path is None:
        vecnormalize_path = vecnormalize_path_for(model_path)
    model = PPO.load(model_path, device="cpu")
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
        "input": "(B, observation_size) float32 raw observations",
        "output": "(B, action_size) float32 deterministic action (mean, clipped to the bounds)",
    }
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _torchscript_deprecation_silenced():
        torch.jit.save(traced, str(out), _extra_files={METADATA_NAME: json.dumps(metadata)})
    return traced


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m policies.export``; returns the exit status."""
    p = argparse.ArgumentParser(prog="python -m policies.export", description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="an SB3 PPO .zip")
    p.add_argument("--out", required=True, help="TorchScript file to write (e.g. DIR/policy.pt)")
    p.add_argument("--vecnormalize", default=None, help="VecNormalize .pkl (default: the one beside --model)")
    args = p.parse_args(argv)
    export_policy(args.model, args.out, args.vecnormalize)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
