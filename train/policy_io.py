"""Load a trained PPO or SAC policy for an environment, refusing one that was trained for something else.

::

    from train.policy_io import PolicyFileError, PolicyMismatchError, load_policy

    policy = load_policy("runs/ppo-trot/model.zip", env)  # obs -> deterministic action
    action = policy(obs)

**What a saved model carries.** ``python -m train`` (:mod:`train.run`) stores, with every model it
saves (``model.zip`` and the checkpoints), the metadata of :func:`policy_metadata`: the env id,
task, backend, action parameterisation name (``env.unwrapped.action.name``, see
:mod:`policies.actions`) and the observation / action space shapes, and the algorithm
(``algorithm``: ``ppo`` or ``sac``). They live in the SB3 zip (the model attribute
:data:`policies.export.TRAINING_METADATA_ATTRIBUTE`, in the zip's ``data``) and, for ``model.zip``,
in the sidecar ``model.meta.json`` (:func:`metadata_path_for`) for people and tools without SB3.

**What** :func:`load_policy` **checks** (:func:`check_policy_matches`):

* the model's observation space has the env's shape, its action space is a Box of the env's shape
  and bounds (always; SB3 stores both spaces in the zip);
* if the model has metadata: the env id is the env's (``env.spec.id``; the task name when the env
  has no spec) - a Trot-v0 policy is refused on Pose-v0 although the spaces agree - and the action
  parameterisation is the env's.

The backend is *not* checked: training on the fast ``srb`` plant and evaluating on ``pybullet`` is
the intended use. Observation statistics (``vecnormalize.pkl`` beside ``model.zip``, or
``<algo>_vecnormalize_<N>_steps.pkl`` beside a checkpoint, see
:func:`policies.export.vecnormalize_path_for`) are applied when they normalise observations.

Errors are one-line ``ValueError`` s: :class:`PolicyFileError` (missing file, not an SB3 PPO or SAC zip,
unreadable metadata or statistics) and :class:`PolicyMismatchError` (trained for another env or
action parameterisation, or other spaces). Both derive from :class:`rfmpc.errors.ConfigError`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from policies.export import (
    TRAINING_METADATA_ATTRIBUTE,
    PolicyFileError,
    load_obs_statistics,
    load_sb3_model,
    resolve_model_path,
    vecnormalize_path_for,
)
from rfmpc.errors import ConfigError

__all__ = [
    "METADATA_FORMAT",
    "METADATA_SUFFIX",
    "PolicyFileError",
    "PolicyMismatchError",
    "check_policy_matches",
    "load_model",
    "load_policy",
    "metadata_path_for",
    "policy_metadata",
    "read_metadata",
    "trained_action",
    "write_metadata",
]

METADATA_SUFFIX = ".meta.json"
"""Sidecar of a saved model: ``model.zip`` -> ``model.meta.json``."""
METADATA_FORMAT = 1
"""Version of the metadata layout (the ``format`` entry)."""


class PolicyMismatchError(ConfigError):
    """A policy does not fit an environment: other spaces, env id or action parameterisation.

    A ``ValueError`` with a one-line message.
    """


def policy_metadata(env: gymnasium.Env, env_id: str | None = None) -> dict[str, Any]:
    """What a model trained on ``env`` records: ``format``, ``env_id``, ``task``, ``backend``,
    ``action`` (the parameterisation's name), ``observation_shape`` and ``action_shape``.

    Args:
        env: the training environment (any wrapper of a Panther env; a plain Gymnasium env gives
            None for what it lacks).
        env_id: the registered id; default ``env.spec.id``.
    """
    unwrapped = env.unwrapped
    return {
        "format": METADATA_FORMAT,
        "env_id": env_id if env_id is not None else _env_id(env),
        "task": getattr(getattr(unwrapped, "task", None), "name", None),
        "backend": getattr(unwrapped, "backend", None),
        "action": _action_name(env),
        "observation_shape": [int(n) for n in env.observation_space.shape],
        "action_shape": [int(n) for n in env.action_space.shape],
    }


def metadata_path_for(model_path: str | os.PathLike) -> Path:
    """The sidecar metadata file of a model: ``DIR/model.zip`` -> ``DIR/model.meta.json``."""
    path = Path(model_path)
    stem = path.name[: -len(".zip")] if path.name.endswith(".zip") else path.name
    return path.with_name(stem + METADATA_SUFFIX)


def write_metadata(model_path: str | os.PathLike, metadata: dict[str, Any]) -> Path:
    """Write ``metadata`` as the sidecar of ``model_path`` (JSON); returns the sidecar's path."""
    path = metadata_path_for(model_path)
    path.write_text(json.dumps(metadata, indent=2) + "\n")
    return path


def trained_action(model_path: str | os.PathLike) -> str | None:
    """The action parameterisation a saved policy was trained with, from the metadata beside it
    (``model.meta.json``), or None when there is none to read (loading then checks the spaces)."""
    try:
        metadata = json.loads(metadata_path_for(Path(model_path).with_suffix(".zip")).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    action = metadata.get("action") if isinstance(metadata, dict) else None
    return action if isinstance(action, str) else None


def load_model(path: str | os.PathLike):
    """The SB3 PPO or SAC at ``path`` (``.zip`` optional, as in SB3) on the CPU, the algorithm read
    from the zip (:func:`policies.export.load_sb3_model`).

    Raises:
        PolicyFileError: missing, or not a stable-baselines3 PPO or SAC zip; the message names ``path``.
    """
    return load_sb3_model(path)


def read_metadata(model, model_path: str | os.PathLike) -> dict[str, Any] | None:
    """The training metadata of a loaded model: the zip's, else the sidecar's, else None.

    Raises:
        PolicyFileError: the sidecar exists but is not a JSON object.
    """
    metadata = getattr(model, TRAINING_METADATA_ATTRIBUTE, None)
    if isinstance(metadata, dict):
        return metadata
    sidecar = metadata_path_for(model_path)
    if not sidecar.is_file():
        return None
    try:
        metadata = json.loads(sidecar.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise PolicyFileError(f"{sidecar} is not readable JSON ({type(error).__name__})") from None
    if not isinstance(metadata, dict):
        raise PolicyFileError(f"{sidecar} does not hold a JSON object")
    return metadata


def check_policy_matches(model, metadata: dict[str, Any] | None, env: gymnasium.Env, source: str) -> None:
    """Refuse a model that was not trained for ``env`` (see the module docstring).

    Args:
        model: an SB3 model (its ``observation_space`` and ``action_space`` are used).
        metadata: :func:`read_metadata`'s result (None: only the spaces are checked).
        env: the environment the policy is to act in.
        source: how messages name the model (e.g. ``"policy runs/x/model.zip"``, the path as given).

    Raises:
        PolicyMismatchError: other spaces, env id or action parameterisation.
    """
    env_name = _env_id(env) or type(env.unwrapped).__name__
    obs_model, obs_env = model.observation_space, env.observation_space
    if not isinstance(obs_env, spaces.Box) or tuple(obs_model.shape) != tuple(obs_env.shape):
        raise PolicyMismatchError(
            f"{source} takes observations of shape {_shape(obs_model)}, "
            f"{env_name} gives {_shape(obs_env)}{_action_hint(metadata, env)}"
        )
    act_model, act_env = model.action_space, env.action_space
    if not (isinstance(act_model, spaces.Box) and isinstance(act_env, spaces.Box)) or tuple(
        act_model.shape
    ) != tuple(act_env.shape):
        raise PolicyMismatchError(
            f"{source} gives actions of shape {_shape(act_model)}, "
            f"{env_name} takes {_shape(act_env)}{_action_hint(metadata, env)}"
        )
    if not (np.allclose(act_model.low, act_env.low) and np.allclose(act_model.high, act_env.high)):
        raise PolicyMismatchError(f"{source} has other action bounds than {env_name}'s")
    if not metadata:
        return
    trained_id, env_id = metadata.get("env_id"), _env_id(env)
    if trained_id is not None and env_id is not None and trained_id != env_id:
        raise PolicyMismatchError(f"{source} was trained on {trained_id}, not {env_id}")
    trained_task = metadata.get("task")
    env_task = getattr(getattr(env.unwrapped, "task", None), "name", None)
    if env_id is None and trained_task is not None and env_task is not None and trained_task != env_task:
        raise PolicyMismatchError(f"{source} was trained on the {trained_task} task, not {env_task}")
    trained_action, env_action = metadata.get("action"), _action_name(env)
    if trained_action is not None and env_action is not None and trained_action != env_action:
        raise PolicyMismatchError(
            f"{source} was trained with action parameterisation {trained_action!r}, "
            f"{env_name} uses {env_action!r}"
        )


def load_policy(path: str | Path, env: gymnasium.Env) -> Callable[[np.ndarray], np.ndarray]:
    """The deterministic policy saved at ``path``, checked against ``env``.

    Args:
        path: an SB3 PPO or SAC zip written by ``python -m train`` (``model.zip`` or a checkpoint;
            the ``.zip`` may be left out, as SB3 allows). VecNormalize statistics beside it are applied
            to the observations when they normalise them.
        env: the environment the policy will act in (its spaces, ``spec.id`` and
            ``unwrapped.action.name`` are compared with the model's).

    Returns:
        ``policy(obs) -> action``: raw observation(s) of the env's observation shape (or a batch of
        them) to the deterministic action as ``model.predict(obs, deterministic=True)`` gives it
        (PPO: the Gaussian mean clipped to the action bounds; SAC: the tanh of the mean, scaled to
        them), a float32 ndarray of the action shape.

    Raises:
        PolicyFileError: ``path`` is missing, not a stable-baselines3 PPO or SAC zip, or its metadata or
            statistics are unreadable.
        PolicyMismatchError: the model was trained for other spaces, another env id or another
            action parameterisation.
    """
    model_path = resolve_model_path(path)
    model = load_sb3_model(path)
    source = f"policy {os.fspath(path)}"
    check_policy_matches(model, read_metadata(model, model_path), env, source)
    n_obs = int(np.prod(model.observation_space.shape))
    stats = load_obs_statistics(vecnormalize_path_for(model_path), n_obs)
    if stats is None:
        normalize = _identity
    else:
        mean, var, clip_obs, epsilon = stats
        scale = np.sqrt(var + epsilon)

        def normalize(obs: np.ndarray) -> np.ndarray:
            return np.clip((obs - mean) / scale, -clip_obs, clip_obs).astype(np.float32)

    def policy(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(normalize(np.asarray(obs, dtype=np.float32)), deterministic=True)
        return np.asarray(action, dtype=np.float32)

    return policy


def _identity(obs: np.ndarray) -> np.ndarray:
    return obs


def _env_id(env: gymnasium.Env) -> str | None:
    spec = getattr(env, "spec", None) or getattr(env.unwrapped, "spec", None)
    return getattr(spec, "id", None)


def _action_name(env: gymnasium.Env) -> str | None:
    return getattr(getattr(env.unwrapped, "action", None), "name", None)


def _shape(space) -> tuple[int, ...] | str:
    shape = getattr(space, "shape", None)
    return tuple(int(n) for n in shape) if shape is not None else type(space).__name__


def _action_hint(metadata: dict[str, Any] | None, env: gymnasium.Env) -> str:
    trained, used = (metadata or {}).get("action"), _action_name(env)
    if trained and used and trained != used:
        return f" (trained with action parameterisation {trained!r}, the env uses {used!r})"
    return ""
