"""``Panther/Backflip-v0``: one controlled backflip per episode, the agent choosing its reference.

**The loop.** The stack's backflip preset (:func:`rfmpc.stack.preset`, ``"backflip"``) on a backend:
the robot stands with its front feet on a stage (:mod:`envs.backflip_scene`), holds for 0.5 s, flips
(RF-MPC through the four-leg and the hind stance, the front legs tucked by the swing servo, joint
impedance into the upside-down landing) and lands. Every ``decision_period_s`` (0.04 s) the action
sets the flip's reference through :class:`policies.actions.FlipAction`: the plan's stage height
(until the flip starts), a factor on the plan's forces, a pitch offset and the landing posture's
height. The zero action is the nominal reference for the 80 mm stage: the pure RF-MPC backflip.

**Episode.** On PyBullet it ends (terminated) 0.8 s after the planned touchdown, or when a link
other than a foot touches the ground or the stage, or the state is not finite. The SRB backend has
no legs to land on (its stage is the front feet's raised contact points): its episode ends at the
planned touchdown, where the landing is judged.

**Observation** (float32, 50 entries, each clipped to a physical bound): what the robot measures or
estimates: R_world_from_body (9, row-major), body angular velocity (3), CoM velocity in {B} (3), CoM
height (1), joint angles (12) and rates (12), time from the flip's start [s] (1), the controller's
phase as one-hot (5: hold, four-leg stance, hind stance, flight, landing), the last action (4). The
stage height is not observed.

**Reward**, the sum of ``info["reward_terms"]`` (weights by name, ``reward_weights``): every decision
``torque`` -0.01 times the largest joint torque of the decision [N m] and ``qp_failures`` -1 per
failed QP; at the episode's end ``landed`` 10 (0 if not), ``attitude`` 2 exp(-(e / 0.3 rad)^2) of the
landing's attitude error e 0.5 s after the touchdown (at the touchdown on the SRB backend), and
``impact`` -0.005 times the largest foot contact force after the touchdown [N] (PyBullet); a body
contact ends the episode with ``body_contact`` -5.

**Options** of ``reset``: ``stage_mm`` (the stage the robot stands on, [20, 200] mm; default the
make argument, 80), ``mass_scale`` (the robot's links, [0.5, 2]), ``friction`` (> 0).

**Info**: ``t`` [s], ``phase``, ``reward_terms``, ``qp_status``, ``qp_failures``; at the episode's end
``outcome``, the measures of :func:`envs.backflip_outcome.flip_outcome` (PyBullet; on the SRB
backend ``landed`` and ``landing_attitude_error_rad`` at the touchdown) without the wall-clock ones.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import gymnasium
import numpy as np
from gymnasium import spaces

from envs.backflip_outcome import LANDING_ATTITUDE_TOLERANCE_RAD, FlipLog, flip_outcome
from envs.backflip_scene import stage_world, start_pose
from envs.loops import HeldForceLoop
from envs.srb_backend import SRBBackend
from policies.actions import FlipAction
from rfmpc import so3
from rfmpc.backflip_control import start_posture
from rfmpc.errors import ActionError
from rfmpc.robot import PANTHER
from rfmpc.stack import FlipSpec, LocomotionStack, preset

BACKENDS = ("pybullet", "srb")
PHYSICS_DT_S = 0.001
STAGE_RANGE_MM = (20.0, 200.0)
MASS_SCALE_RANGE = (0.5, 2.0)
AFTER_TOUCHDOWN_S = 0.8
"""PyBullet episodes end this long after the planned touchdown [s]."""
REWARD_WEIGHTS = {"torque": -0.01, "qp_failures": -1.0, "landed": 10.0, "attitude": 2.0, "impact": -0.005,
                  "body_contact": -5.0}  # fmt: skip
RESET_OPTIONS = ("stage_mm", "mass_scale", "friction")
_BOUNDS = np.concatenate([np.ones(9), np.full(3, 30.0), np.full(3, 5.0), [1.0], np.full(12, 7.0),
                          np.full(12, 100.0), [5.0], np.ones(5), np.ones(4)])  # fmt: skip
"""Observation bounds: R, omega [rad/s], v_B [m/s], height [m], q [rad], dq [rad/s], time [s],
phase, last action."""


def _checked(name: str, value, low: float, high: float, low_open: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(value) and (low < value if low_open else low <= value) and value <= high):
        raise ValueError(f"{name} must be in {'(' if low_open else '['}{low:g}, {high:g}], got {value!r}")
    return value


class BackflipEnv(gymnasium.Env):
    """``Panther/Backflip-v0`` (see the module docstring).

    Args:
        backend: "pybullet" (default) or "srb".
        stage_mm: the stage the robot stands on [mm] (a reset option overrides it per episode).
        mass_scale: factor on the robot's masses and inertias (the controller keeps the nominal ones).
        friction: ground and stage friction coefficient.
        state_source: "estimator" (PyBullet's default) or "ground_truth" (the SRB backend's only).
        controller: "rfmpc" or "eampc".
        decision_period_s: the policy's period [s], a multiple of the MPC's 5 ms.
        render_mode: None or "rgb_array".
        reward_weights: weights by term name, replacing the defaults of :data:`REWARD_WEIGHTS`.
    """

    metadata = {"render_modes": ("rgb_array",), "render_fps": 25}  # noqa: RUF012 - gymnasium's name

    def __init__(
        self, backend: str = "pybullet", stage_mm: float = 80.0, mass_scale: float = 1.0,
        friction: float = 1.0, state_source: str | None = None, controller: str = "rfmpc",
        decision_period_s: float = 0.04, render_mode: str | None = None,
        reward_weights: Mapping[str, float] | None = None,
    ) -> None:  # fmt: skip
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.backend = backend
        pybullet = backend == "pybullet"
        self.state_source = state_source or ("estimator" if pybullet else "ground_truth")
        if not pybullet and self.state_source != "ground_truth":
            raise ValueError("the srb backend has no IMU: it runs on ground truth")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._defaults = {
            "stage_mm": _checked("stage_mm", stage_mm, *STAGE_RANGE_MM),
            "mass_scale": _checked("mass_scale", mass_scale, *MASS_SCALE_RANGE),
            "friction": _checked("friction", friction, 0.0, 10.0, low_open=True),
        }
        overrides = {"reference": FlipSpec(), "mpc_variant": controller, "servo_dt_s": PHYSICS_DT_S}
        if pybullet:
            overrides["state_source"] = self.state_source
        self.stack_config = preset("backflip", "exp" if pybullet else "sim", **overrides)
        self.timing = self.stack_config.timing(float(decision_period_s))
        self.decision_period_s = self.timing.decision_dt_s
        self.action = FlipAction()
        unknown = set(reward_weights or {}) - set(REWARD_WEIGHTS)
        if unknown:
            raise ValueError(
                f"reward_weights has unknown terms {sorted(unknown)}; terms: {sorted(REWARD_WEIGHTS)}"
            )
        self.reward_weights = {**REWARD_WEIGHTS, **{k: float(v) for k, v in (reward_weights or {}).items()}}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.action.size,), dtype=np.float32)
        self._bounds = _BOUNDS.astype(np.float32)
        self.observation_space = spaces.Box(-self._bounds, self._bounds, dtype=np.float32)
        self.stack = LocomotionStack.from_config(self.stack_config)
        self.plant = None
        self.flip_log: FlipLog | None = None
        """The PyBullet episode's per-step log (:class:`envs.backflip_outcome.FlipLog`)."""

    # --- episode ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Stand the robot on the stage (an initial pose error drawn from the seed) and start.

        Raises:
            ValueError: ``options`` is not a dict of :data:`RESET_OPTIONS`, or a value is out of range.
        """
        episode = self._episode_options(options)
        super().reset(seed=seed)
        self.stage_mm, self.mass_scale, self.friction = (episode[key] for key in RESET_OPTIONS)
        stage_m = self.stage_mm / 1000.0
        self.stack.reset()
        plan = self.stack.controller.plan
        if self.backend == "pybullet":
            self._pybullet_plant(stage_m)
            pose = start_pose(plan, stage_m, self.np_random)
            self._measurement = self.plant.reset(self.np_random, PANTHER.nominal_height_m, pose=pose)
            self.flip_log = FlipLog(self.plant.sim.foot_ids)
        else:
            scale = self.mass_scale
            robot = replace(PANTHER, mass_kg=PANTHER.mass_kg * scale,
                            inertia_body=tuple(scale * i for i in PANTHER.inertia_body))  # fmt: skip
            self.plant = SRBBackend(robot, PHYSICS_DT_S, self.friction)
            body, _, feet = start_posture(plan, stage_m)
            self._measurement = self.plant.reset(self.np_random, PANTHER.nominal_height_m, pose=(body, feet))
            self._loop = HeldForceLoop(self.stack, self.plant.sim, self.timing.physics_steps_per_mpc)
        self.stack.reset(self._measurement)
        self._t, self._done = 0.0, False
        self._last_action = np.zeros(self.action.size)
        return self._observation(), {"t": 0.0, "phase": self.stack.controller.phase(0.0)}

    def _pybullet_plant(self, stage_m: float) -> None:
        """The PyBullet robot on a stage of ``stage_m``: the last episode's if the stage is the
        same (its world is rebuilt at the reset, with this episode's friction and masses)."""
        from envs.pybullet_backend import PyBulletBackend  # here: SRB-only use needs no PyBullet

        if self.plant is not None and self.plant.world.stage.height_m == stage_m:
            self.plant.set_friction(self.friction)
            self.plant.sim.mass_scale = self.mass_scale
            return
        if self.plant is not None:
            self.plant.close()
        self.plant = PyBulletBackend(
            PANTHER, PHYSICS_DT_S, self.friction, self.mass_scale, stage_world(stage_m),
            imu=self.state_source == "estimator", actuators=self.stack_config.actuators,
        )  # fmt: skip

    def _episode_options(self, options) -> dict:
        if options is None:
            return dict(self._defaults)
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict with keys from {RESET_OPTIONS}, got {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset options {unknown}; the options are {RESET_OPTIONS}")
        episode = dict(self._defaults)
        if "stage_mm" in options:
            episode["stage_mm"] = _checked("stage_mm", options["stage_mm"], *STAGE_RANGE_MM)
        if "mass_scale" in options:
            episode["mass_scale"] = _checked("mass_scale", options["mass_scale"], *MASS_SCALE_RANGE)
        if "friction" in options:
            episode["friction"] = _checked("friction", options["friction"], 0.0, 10.0, low_open=True)
        return episode

    @property
    def end_s(self) -> float:
        """When the episode ends [s] (controller clock)."""
        flip = self.stack.controller
        return flip.touchdown_s + (AFTER_TOUCHDOWN_S if self.backend == "pybullet" else 0.0)

    def step(self, action):
        """Apply one action for ``decision_period_s``; returns (obs, reward, terminated, truncated, info)."""
        if self._done:
            raise RuntimeError("the episode is over: call reset()")
        try:
            action = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ActionError(f"action must be {self.action.size} numbers, got {action!r}") from None
        if action.shape != (self.action.size,) or not np.isfinite(action).all():
            raise ActionError(f"action must be {self.action.size} finite numbers, got {action!r}")
        action = np.clip(action, -1.0, 1.0)
        self.action.apply(self.stack, action, self._t)
        steps = min(
            self.timing.physics_steps_per_decision, max(1, round((self.end_s - self._t) / PHYSICS_DT_S))
        )
        if self.backend == "pybullet":
            results, peak_tau, body_contact = self._advance_pybullet(steps)
        else:
            results, peak_tau, body_contact = self._advance_srb(steps)
        self._last_action = action
        failures = sum(not result.ok for result in results)
        terms = dict.fromkeys(REWARD_WEIGHTS, 0.0)
        terms["torque"], terms["qp_failures"] = peak_tau, float(failures)
        truth = self.plant.truth
        ended = self._t >= self.end_s - 1e-9 or body_contact or not truth.is_finite()
        info = {"t": self._t, "phase": self.stack.controller.phase(self._t),
                "qp_status": sorted({r.status.value for r in results}), "qp_failures": failures}  # fmt: skip
        if ended:
            outcome = self._outcome()
            terms["landed"] = float(outcome["landed"])
            error = outcome["landing_attitude_error_rad"]
            terms["attitude"] = 0.0 if not math.isfinite(error) else math.exp(-((error / 0.3) ** 2))
            terms["impact"] = outcome.get("peak_landing_force_N", 0.0)
            terms["body_contact"] = float(body_contact)
            info["outcome"] = outcome
            self._done = True
        weighted = {name: self.reward_weights[name] * value for name, value in terms.items()}
        info["reward_terms"] = weighted
        return self._observation(), float(sum(weighted.values())), bool(ended), False, info

    def _advance_pybullet(self, steps: int):
        plant, stack, log = self.plant, self.stack, self.flip_log
        limit = self.stack_config.actuators.max_torque_Nm
        start = stack.controller.start_s
        m, results, peak, body_contact = self._measurement, [], 0.0, False
        for _ in range(steps):
            before = stack.last_command
            command = stack.step(m)
            if stack.last_command is not before:
                results.append(stack.last_command.mpc)
                log.mpc.append(stack.last_command.mpc)
            tau = np.clip(command.torques(m.q, m.dq), -limit, limit)
            peak = max(peak, float(np.abs(tau).max()))
            m = plant.step(command)
            log.record(m.t_s - start, plant.truth, m.q, m.dq, tau, *plant.contacts())
            body_contact = log.body_contact[-1] and m.t_s >= start
            if body_contact or not plant.truth.is_finite():
                break
        self._measurement, self._t = m, m.t_s
        return results, peak, body_contact

    def _advance_srb(self, steps: int):
        commands = self._loop.run(steps)
        self._t = self._loop.t_s
        q_before = self.plant.joint_angles()
        self._measurement = self.plant.measure(q_before, self._t)
        peak = 0.0  # the SRB plant has no joint torques
        return [c.mpc for c in commands], peak, False

    def _outcome(self) -> dict:
        """The flip's outcome (without wall-clock measures, so that equal seeds give equal infos)."""
        plan = self.stack.controller.plan
        if self.backend == "srb":
            landing = so3.rot_y(float(plan.states[-1, 2]))
            error = float(np.linalg.norm(so3.log(landing.T @ self.plant.truth.R_world_from_body)))
            return {"landed": error < LANDING_ATTITUDE_TOLERANCE_RAD, "landing_attitude_error_rad": error}
        outcome = flip_outcome(self.flip_log, plan, self.stack_config.actuators.max_torque_Nm)
        outcome.pop("mean_mpc_solve_ms")
        return outcome

    # --- observation ---------------------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        body = self.stack.body if self.state_source == "estimator" else self._measurement.ground_truth
        m, flip = self._measurement, self.stack.controller
        phase = np.zeros(5)
        phase[flip.phase(self._t) + 1] = 1.0
        parts = (
            body.R_world_from_body.reshape(-1), body.omega_body, body.R_world_from_body.T @ body.v_com_world,
            body.p_com_world[2:3], m.q, m.dq, [self._t - flip.start_s], phase, self._last_action,
        )  # fmt: skip
        observation = np.nan_to_num(np.concatenate(parts).astype(np.float32), nan=0.0)
        return np.clip(observation, -self._bounds, self._bounds)

    def render(self):
        """An RGB frame (240, 320, 3) uint8 for "rgb_array" (PyBullet's scene; on the SRB backend the
        robot posed from the plant's state)."""
        if self.render_mode is None or self.plant is None:
            return None
        truth = self.plant.truth
        if self.backend == "pybullet":
            return self.plant.camera_image(truth.p_com_world)
        if getattr(self, "_viewer", None) is None:
            from envs.pybullet_sim import PyBulletPanther

            self._viewer = PyBulletPanther(physics_dt_s=PHYSICS_DT_S)
        self._viewer.show(truth, self._measurement.q)
        return self._viewer.camera_image(truth.p_com_world)

    def close(self) -> None:
        """Release the physics clients."""
        for owner in (self.plant, getattr(self, "_viewer", None)):
            if owner is not None:
                owner.close()
        self.plant = self._viewer = None
