"""Gymnasium environments of Panther with RF-MPC as the low-level stabiliser.

``Panther/Trot-v0``, ``Panther/Bound-v0``, ``Panther/Pose-v0`` and ``Panther/Balance-v0`` (the tasks
of :mod:`envs.tasks`), each with ``backend="pybullet"`` (full multibody, default) or
``backend="srb"`` (the nonlinear single-rigid-body plant of the paper, for fast training).

**The loop.** An environment is a backend (:mod:`envs.backend`: :mod:`envs.pybullet_backend`,
:mod:`envs.srb_backend`), the robot stack of :mod:`rfmpc.stack`, a task and an action
parameterisation (:mod:`policies.actions`). Every ``decision_period_s`` (0.04 s) the action sets
the stack's inputs; in between the stack runs RF-MPC at the Table II rate (250 Hz Exp. gains on
PyBullet, 100 Hz Sim. gains on the SRB plant) and, on PyBullet, estimation, contact detection and
the stance and swing joint torques every 1 ms physics step. The zero action is exactly the pure
RF-MPC baseline.

**Action** (Box [-1, 1]^size, float32): by default the 17 entries of
:class:`policies.actions.GaitFootholdBodyAction` (gait timing, foothold residuals, body-reference
offsets); ``action="gait_timing"`` gives the 6 of :class:`policies.actions.GaitTimingAction`.

**Observation** (float32, 51 + action size, each entry clipped to a physical bound): the base state
the controller sees, R_world_from_body (9, row-major), body angular velocity (3), CoM velocity in
{B} (3), CoM height (1); joint angles (12) and rates (12); gait phase as sin and cos per leg (8);
command (3); last action. On the SRB backend the joint angles come from the inverse kinematics of
the kinematic feet.

**Reward**, the sum of the terms in ``info["reward_terms"]``, each a weight (``reward_weights``,
by term name) times a kernel of the true state (:mod:`envs.tasks`): velocity tracking
exp(-|v_xy - v_cmd|^2 / 0.25^2) (trot, bound) or pose tracking exp(-|log(R_cmd^T R)|^2 / 0.1^2)
(pose, balance), weight 1; yaw-rate tracking exp(-(w_z - w_cmd)^2 / 0.5^2), 0.5; tilt 1 - R_zz,
-2 (0 in the pose task); height (z - z_d)^2, -20; alive 1, 0.2; failed QPs of the decision, -1. An
episode terminates when the body falls (CoM less than 0.1 m above the ground, tilt above 1 rad, or a
non-finite state); the time limit comes from the registration (10 s).

**Info**: ``t`` [s], ``reward_terms``, ``qp_status`` (the statuses of the decision's QPs),
``qp_failures``; with ``timing_in_info=True`` also ``mpc_solve_ms`` (wall-clock, so two identical
steps differ and Gymnasium's ``check_env`` cannot pass; off by default, and always readable as
:attr:`PantherEnv.last_mpc_solve_ms`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import gymnasium
import numpy as np
from gymnasium import spaces

from envs.backend import ForceBackend, JointBackend
from envs.disturbance import Push, PushSequence
from envs.loops import HeldForceLoop, run_servo_loop
from envs.rocking import RockingMotion
from envs.srb_backend import SRBBackend
from envs.tasks import TASKS
from envs.tasks.base import check_command
from envs.tasks.locomotion import GAIT_REFERENCES, VelocityTask
from policies.actions import ActionParameterization, action_parameterization
from policies.observation import observation, observation_bounds
from rfmpc.errors import ActionError, ConfigError
from rfmpc.fall import has_fallen
from rfmpc.locomotion import LocomotionCommand
from rfmpc.mpc import MPCResult
from rfmpc.reference import HorizonReference
from rfmpc.robot import PANTHER
from rfmpc.solvers import DEFAULT_SOLVER
from rfmpc.srb import BodyState
from rfmpc.stack import ContactDetection, LocomotionStack, Measurement, StackConfig, StateSource

PHYSICS_DT_S = 0.001
BACKENDS = ("pybullet", "srb")
STATE_SOURCES = tuple(s.value for s in StateSource)
CONTACT_DETECTIONS = tuple(c.value for c in ContactDetection)
RESET_OPTIONS = ("command", "push", "friction")


@dataclass(frozen=True)
class TickSample:
    """What an MPC tick saw and asked, for evaluation (:attr:`PantherEnv.tick_recorder`).

    Attributes:
        t_s: time of the tick [s].
        truth: the true body state then, {S}.
        reference: the horizon reference of the tick (index 0: then).
        forces_world: (4, 3) the MPC's ground-reaction forces [N] (zero on swing legs).
        measured_forces_world: (4, 3) the simulator's contact forces on the feet [N] (PyBullet: its
            contact points; SRB plant: the forces the ground transmits).
        stance: (4,) bool, the legs the controller had in stance.
        solve_ms: wall-clock time of the MPC update [ms].
        ok: the tick's QP solved (else the MPC's fallback forces).
    """

    t_s: float
    truth: BodyState
    reference: HorizonReference
    forces_world: np.ndarray
    measured_forces_world: np.ndarray
    stance: np.ndarray
    solve_ms: float
    ok: bool


def _checked_push(push) -> Push | PushSequence | None:
    if push is not None and not isinstance(push, Push | PushSequence):
        raise ValueError(f"push must be an envs.disturbance.Push, a PushSequence or None, got {push!r}")
    return push


def _checked_friction(friction) -> float:
    if not (isinstance(friction, int | float) and np.isfinite(friction) and friction > 0.0):
        raise ValueError(f"friction must be a finite number > 0, got {friction!r}")
    return float(friction)


class PantherEnv(gymnasium.Env):
    """Panther with RF-MPC underneath; see the module docstring for spaces, reward and timing.

    Args:
        task: a name of :data:`envs.tasks.TASKS` ("trot", "bound", "pose", "balance").
        backend: "pybullet" (multibody) or "srb" (single rigid body).
        command: the task's command (trot and bound: vx [m/s], vy [m/s], yaw rate [rad/s]; pose and
            balance: height offset [m], pitch [rad], yaw [rad]); None for the task's default.
            Commands beyond the task's ``command_limits`` are refused.
        decision_period_s: time between actions, a multiple of the MPC period; physics step (1 ms),
            MPC period and decision period are checked together in :attr:`timing`.
        render_mode: None, "rgb_array" (headless TinyRenderer) or "human".
        timing_in_info: put the wall-clock MPC solve time in ``info["mpc_solve_ms"]`` (off by
            default: Gymnasium's ``check_env`` compares the info of two identical steps).
        qp_solver: the MPC's QP solver (:func:`rfmpc.solvers.make_solver`). The default, the
            compiled dual active-set method, is exact and bit-reproducible, so same-seed episodes
            are identical (as with quadprog and daqp); proxsuite's last bits vary between solver
            instances.
        friction: ground friction coefficient (the MPC keeps its own mu of Table II).
        mass_scale: factor on the simulated robot's mass and inertia; the controller keeps the
            nominal model (a model-mismatch test).
        push: timed forces on the body (:class:`envs.disturbance.Push` or
            :class:`envs.disturbance.PushSequence`), in episode time.
        platform_motion: the rocking of the balance task's platform (default 0.15 rad at 0.5 Hz).
        state_source: what the controller and the observation see: "ground_truth" (the simulator's
            base state) or "estimator" (PyBullet only: the complementary filter of eq. 51 on a
            simulated noisy, biased IMU and the leg kinematics). Reward and termination always use
            the true state. Default: "estimator" on PyBullet (the robot's stack), "ground_truth" on
            the SRB plant (which has no IMU or joints).
        contact_detection: "schedule" (the time-based gait) or "observer" (PyBullet only:
            touchdowns detected by the knee momentum observer of eq. 52, the schedule as fallback).
            Default: "observer" on PyBullet, "schedule" on the SRB plant.
        action: the action parameterisation, a name of :data:`policies.actions.ACTIONS` or an
            object following :class:`policies.actions.ActionParameterization`.
        reward_weights: weights by term name replacing the task's defaults (see the module
            docstring); unknown names raise.
        motion: velocity tasks: another gait preset than the task's (``"walking_trot"``,
            ``"running_trot"`` or ``"bound"``, each with its own Table II gains), e.g. for a
            comparison of pure RF-MPC gaits.
        ramp_accel_mps2: velocity tasks: the command's ramp from the stand [m/s^2] (default: the
            reference's, 0.5 for the trots and 1 for the bound).
        command_range: three (low, high) pairs: every reset without a ``"command"`` option draws
            the command uniformly from them (training over a distribution of commands); None
            keeps ``command``.
    """

    metadata = {"render_modes": ("rgb_array", "human"), "render_fps": 25}  # noqa: RUF012 - gymnasium's name

    def __init__(
        self,
        task: str = "trot",
        backend: str = "pybullet",
        command: tuple[float, float, float] | None = None,
        decision_period_s: float = 0.04,
        render_mode: str | None = None,
        timing_in_info: bool = False,
        qp_solver: str = DEFAULT_SOLVER,
        friction: float = 1.0,
        mass_scale: float = 1.0,
        push: Push | None = None,
        platform_motion: RockingMotion | None = None,
        state_source: str | None = None,
        contact_detection: str | None = None,
        action: str | ActionParameterization = "gait_footholds_body",
        reward_weights: Mapping[str, float] | None = None,
        motion: str | None = None,
        ramp_accel_mps2: float | None = None,
        command_range: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None = None,
    ) -> None:
        if task not in TASKS or backend not in BACKENDS:
            raise ValueError(
                f"task must be one of {sorted(TASKS)} and backend one of {BACKENDS}, "
                f"got {task!r}, {backend!r}"
            )
        self.task, self.backend = TASKS[task], backend
        pybullet = backend == "pybullet"
        state_source = state_source or ("estimator" if pybullet else "ground_truth")
        contact_detection = contact_detection or ("observer" if pybullet else "schedule")
        if state_source not in STATE_SOURCES or contact_detection not in CONTACT_DETECTIONS:
            raise ValueError(
                f"state_source must be one of {STATE_SOURCES} and contact_detection one of "
                f"{CONTACT_DETECTIONS}, got {state_source!r}, {contact_detection!r}"
            )
        if not pybullet and (state_source, contact_detection) != ("ground_truth", "schedule"):
            raise ValueError("the srb backend has no IMU or joints: it runs on ground truth and the schedule")
        if platform_motion is not None and task != "balance":
            raise ValueError(f"platform_motion is for the balance task, not {task!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}")
        self.render_mode = render_mode
        self._defaults = {
            "command": check_command(self.task, self.task.default_command if command is None else command),
            "push": _checked_push(push),
            "friction": _checked_friction(friction),
        }
        self.command, self.push, self.friction = (self._defaults[key] for key in RESET_OPTIONS)
        self.command_range = None if command_range is None else self._checked_range(command_range)
        if not (np.isfinite(mass_scale) and 0.0 < mass_scale <= 3.0):
            raise ValueError(f"mass_scale must be in (0, 3], got {mass_scale!r}")
        self.mass_scale = float(mass_scale)
        self.state_source, self.contact_detection = state_source, contact_detection
        self.world = self.task.world(platform_motion)
        self._task_options = {}
        if motion is not None or ramp_accel_mps2 is not None:
            if not isinstance(self.task, VelocityTask):
                raise ValueError(f"motion and ramp_accel_mps2 are for the velocity tasks, not {task!r}")
            if motion is not None and motion not in GAIT_REFERENCES:
                raise ValueError(f"motion must be one of {sorted(GAIT_REFERENCES)}, got {motion!r}")
            if ramp_accel_mps2 is not None and not (np.isfinite(ramp_accel_mps2) and ramp_accel_mps2 > 0.0):
                raise ValueError(f"ramp_accel_mps2 must be a finite number > 0, got {ramp_accel_mps2!r}")
            self._task_options = {"motion": motion, "accel_mps2": ramp_accel_mps2}
        self._overrides = {
            "state_source": state_source, "contact_detection": contact_detection, "qp_solver": qp_solver,
            "servo_dt_s": PHYSICS_DT_S,
        }  # fmt: skip
        self._episode_motion: str | None = None
        """The gait preset this episode's action chose (None: the make-time gait)."""
        self.stack_config = self._stack_config(self.command)
        try:
            self.timing = self.stack_config.timing(float(decision_period_s))
        except ConfigError as error:
            raise ValueError(f"decision_period_s must be a multiple of the MPC period: {error}") from None
        self.decision_period_s = self.timing.decision_dt_s
        self.action = action_parameterization(action)
        if hasattr(self.action, "motion") and not isinstance(self.task, VelocityTask):
            raise ValueError(
                f"action {self.action.name!r} chooses a gait preset: a velocity task's, not {task!r}"
            )
        self.reward_weights = dict(self.task.reward_weights)
        unknown = set(reward_weights or {}) - set(self.reward_weights)
        if unknown:
            raise ValueError(
                f"reward_weights has unknown terms {sorted(unknown)}; terms: {sorted(self.reward_weights)}"
            )
        self.reward_weights.update({name: float(w) for name, w in (reward_weights or {}).items()})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.action.size,), dtype=np.float32)
        self._bounds = observation_bounds(self.action.size)
        self.observation_space = spaces.Box(-self._bounds, self._bounds, dtype=np.float32)
        self.timing_in_info = bool(timing_in_info)
        self.stack = LocomotionStack.from_config(self.stack_config)
        self.last_mpc_solve_ms = 0.0
        self.plant: JointBackend | ForceBackend | None = None
        """The simulated robot, the backend (:class:`envs.pybullet_backend.PyBulletBackend` or
        :class:`envs.srb_backend.SRBBackend`), made at the first reset."""
        self._viewer = None
        self.tick_recorder: Callable[[TickSample], None] | None = None
        """Called with a :class:`TickSample` after every MPC tick while set (evaluation)."""

    def _stack_config(self, command: np.ndarray, motion: str | None = None) -> StackConfig:
        """The stack of ``command`` on the make-time gait, or on the gait preset ``motion``."""
        gains = "exp" if self.backend == "pybullet" else "sim"
        options = dict(self._task_options, **({"motion": motion} if motion is not None else {}))
        return replace(self.task.stack_config(gains, command, **options), **self._overrides)

    def _rebuild_stack(self, motion: str | None) -> None:
        """A new stack for this episode's command on ``motion`` (None: the make-time gait)."""
        self.stack_config = self._stack_config(self.command, motion)
        self.timing = self.stack_config.timing(self.decision_period_s)
        self.stack = LocomotionStack.from_config(self.stack_config)
        self._episode_motion = motion

    # --- episode ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Stand the robot at rest (a few millimetres of seeded height noise) and start the task.

        ``options`` (this episode only; later resets without them go back to the ``make``
        arguments): ``"command"`` (three numbers, the task's command), ``"push"`` (an
        :class:`envs.disturbance.Push` or None), ``"friction"`` (the ground's coefficient, > 0).

        Raises:
            ValueError: ``options`` is not a dict, has another key, or a value out of its range.
        """
        episode = self._episode_options(options)
        super().reset(seed=seed)
        if self.command_range is not None and "command" not in (options or {}):
            episode["command"] = self.np_random.uniform(self.command_range[:, 0], self.command_range[:, 1])
        changed = not np.array_equal(episode["command"], self.command) or self._episode_motion is not None
        self.command, self.push, self.friction = (episode[key] for key in RESET_OPTIONS)
        if changed:
            self._rebuild_stack(None)
        height = PANTHER.nominal_height_m + float(self.np_random.uniform(-0.005, 0.005))
        if self.plant is None:
            self.plant = self._make_backend()
        self.plant.set_friction(self.friction)
        self._measurement = self.plant.reset(self.np_random, height)
        self.stack.reset(self._measurement)
        self._t = 0.0
        self._last_action = np.zeros(self.action.size)
        self._start_loop()
        return self._observation(), {"t": 0.0}

    def _start_loop(self) -> None:
        """The SRB backend's held-force loop around the current stack (PyBullet needs none)."""
        if self.backend == "srb":
            disturbance = None if self.push is None else self.push.wrench_at
            self._loop = HeldForceLoop(
                self.stack, self.plant.sim, self.timing.physics_steps_per_mpc, disturbance
            )

    def _choose_motion(self, action: np.ndarray) -> None:
        """At the first decision, switch to the gait preset ``action`` chooses, if its
        parameterisation chooses one (the robot still stands: the new stack starts from the same
        measurement)."""
        motion = self.action.motion(action)
        if motion != self._episode_motion:
            self._rebuild_stack(motion)
            self.stack.reset(self._measurement)
            self._start_loop()

    def _checked_range(self, command_range) -> np.ndarray:
        """(3, 2) the command range, each (low, high) within the task's limits."""
        try:
            bounds = np.asarray(command_range, dtype=float)
        except (TypeError, ValueError):
            bounds = np.full(0, np.nan)
        if bounds.shape != (3, 2) or not np.isfinite(bounds).all() or (bounds[:, 0] > bounds[:, 1]).any():
            raise ValueError(
                f"command_range must be three (low, high) pairs, low <= high, got {command_range!r}"
            )
        check_command(self.task, bounds[:, 0])
        check_command(self.task, bounds[:, 1])
        return bounds

    def _episode_options(self, options) -> dict:
        """The make-time values with ``options`` applied, checked."""
        if options is None:
            return dict(self._defaults)
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict with keys from {RESET_OPTIONS}, got {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset options {unknown}; the options are {RESET_OPTIONS}")
        episode = dict(self._defaults)
        if "command" in options:
            episode["command"] = check_command(self.task, options["command"])
        if "push" in options:
            episode["push"] = _checked_push(options["push"])
        if "friction" in options:
            episode["friction"] = _checked_friction(options["friction"])
        return episode

    def _make_backend(self) -> JointBackend | ForceBackend:
        if self.backend == "srb":
            plant = replace(
                PANTHER,
                mass_kg=PANTHER.mass_kg * self.mass_scale,
                inertia_body=tuple(self.mass_scale * i for i in PANTHER.inertia_body),
            )
            return SRBBackend(plant, PHYSICS_DT_S, self.friction, self.world)
        from envs.pybullet_backend import PyBulletBackend  # here: SRB-only use needs no PyBullet

        return PyBulletBackend(
            PANTHER, PHYSICS_DT_S, self.friction, self.mass_scale, self.world,
            imu=self.state_source == "estimator", actuators=self.stack_config.actuators, render=self._gui(),
        )  # fmt: skip

    def step(self, action):
        """Apply one action for ``decision_period_s``; returns (obs, reward, terminated, truncated, info)."""
        try:
            action = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ActionError(f"action must be {self.action.size} numbers, got {action!r}") from None
        if action.shape != (self.action.size,):
            raise ActionError(f"action must have shape ({self.action.size},), got {action.shape}")
        if not np.isfinite(action).all():
            raise ActionError(f"action must be finite, got {action}")
        action = np.clip(action, -1.0, 1.0)
        if self._t == 0.0 and hasattr(self.action, "motion"):
            self._choose_motion(action)
        self.action.apply(self.stack, action, self._t)
        steps = self.timing.physics_steps_per_decision
        results = self._advance_pybullet(steps) if self.backend == "pybullet" else self._advance_srb(steps)
        self._t = self._measurement.t_s
        solve_ms = [1e3 * result.total_time_s for result in results]
        failures = sum(not result.ok for result in results)
        statuses = sorted({result.status.value for result in results})
        self._last_action = action
        kernels = self.task.reward_kernels(self.plant.truth, self.command, failures, self.world)
        terms = {name: self.reward_weights[name] * value for name, value in kernels.items()}
        reward = float(sum(terms.values()))
        ground = (0.0, 0.0, self.world.ground_height_m)
        terminated = has_fallen(self.plant.truth, self.task.fall_limits, ground)
        self.last_mpc_solve_ms = float(np.mean(solve_ms)) if solve_ms else 0.0
        info = {"t": self._t, "reward_terms": terms, "qp_status": statuses, "qp_failures": failures}
        if self.timing_in_info:
            info["mpc_solve_ms"] = self.last_mpc_solve_ms
        return self._observation(), reward, terminated, False, info

    def _advance_pybullet(self, steps: int) -> list[MPCResult]:
        disturbance = None if self.push is None else self.push.wrench_at
        on_tick = None if self.tick_recorder is None else self._record_servo_tick
        self._measurement, results = run_servo_loop(
            self.stack, self.plant, self._measurement, steps, disturbance, on_tick
        )
        return results

    def _record_servo_tick(self, measurement: Measurement, command: LocomotionCommand) -> None:
        self.tick_recorder(
            TickSample(
                measurement.t_s, measurement.ground_truth, command.reference, command.mpc.forces_world,
                self.plant.contact_forces_world(), self.stack.in_stance(measurement.t_s),
                1e3 * command.mpc.total_time_s, command.mpc.ok,
            )
        )  # fmt: skip

    def _record_srb_tick(self, t_s: float, state: BodyState, command: LocomotionCommand) -> None:
        stance = self.stack.in_stance(t_s)
        applied = self.plant.sim.transmitted(np.where(stance[:, None], command.mpc.forces_world, 0.0))
        self.tick_recorder(
            TickSample(t_s, state, command.reference, command.mpc.forces_world, applied, stance,
                       1e3 * command.mpc.total_time_s, command.mpc.ok)
        )  # fmt: skip

    def _advance_srb(self, steps: int) -> list[MPCResult]:
        """The decision's last physics step runs alone: the joint rates are the inverse-kinematics
        angles' difference over it."""
        self._loop.on_tick = None if self.tick_recorder is None else self._record_srb_tick
        commands = self._loop.run(steps - 1)
        q_before = self.plant.joint_angles()
        commands += self._loop.run(1)
        self._measurement = self.plant.measure(q_before, self._loop.t_s)
        return [command.mpc for command in commands]

    # --- what evaluation reads ---------------------------------------------------------------------
    @property
    def body(self) -> BodyState:
        """The true body state in {S} (the simulator's)."""
        return self.plant.truth

    @property
    def controller_body(self) -> BodyState:
        """The body state the controller and the observation see: the truth, or the estimate."""
        if self.state_source == "estimator":
            return self.stack.body
        return self._measurement.ground_truth

    @property
    def measurement(self) -> Measurement:
        """The latest measurement of the robot."""
        return self._measurement

    @property
    def mpc_forces_world(self) -> np.ndarray:
        """(4, 3) ground-reaction forces of the latest MPC tick [N], zero on swing legs."""
        return self.stack.last_command.mpc.forces_world.copy()

    @property
    def reference_now(self) -> HorizonReference:
        """The horizon reference of the latest MPC tick (index 0: now)."""
        return self.stack.reference_now

    def close(self) -> None:
        """Release the physics clients."""
        for owner in (self.plant, self._viewer):
            if owner is not None:
                owner.close()
        self.plant = self._viewer = None

    # --- observation -------------------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        m = self._measurement
        phase = self.stack.gait.phase(self._t)
        return observation(
            self.controller_body, m.q, m.dq, phase, self.command, self._last_action, self._bounds
        )

    # --- rendering --------------------------------------------------------------------------------
    def _gui(self) -> bool:
        """Open PyBullet's GUI: "human" mode with a display (without one, PyBullet would exit the process)."""
        return self.render_mode == "human" and bool(os.environ.get("DISPLAY"))

    def render(self):
        """An RGB frame (240, 320, 3) uint8 for "rgb_array"; "human" draws in the PyBullet GUI.

        Human mode needs a display (``DISPLAY`` set); headless it draws nothing.
        """
        if self.render_mode is None:
            return None
        truth = self.plant.truth
        if self.render_mode == "human":
            if self.backend == "srb" and self._gui():
                self._srb_viewer(gui=True).show(truth, self._measurement.q)
            return None
        if self.backend == "pybullet":
            return self.plant.camera_image(truth.p_com_world)
        viewer = self._srb_viewer(gui=False)
        viewer.show(truth, self._measurement.q)
        return viewer.camera_image(truth.p_com_world)

    def _srb_viewer(self, gui: bool):
        """A PyBullet scene that only displays the SRB backend's robot (posed from its state)."""
        if self._viewer is None:
            from envs.pybullet_sim import PyBulletPanther

            self._viewer = PyBulletPanther(physics_dt_s=PHYSICS_DT_S, render=gui)
        return self._viewer
