"""Gymnasium environments of Panther with RF-MPC as the low-level stabiliser.

``Panther/Trot-v0``, ``Panther/Bound-v0`` and ``Panther/Pose-v0``, each with ``backend="pybullet"``
(full multibody, default) or ``backend="srb"`` (the nonlinear single-rigid-body plant of the paper,
for fast training).

**The loop.** Every ``decision_period_s`` (0.04 s) the agent's action sets the gait timing, foothold
residuals and body-reference offsets below; in between, the :class:`rfmpc.locomotion.LocomotionController`
runs RF-MPC at the Table II rate (250 Hz Exp. gains on PyBullet, 100 Hz Sim. gains on the SRB plant)
and, on PyBullet, the stance and swing joint torques at 1 kHz. The zero action is exactly the pure
RF-MPC baseline.

**Action** (Box [-1, 1]^17, float32), each entry scaled to a physical range:

| index | meaning | range at +-1 |
|---|---|---|
| 0, 1 | stance and swing duration, relative to the gait's (*) | +-30 % |
| 2-5 | phase shift of legs FL, FR, HL, HR, fraction of the period, once per decision (*) | +-0.05 |
| 6-13 | foothold residual (x, y) per leg, world frame | +-0.05 m |
| 14 | forward-velocity command offset (trot) / none (pose) | +-0.3 m/s |
| 15 | body height offset | +-0.03 m |
| 16 | body pitch offset | +-0.15 rad |

(*) from the end of the gait's start-up stance on (every leg lifted off once: 0.525 s into the
trot, 0.23 s into the bound); ignored before, and in the pose and balance tasks.

**Observation** (float32, 68, each entry clipped to a physical bound): R_world_from_body (9,
row-major), body angular velocity (3), CoM velocity in {B} (3), CoM height (1), joint angles (12)
and rates (12), gait phase as sin and cos per leg (8), command (3), last action (17). On the SRB
backend the joint angles come from the inverse kinematics of the kinematic feet.

**Reward**, the sum of the terms reported in ``info["reward_terms"]``: velocity tracking
exp(-|v_xy - v_cmd|^2 / 0.25^2) (trot) or pose tracking exp(-|log(R_cmd^T R)|^2 / 0.1^2) (pose),
yaw-rate tracking 0.5 exp(-(w_z - w_cmd)^2 / 0.5^2), tilt -2 (1 - R_zz), height -20 (z - z_d)^2, alive 0.2,
and -1 per failed QP. An episode terminates when the body falls (CoM below 0.1 m, tilt above
1 rad, or a non-finite state); the time limit comes from the registration (10 s).
"""

from __future__ import annotations

import os
from dataclasses import replace

import gymnasium
import numpy as np
from gymnasium import spaces

from envs.disturbance import Push
from envs.imu import SimulatedImu
from envs.panther_urdf import LegMassModel, leg_inertia
from envs.rocking import RockingMotion
from envs.srb_sim import SRBSimulator
from rfmpc import so3
from rfmpc.bound_reference import BoundingPlan
from rfmpc.config import EXP_POSE, EXP_TROT_WALK, SIM_BOUND, SIM_POSE, SIM_TROT_WALK
from rfmpc.contact import KneeMomentumObserver
from rfmpc.errors import ConfigError, ShapeError
from rfmpc.estimation import ComplementaryFilter
from rfmpc.event_gait import EventBasedGait
from rfmpc.gait import STAND, WALKING_TROT, GaitParams, GaitSchedule
from rfmpc.leg import inverse_kinematics
from rfmpc.locomotion import (
    BoundingReference,
    LocomotionController,
    OffsetReference,
    PoseReference,
    RampReference,
)
from rfmpc.mpc import RFMPC, MPCResult
from rfmpc.reference import HorizonReference, PlanarCommand, VelocityRampReference
from rfmpc.robot import PANTHER
from rfmpc.solvers import make_solver
from rfmpc.srb import BodyState, ExternalWrench
from rfmpc.timing import LoopTiming

