"""A trained policy on the robot: its exported ONNX file run by onnxruntime at its decision rate.

:class:`OnnxPolicy` loads a file written by ``python -m policies.export`` and checks it against what
the stack can run: its action parameterisation (:mod:`policies.actions`, from the file's metadata or
the ``model.meta.json`` beside it)
must be known and must not choose a gait preset (the stack behind the wire runs its task's preset),
and its observation size must be the observation's (:mod:`policies.observation`). :class:`PolicyDriver`
asks it for an action every decision period, from the stack's own estimate, and applies the action
to the stack. An action that is not finite or not of the policy's shape is not applied: the last
valid one stays in force and ``rejected`` counts it.
"""

from __future__ import annotations

import json
import os

import numpy as np

from policies.actions import action_parameterization
from policies.observation import STATE_BOUNDS, observation, observation_bounds
from rfmpc.errors import ConfigError
from rfmpc.stack import LocomotionStack, Measurement


class PolicyError(ValueError):
    """A policy file that cannot run behind the wire (unreadable, unknown or unsupported action,
    sizes that do not match)."""


class OnnxPolicy:
    """An exported policy (see the module docstring).

    Args:
        path: the ``.onnx`` file.

    Attributes:
        metadata: the file's ``policy.json`` metadata.
        action: its action parameterisation.
        task: the task it was trained on (None if the file does not say).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        try:
            import onnxruntime

            self._session = onnxruntime.InferenceSession(os.fspath(path), providers=["CPUExecutionProvider"])
            self.metadata = json.loads(self._session.get_modelmeta().custom_metadata_map["policy.json"])
        except ImportError:
            raise PolicyError("running a policy needs onnxruntime (pip install onnxruntime)") from None
        except Exception as error:  # onnxruntime raises its own types for unreadable files
            raise PolicyError(f"cannot load the policy {os.fspath(path)!r}: {error}") from None
        training = self.metadata.get("training") or _sidecar(path)
        if not training:
            raise PolicyError(
                f"{os.fspath(path)!r} does not say which action it was trained for (no training metadata, "
                "no model.meta.json beside it)"
            )
        try:
            self.action = action_parameterization(training.get("action", ""))
        except ConfigError:
            raise PolicyError(
                f"the policy's action {training.get('action')!r} is not a known parameterisation"
            ) from None
        if hasattr(self.action, "motion"):
            raise PolicyError(
                f"the policy's action {self.action.name!r} chooses a gait preset at its first decision; "
                "behind the wire the stack runs its task's preset"
            )
        expected = STATE_BOUNDS.size + self.action.size
        sizes = (self.metadata.get("observation_size"), self.metadata.get("action_size"))
        if sizes != (expected, self.action.size):
            raise PolicyError(f"the policy maps {sizes[0]} observations to {sizes[1]} actions; "
                              f"{self.action.name!r} needs {expected} to {self.action.size}")  # fmt: skip
        self.task = training.get("task")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action (raw output) for one observation (n_obs,) float32."""
        return self._session.run(None, {"observation": obs[None, :]})[0][0]


def _sidecar(path: str | os.PathLike) -> dict:
    """The training metadata of ``DIR/NAME.meta.json`` beside ``DIR/NAME.onnx`` ({} if none)."""
    sidecar = os.path.splitext(os.fspath(path))[0] + ".meta.json"
    try:
        with open(sidecar) as f:
            data = json.load(f)
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


class PolicyDriver:
    """Runs a policy on a stack every ``decision_period_s`` (see the module docstring).

    Args:
        policy: a callable observation -> action, with ``action`` (its parameterisation).
        command: (3,) the task's command, as the policy observes it.
        decision_period_s: time between decisions [s] (the environments' 0.04 s by default).

    Attributes:
        counters: ``decisions``, ``rejected``.
    """

    def __init__(self, policy: OnnxPolicy, command, decision_period_s: float = 0.04) -> None:
        self.policy, self.decision_period_s = policy, float(decision_period_s)
        self.command = np.asarray(command, dtype=float)
        self._bounds = observation_bounds(policy.action.size)
        self.counters = {"decisions": 0, "rejected": 0}
        self.reset()

    def reset(self) -> None:
        """A new run: the next step decides, the last action is zero."""
        self._last_action = np.zeros(self.policy.action.size)
        self._next_t: float | None = None

    def before_step(self, stack: LocomotionStack, m: Measurement) -> None:
        """Decide, if a decision is due at ``m.t_s``, from the stack's latest estimate."""
        t = m.t_s
        if self._next_t is not None and t < self._next_t - 1e-9:
            return
        self._next_t = (
            t + self.decision_period_s if self._next_t is None else self._next_t + self.decision_period_s
        )
        obs = observation(
            stack.body, m.q, m.dq, stack.gait.phase(t), self.command, self._last_action, self._bounds
        )
        action = np.asarray(self.policy(obs), dtype=float)
        self.counters["decisions"] += 1
        if action.shape != (self.policy.action.size,) or not np.isfinite(action).all():
            self.counters["rejected"] += 1
            return
        action = np.clip(action, -1.0, 1.0)
        self.policy.action.apply(stack, action, t)
        self._last_action = action