ACTION_SIZE = 17
OBSERVATION_SIZE = 68
PHYSICS_DT_S = 0.001
FOOTHOLD_GAIN = {"pybullet": 0.4, "srb": 0.5}
"""k of eq. 50 per backend: the paper's 0.5 on the SRB plant (as in experiments.trot); 0.4 on PyBullet,
where with feet that land where they are sent (the eq. 47-49 swing control) the authors' 0.8
pitched the trot to 0.055 rad, 0.5 to 0.0096 rad and 0.4 gave 0.0087 rad (measured)."""
DURATION_RANGE, PHASE_RANGE, FOOTHOLD_RANGE_M = 0.3, 0.05, 0.05
VELOCITY_RANGE_MPS, HEIGHT_RANGE_M, PITCH_RANGE_RAD = 0.3, 0.03, 0.15
# Observation bounds: entries are clipped to these (physical limits well beyond normal motion).
_OBSERVATION_BOUNDS = np.concatenate(
    [
        np.full(9, 1.0),  # rotation matrix entries
        np.full(3, 50.0),  # body angular velocity [rad/s]
        np.full(3, 10.0),  # body-frame CoM velocity [m/s]
        [2.0],  # CoM height [m] (lower bound -2 as well: symmetric box)
        np.full(12, np.pi),  # joint angles [rad]
        np.full(12, 200.0),  # joint rates [rad/s]
        np.full(8, 1.0),  # gait phase sin, cos
        np.full(3, 5.0),  # command
        np.full(ACTION_SIZE, 1.0),  # last action
    ]
).astype(np.float32)
TASKS = ("trot", "bound", "pose", "balance")
BOUND_TIMING = GaitParams("bound", stance_s=0.1, swing_s=0.16, offsets=(0.0, 0.0, 0.5, 0.5))
"""Table II Sim. Bound timing (front pair, then hind pair, flights of 30 ms). The env fades the bound
in over one period from the stand (``BoundingReference.startup_s``): from rest the full cycle had
the body 0.155 rad off its pitch reference in the first 0.1 s, faded in 0.067 rad (PyBullet, measured)."""
BACKENDS = ("pybullet", "srb")
PLATFORM_TOP_M = 0.06
"""Height of the balance platform's surface when level [m]."""
EVENT_GAIT_SETTINGS = {"threshold_Nm": 0.3, "late_depth_m": 0.04, "late_timeout_s": 0.05}
"""Touchdown detection settings measured on the PyBullet trot (every touchdown seen by the observer)."""
STATE_SOURCES = ("ground_truth", "estimator")
CONTACT_DETECTIONS = ("schedule", "observer")


class PantherEnv(gymnasium.Env):
    """Panther with RF-MPC underneath; see the module docstring for spaces, reward and timing.

    Args:
        task: "trot" or "pose".
        backend: "pybullet" (multibody) or "srb" (single rigid body).
        command: (vx [m/s], vy [m/s], yaw rate [rad/s]) for the trot; (height offset [m], pitch [rad],
            yaw [rad]) of the commanded pose for the pose task.
        decision_period_s: time between actions (a multiple of the MPC period); the physics step
            (1 ms), MPC period and decision period are checked together in :attr:`timing`
            (:class:`rfmpc.timing.LoopTiming`).
        render_mode: None, "rgb_array" (headless TinyRenderer) or "human".
        timing_in_info: put the wall-clock MPC solve time in ``info["mpc_solve_ms"]`` (default).
            Gymnasium's ``check_env`` compares the info of two identical steps, which wall-clock
            times can never pass; with False the time is only in :attr:`last_mpc_solve_ms`.
        qp_solver: the MPC's QP solver (:func:`rfmpc.solvers.make_solver`). The default, quadprog,
            is exact and bit-reproducible, so same-seed episodes are identical; proxsuite's last
            bits vary between solver instances (see :class:`rfmpc.solvers.QuadprogSolver`).
        friction: ground friction coefficient (the MPC keeps its own mu of Table II).
        mass_scale: factor on the simulated robot's mass and inertia; the controller keeps the
            nominal model (a model-mismatch test).
        push: a timed force on the body (:class:`envs.disturbance.Push`), in episode time.
        platform_motion: the rocking of the balance task's platform (default 0.15 rad at 0.5 Hz).
        state_source: what the controller and the observation see: "ground_truth" (the simulator's
            base state) or "estimator" (PyBullet only: the complementary filter of eq. 51 on a
            simulated noisy, biased IMU and the leg kinematics). Reward and termination always use
            the true state. Default: "estimator" on PyBullet (the robot's stack), "ground_truth" on
            the SRB plant (which has no IMU or joints).
        contact_detection: "schedule" (the time-based gait) or "observer" (PyBullet only:
            touchdowns detected by the knee momentum observer of eq. 52, the schedule as fallback).
            Default: "observer" on PyBullet, "schedule" on the SRB plant.
    """

    metadata = {"render_modes": ("rgb_array", "human"), "render_fps": 25}  # noqa: RUF012 - gymnasium's name

    def __init__(
        self,
        task: str = "trot",
        backend: str = "pybullet",
        command: tuple[float, float, float] | None = None,
        decision_period_s: float = 0.04,
        render_mode: str | None = None,
        timing_in_info: bool = True,
        qp_solver: str = "quadprog",
        friction: float = 1.0,
        mass_scale: float = 1.0,
        push: Push | None = None,
        platform_motion: RockingMotion | None = None,
        state_source: str | None = None,
        contact_detection: str | None = None,
    ) -> None:
        if task not in TASKS or backend not in BACKENDS:
            raise ValueError(
                f"task must be one of {TASKS} and backend one of {BACKENDS}, got {task!r}, {backend!r}"
            )
        pybullet = backend == "pybullet"
        state_source = state_source or ("estimator" if pybullet else "ground_truth")
        contact_detection = contact_detection or ("observer" if pybullet else "schedule")
        if state_source not in STATE_SOURCES or contact_detection not in CONTACT_DETECTIONS:
            raise ValueError(
                f"state_source must be one of {STATE_SOURCES} and contact_detection one of "
                f"{CONTACT_DETECTIONS}, got {state_source!r}, {contact_detection!r}"
            )
        if backend == "srb" and (state_source, contact_detection) != ("ground_truth", "schedule"):
            raise ValueError("the srb backend has no IMU or joints: it runs on ground truth and the schedule")
        if platform_motion is not None and task != "balance":
            raise ValueError(f"platform_motion is for the balance task, not {task!r}")
        self.state_source, self.contact_detection = state_source, contact_detection
        self.platform_motion = RockingMotion() if platform_motion is None else platform_motion
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}")
        self.task, self.backend, self.render_mode = task, backend, render_mode
        default = {"trot": (0.5, 0.0, 0.0), "bound": (1.0, 0.0, 0.0)}.get(task, (0.0, 0.0, 0.0))
        self.command = np.asarray(default if command is None else command, dtype=float)
        if self.command.shape != (3,) or not np.isfinite(self.command).all():
            raise ValueError(f"command must be three finite numbers, got {command!r}")
        if task == "trot":
            self.mpc_config, self.gait_params = (EXP_TROT_WALK if pybullet else SIM_TROT_WALK), WALKING_TROT
        elif task == "bound":  # the Sim. Bound gains on both backends (Exp. Bound's fell in PyBullet)
            self.mpc_config, self.gait_params = SIM_BOUND, BOUND_TIMING
        else:  # pose and balance
            self.mpc_config, self.gait_params = (EXP_POSE if pybullet else SIM_POSE), STAND
        try:
            self.timing = LoopTiming(PHYSICS_DT_S, 1.0 / self.mpc_config.rate_hz, float(decision_period_s))
        except ConfigError as error:
            raise ValueError(f"decision_period_s must be a multiple of the MPC period: {error}") from None
        self.decision_period_s = self.timing.decision_dt_s
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=np.float32)
        self.observation_space = spaces.Box(-_OBSERVATION_BOUNDS, _OBSERVATION_BOUNDS, dtype=np.float32)
        self.timing_in_info = bool(timing_in_info)
        self.qp_solver = qp_solver
        if not (
            np.isfinite(friction) and friction > 0.0 and np.isfinite(mass_scale) and 0.0 < mass_scale <= 3.0
        ):
            raise ValueError(f"friction must be > 0 and mass_scale in (0, 3], got {friction}, {mass_scale}")
        if push is not None and not isinstance(push, Push):
            raise ValueError(f"push must be an envs.disturbance.Push, got {push!r}")
        self.friction, self.mass_scale, self.push = float(friction), float(mass_scale), push
        self._plant_robot = replace(
            PANTHER,
            mass_kg=PANTHER.mass_kg * self.mass_scale,
            inertia_body=tuple(self.mass_scale * i for i in PANTHER.inertia_body),
        )
        make_solver(qp_solver)  # an unknown name fails here, not at the first reset
        self.last_mpc_solve_ms = 0.0
        self._sim = None
        self._viewer = None
        self._platform = None
        self._ground_z_m = PLATFORM_TOP_M if task == "balance" else 0.0

    # --- episode ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Stand the robot at rest (a few millimetres of seeded height noise) and start the task."""
        super().reset(seed=seed)
        height = PANTHER.nominal_height_m + float(self.np_random.uniform(-0.005, 0.005))
        self._t, self._step_count, self._next_tick_step = 0.0, 0, 0
        self._last_action = np.zeros(ACTION_SIZE)
        self._gait = GaitSchedule(self.gait_params, 0.0)
        self._timing = (self.gait_params.stance_s, self.gait_params.swing_s)
        self._reference = OffsetReference(self._base_reference())
        contact_plan = self._gait
        if self.contact_detection == "observer" and not self.gait_params.always_stance:
            observer = KneeMomentumObserver(LegMassModel().knee_inertia(), 100.0, PHYSICS_DT_S)
            contact_plan = EventBasedGait(self._gait, observer, **EVENT_GAIT_SETTINGS)
        pybullet = self.backend == "pybullet"
        self._controller = LocomotionController(
            RFMPC(self.mpc_config, solver=self.qp_solver),
            contact_plan,
            self._reference,
            PANTHER,
            FOOTHOLD_GAIN[self.backend],
            leg_inertia=tuple(leg_inertia(leg) for leg in range(4)) if pybullet else None,
            footholds_in_mpc=pybullet,
        )
        if self.backend == "pybullet":
            self._reset_pybullet(height)
        else:
            body = BodyState(
                np.array([0.0, 0.0, self._ground_z_m + height]), np.zeros(3), np.eye(3), np.zeros(3)
            )
            motion = None
            if self.task == "balance":
                motion = lambda t_s: self.platform_motion.top_frame(t_s, PLATFORM_TOP_M)  # noqa: E731
            feet = PANTHER.nominal_feet_world() + np.array([0.0, 0.0, self._ground_z_m])
            self._sim = SRBSimulator(
                self._plant_robot, body, feet, PHYSICS_DT_S, friction=self.friction, ground_motion=motion
            )
            self._truth = self._body = self._sim.state
            self._q = self._joint_angles_from_feet(self._sim.state, self._sim.feet)
            self._dq = np.zeros(12)
        return self._observation(), {"t": 0.0}

    def _base_reference(self):
        """The task's reference source before the policy's offsets."""
        if self.task == "trot":
            self._ramp = VelocityRampReference(PANTHER, PlanarCommand(*self.command), accel_mps2=0.5)
            return RampReference(self._ramp)
        if self.task == "bound":
            plan = BoundingPlan.from_timing(BOUND_TIMING.stance_s, BOUND_TIMING.swing_s, PANTHER)
            reference = BoundingReference(
                plan, PANTHER, PlanarCommand(*self.command), accel_mps2=1.0, startup_s=BOUND_TIMING.period_s
            )
            self._ramp = reference.ramp
            return reference
        dz, pitch, yaw = self.command
        self._pose = so3.rot_z(yaw) @ so3.rot_y(pitch)
        return PoseReference(
            [0.0, 0.0, self._ground_z_m + PANTHER.nominal_height_m + dz], self._pose, PANTHER
        )

    def _reset_pybullet(self, height: float) -> None:
        if self._sim is None:
            # imported here: PyBullet prints a banner on import, noise for SRB-only users
            from envs.platform import RockingPlatform
            from envs.pybullet_sim import PyBulletPanther

            self._sim = PyBulletPanther(
                physics_dt_s=PHYSICS_DT_S, friction=self.friction, render=self._gui(),
                mass_scale=self.mass_scale,
            )  # fmt: skip
            if self.task == "balance":
                self._platform = RockingPlatform(self._sim, self.platform_motion, PLATFORM_TOP_M)
        measurement = self._sim.reset(height_m=height, ground_z_m=self._ground_z_m)
        self._truth = measurement.body
        self._q, self._dq = measurement.q, measurement.dq
        self._body = self._truth
        if self.state_source == "estimator":
            self._imu = SimulatedImu(self.np_random)
            anchor_height = None if self.task == "balance" else self._ground_z_m  # the board moves
            self._estimator = ComplementaryFilter(PANTHER, PHYSICS_DT_S, ground_height_m=anchor_height)
            body = self._truth
            self._estimator.reset(body.p_com_world, body.v_com_world, body.R_world_from_body, self._q)

    def step(self, action):
        """Apply one action for ``decision_period_s``; returns (obs, reward, terminated, truncated, info)."""
        action = np.asarray(action, dtype=float)
        if action.shape != (ACTION_SIZE,):
            raise ShapeError(f"action must have shape ({ACTION_SIZE},), got {action.shape}")
        if not np.isfinite(action).all():
            raise ShapeError(f"action must be finite, got {action}")
        action = np.clip(action, -1.0, 1.0)
        self._apply(action)
        solve_ms, failures, statuses = [], 0, set()
        steps = self.timing.physics_steps_per_decision
        advance = self._advance_pybullet if self.backend == "pybullet" else self._advance_srb
        for result in advance(steps):
            solve_ms.append(1e3 * result.total_time_s)
            failures += int(not result.ok)
            statuses.add(result.status.value)
        self._last_action = action
        terms = self._reward_terms(failures)
        reward = float(sum(terms.values()))
        terminated = self._fallen()
        self.last_mpc_solve_ms = float(np.mean(solve_ms)) if solve_ms else 0.0
        info = {"t": self._t, "reward_terms": terms, "qp_status": sorted(statuses), "qp_failures": failures}
        if self.timing_in_info:
            info["mpc_solve_ms"] = self.last_mpc_solve_ms
        return self._observation(), reward, terminated, False, info

    # --- what evaluation reads ---------------------------------------------------------------------
    @property
    def body(self) -> BodyState:
        """The true body state in {S} (the simulator's)."""
        return self._truth

    @property
    def controller_body(self) -> BodyState:
        """The body state the controller and the observation see: the truth, or the estimate."""
        return self._body

    @property
    def mpc_forces_world(self) -> np.ndarray:
        """(4, 3) ground-reaction forces of the latest MPC tick [N], zero on swing legs."""
        return self._controller.last_command.mpc.forces_world.copy()

    @property
    def reference_now(self) -> HorizonReference:
        """The horizon reference of the latest MPC tick (index 0: now)."""
        return self._controller.last_command.reference

    def close(self) -> None:
        """Release the physics clients."""
        for client_owner in (self._sim if self.backend == "pybullet" else None, self._viewer):
            if client_owner is not None:
                client_owner.close()
        self._sim = self._viewer = None

    # --- action -----------------------------------------------------------------------------------
    def _apply(self, action: np.ndarray) -> None:
        base = self.gait_params
        # Gait actions wait for the start-up stance to end (every leg lifted off once, 0.525 s
        # into the trot): before that the waiting legs have no phase a retiming could keep.
        if not base.always_stance and self._t >= self._gait.startup_end_s:
            timing = (
                base.stance_s * (1.0 + DURATION_RANGE * action[0]),
                base.swing_s * (1.0 + DURATION_RANGE * action[1]),
            )
            shift = PHASE_RANGE * action[2:6]
            if timing != self._timing or shift.any():
                params = GaitParams(base.name, timing[0], timing[1], base.offsets)
                self._gait = self._gait.retimed(params, self._t, shift if shift.any() else None)
                if isinstance(self._controller.gait, EventBasedGait):
                    self._controller.gait.schedule = self._gait
                else:
                    self._controller.gait = self._gait
                self._timing = timing
        offsets = np.zeros((4, 3))
        offsets[:, :2] = FOOTHOLD_RANGE_M * action[6:14].reshape(4, 2)
        self._controller.foothold_offsets_world = offsets
        if self.task in ("trot", "bound"):
            vx, vy, yaw_rate = self.command
            self._ramp.command = PlanarCommand(vx + VELOCITY_RANGE_MPS * action[14], vy, yaw_rate)
        self._reference.height_m = HEIGHT_RANGE_M * action[15]
        self._reference.pitch_rad = PITCH_RANGE_RAD * action[16]

    # --- simulation -------------------------------------------------------------------------------
    def _advance_pybullet(self, steps: int) -> list[MPCResult]:
        """``steps`` physics steps of the robot's stack; the MPC results of the ticks among them."""
        controller, sim, results = self._controller, self._sim, []
        for _ in range(steps):
            t = self._t
            before = controller.last_command
            torques = controller.joint_torques(t, self._body, self._q, self._dq)
            if controller.last_command is not before:
                results.append(controller.last_command.mpc)
            if self._platform is not None:
                self._platform.drive(t)
            sim.step(torques, None if self.push is None else self.push.force_at(t))
            self._step_count += 1
            self._t = self._step_count * PHYSICS_DT_S
            m = sim.measure(contacts=False)
            self._q, self._dq = m.q, m.dq
            if self.state_source == "estimator":
                acceleration = (m.body.v_com_world - self._truth.v_com_world) / PHYSICS_DT_S
                imu = self._imu.read(m.body, acceleration)
                self._body = self._estimator.update(imu, m.q, m.dq, controller.in_stance(self._t))
            else:
                self._body = m.body
            self._truth = m.body
        return results

    def _advance_srb(self, steps: int) -> list[MPCResult]:
        """``steps`` physics steps of the SRB plant; the MPC results of the ticks among them.

        Between MPC ticks the forces are held, so the plant integrates each run of physics steps
        with the same contacts and push in one held interval (:meth:`SRBSimulator.step`); contact
        and push switches still fall on the 1 kHz grid. The last physics step of a decision is
        integrated alone: the joint rates are the inverse-kinematics angles' difference over it.
        """
        controller, sim, results = self._controller, self._sim, []
        steps_per_tick = self.timing.physics_steps_per_mpc
        done, q_before = 0, self._q
        while done < steps:
            if self._step_count >= self._next_tick_step:
                results.append(controller.update(self._t, sim.state, sim.feet).mpc)
                self._next_tick_step += steps_per_tick
            span = min(self._next_tick_step - self._step_count, steps - done)
            if done < steps - 1:
                span = min(span, steps - 1 - done)
            times = (self._step_count + np.arange(span)) * PHYSICS_DT_S
            stance = controller.in_stance(times)
            pushed = np.zeros(span, dtype=bool) if self.push is None else self.push.active(times)
            command = controller.last_command
            start = 0
            for i in range(1, span + 1):
                if i == span or pushed[i] != pushed[start] or (stance[i] != stance[start]).any():
                    external = (
                        ExternalWrench(self.push.force_at(times[start]), np.zeros(3))
                        if pushed[start]
                        else None
                    )
                    sim.step(
                        command.mpc.forces_world,
                        stance[start],
                        command.swing_feet_world,
                        external,
                        steps=i - start,
                    )
                    start = i
            self._step_count += span
            self._t = self._step_count * PHYSICS_DT_S
            done += span
            if done == steps - 1:
                q_before = self._joint_angles_from_feet(sim.state, sim.feet)
        self._truth = self._body = sim.state
        q = self._joint_angles_from_feet(sim.state, sim.feet)
        self._dq, self._q = (q - q_before) / PHYSICS_DT_S, q
        return results

    @staticmethod
    def _joint_angles_from_feet(body: BodyState, feet_world: np.ndarray) -> np.ndarray:
        """(12,) joint angles that put the feet (contact points) where the SRB plant has them."""
        centres = feet_world + np.array([0.0, 0.0, PANTHER.foot_radius_m])
        relative = (centres - body.p_com_world) @ body.R_world_from_body - PANTHER.hip_positions_body
        return np.concatenate([inverse_kinematics(leg, relative[leg], PANTHER) for leg in range(4)])

    # --- observation, reward, termination ---------------------------------------------------------
    def _observation(self) -> np.ndarray:
        body = self._body
        phase = 2.0 * np.pi * self._gait.phase(self._t)
        parts = (
            body.R_world_from_body.reshape(-1), body.omega_body, body.R_world_from_body.T @ body.v_com_world,
            body.p_com_world[2:3], self._q, self._dq, np.sin(phase), np.cos(phase), self.command,
            self._last_action,
        )  # fmt: skip
        observation = np.nan_to_num(np.concatenate(parts).astype(np.float32), nan=0.0)
        return np.clip(observation, -_OBSERVATION_BOUNDS, _OBSERVATION_BOUNDS)

    def _reward_terms(self, qp_failures: int) -> dict[str, float]:
        body = self._truth
        rotation = body.R_world_from_body
        omega_world = rotation @ body.omega_body
        if self.task in ("trot", "bound"):
            yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
            command_world = so3.rot_z(yaw)[:2, :2] @ self.command[:2]
            tracking = float(np.exp(-np.sum((body.v_com_world[:2] - command_world) ** 2) / 0.25**2))
            yaw_rate_command, height_target = self.command[2], PANTHER.nominal_height_m
        else:
            error = so3.log(self._pose.T @ rotation)
            tracking = float(np.exp(-(error @ error) / 0.1**2))
            yaw_rate_command = 0.0
            height_target = self._ground_z_m + PANTHER.nominal_height_m + self.command[0]
        return {
            "tracking": tracking,
            "yaw_rate": 0.5 * float(np.exp(-((omega_world[2] - yaw_rate_command) ** 2) / 0.5**2)),
            "tilt": -2.0 * float(1.0 - rotation[2, 2]) if self.task != "pose" else 0.0,
            "height": -20.0 * float((body.p_com_world[2] - height_target) ** 2),
            "alive": 0.2,
            "qp_failure": -1.0 * qp_failures,
        }

    def _fallen(self) -> bool:
        body = self._truth
        if not body.is_finite():
            return True
        return bool(body.p_com_world[2] < 0.1 or body.R_world_from_body[2, 2] < np.cos(1.0))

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
        if self.render_mode == "human":
            if self.backend == "srb" and self._gui():
                self._srb_viewer(gui=True).show(self._truth, self._q)
            return None
        if self.backend == "pybullet":
            viewer = self._sim
        else:
            viewer = self._srb_viewer(gui=False)
            viewer.show(self._truth, self._q)
        return viewer.camera_image(self._truth.p_com_world)

    def _srb_viewer(self, gui: bool):
        """A PyBullet scene that only displays the SRB backend's robot (posed from its state)."""
        if self._viewer is None:
            from envs.pybullet_sim import PyBulletPanther

            self._viewer = PyBulletPanther(physics_dt_s=PHYSICS_DT_S, render=gui)
        return self._viewer
