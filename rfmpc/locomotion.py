"""The locomotion controller: gait FSM + references + MPC + footholds + swing-foot trajectories.

One :class:`LocomotionController` drives any body it is given measured states of. Per MPC tick
(:meth:`LocomotionController.update`) it samples the contact schedule over the horizon, asks its
reference source for the horizon reference, runs the MPC and plans the swing feet toward the
capture-point footholds (eq. 50); the SRB plant of the paper's studies takes those forces and feet
directly (swing feet sampled at the tick). A jointed robot calls
:meth:`LocomotionController.joint_torques` every servo step (measured body state and joints in,
joint torques out), the same in PyBullet and on hardware: there the swing curves are evaluated at
every step and servoed by the workspace inverse dynamics of eqs. 47-49.

A controller built while the compiled kernels are in force (:mod:`rfmpc.jit`, the default) plans
the footholds and evaluates the swing curves of the four feet in one compiled call each
(:func:`rfmpc.foothold.touchdown_footholds`, :func:`rfmpc.swing.swing_feet`); otherwise on Python
floats, the oracle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rfmpc import jit
from rfmpc.contact import KNEE_JOINTS
from rfmpc.event_gait import EventBasedGait
from rfmpc.foothold import (
    MAX_STEP_M,
    PAPER_FOOTHOLD_GAIN,
    capture_point_footholds,
    shoulder_motion,
    touchdown_footholds,
)
from rfmpc.gait import GaitSchedule
from rfmpc.leg import feet_world
from rfmpc.leg_control import SwingGains, leg_torques
from rfmpc.mpc import ConvexMPC, MPCResult
from rfmpc.reference import HorizonReference
from rfmpc.reference_sources import ReferenceSource
from rfmpc.robot import GRAVITY_MPS2, ActuatorParams, LegInertia, RobotParams
from rfmpc.srb import BodyState
from rfmpc.swing import swing_feet, swing_foot_point
from rfmpc.tick_kernels import periodic_tick

PHASE_RATE_STEP_S = 1e-6
"""Finite-difference step for the swing phase rate ds/dt of any :class:`ContactPlan` [s]."""


class ContactPlan(Protocol):
    """A contact schedule: :class:`rfmpc.gait.GaitSchedule` or an aperiodic phase sequence.

    An event-based plan (:class:`rfmpc.event_gait.EventBasedGait`) also has ``observe(t, dq_knee,
    tau_knee)``, called every servo step with the knee rates and last torques, and
    ``late_legs(t)`` with ``late_depth_m``, whose feet are sent below the foothold. A periodic
    plan may have ``swing_duration_s`` (T_sw [s]), which spares the swing-phase rate's finite
    difference.
    """

    @property
    def stance_duration_s(self) -> float:
        """Nominal stance duration T_st for the footholds of eq. 50 [s]."""
        ...

    def in_stance(self, t: float) -> np.ndarray:
        """(4,) bool legs in stance at ``t``."""
        ...

    def swing_progress(self, t: float) -> np.ndarray:
        """(4,) swing phase in [0, 1] (0 for stance legs)."""
        ...

    def contact_schedule(self, t: float, n_steps: int, dt_s: float) -> np.ndarray:
        """(n_steps, 4) bool stance at t + k dt_s."""
        ...


@dataclass(frozen=True)
class LocomotionCommand:
    """What the controller asks of the body for the next control period.

    Attributes:
        mpc: the MPC update (forces_world (4, 3) for the legs in stance).
        swing_feet_world: (4, 3) desired foot positions now; stance legs keep their measured feet.
        reference: the horizon reference the MPC tracked.
    """

    mpc: MPCResult
    swing_feet_world: np.ndarray
    reference: HorizonReference


class LocomotionController:
    """Gait schedule, reference source and MPC in one loop (paper Sec. IV, Fig. 8).

    Swing feet (paper Sec. IV-D): at every MPC tick each leg's foothold is the capture point of
    eq. 50 plus :attr:`foothold_offsets_world`, with the shoulder moved ahead to where the
    reference velocity and yaw rate take it at the leg's touchdown (so the foothold stays put
    during a swing instead of sliding with the body; at touchdown it is eq. 50's). Between ticks
    the swing curve of :mod:`rfmpc.swing` from the lift-off point to that foothold is evaluated
    at the plan's swing phase, and its velocity and acceleration feed the swing servo of eqs.
    47-49 (:func:`rfmpc.leg_control.leg_torques`).

    Args:
        mpc: an :class:`rfmpc.mpc.RFMPC` or :class:`rfmpc.eampc.EAMPC`.
        gait: the contact schedule (a gait, or an aperiodic phase sequence).
        reference: the reference source (ramp, bound, ...).
        robot: geometry for the footholds.
        foothold_gain: k of eq. 50 (paper 0.5).
        swing_height_m: apex of the swing-foot arc [m], above the chord from lift-off to foothold.
            Each leg takes the value at its lift-off for the whole swing, so a change applies from
            each leg's next swing on (a swing in flight keeps its curve).
        actuators: joint torque limits for :meth:`joint_torques`.
        swing_gains: the eq. 48 and 49 gains of the swing feet for :meth:`joint_torques`.
        leg_inertia: the four legs' links (FL, FR, HL, HR) for the eq. 47 feed-forward of
            :meth:`joint_torques` (:func:`rfmpc.robot.leg_inertia` for Panther); None for
            feedback only.
        touchdown_depth_m: how far below the foothold the swing curve ends [m] (the authors'
            code: 0.002), so that the foot meets the ground moving down.
        footholds_in_mpc: give the MPC each swing leg's planned foothold, not its airborne foot,
            as the lever arm r_i of the legs that land within the horizon (the paper and the
            authors' code use the current feet for every horizon step; see docs/theory.md). Off by
            default, as published.
    """

    def __init__(
        self,
        mpc: ConvexMPC,
        gait: ContactPlan,
        reference: ReferenceSource,
        robot: RobotParams,
        foothold_gain: float = PAPER_FOOTHOLD_GAIN,
        swing_height_m: float = 0.06,
        actuators: ActuatorParams | None = None,
        swing_gains: SwingGains | None = None,
        leg_inertia: Sequence[LegInertia] | None = None,
        touchdown_depth_m: float = 0.002,
        footholds_in_mpc: bool = False,
    ) -> None:
        self.mpc = mpc
        self.gait = gait
        self.reference = reference
        self.robot = robot
        self.foothold_gain = foothold_gain
        self.swing_height_m = swing_height_m
        self.actuators = ActuatorParams() if actuators is None else actuators
        self.swing_gains = SwingGains() if swing_gains is None else swing_gains
        self.leg_inertia = None if leg_inertia is None else tuple(leg_inertia)
        self.touchdown_depth_m = touchdown_depth_m
        self.footholds_in_mpc = footholds_in_mpc
        self.foothold_offsets_world = np.zeros((4, 3))
        """(4, 3) offsets added to the capture-point footholds [m] (a policy's foothold residuals)."""
        self.force_residual_world: np.ndarray | None = None
        """(4, 3) added to the MPC's forces on the stance legs [N], {S}, then projected back into
        the friction pyramid (a residual policy's); None for none."""
        self.swing_residual_world: np.ndarray | None = None
        """(4, 3) added to the swing feet's targets [m], {S} (a residual policy's); None for none."""
        self._feet = robot.nominal_feet_world()
        self._liftoff = self._feet.copy()
        self._swing_heights = np.full(4, float(swing_height_m))
        self._footholds = self._feet.copy()
        self._was_stance = np.ones(4, dtype=bool)
        self._next_mpc_s = -np.inf
        self.last_command: LocomotionCommand | None = None
        """The command of the latest MPC tick (None before the first)."""
        self._last_torques: np.ndarray | None = None
        self._compiled = jit.compiled()

    def in_stance(self, t_s: float) -> np.ndarray:
        """(4,) bool: which legs the schedule has in stance at ``t_s``."""
        return self.gait.in_stance(t_s)

    def _observe_feet(self, stance: np.ndarray, p_feet_world: np.ndarray, own: bool = False) -> None:
        """Record the measured feet (4, 3), and the lift-off points and swing heights of legs that
        just left stance.

        ``own``: the arrays are the caller's to give away (fresh, never written again), so they are
        kept without a copy (the servo step's feet from the kinematics); a plant's own feet array
        is copied.
        """
        if any(was and not now for was, now in zip(self._was_stance.tolist(), stance.tolist())):
            lifted = self._was_stance & ~stance
            self._liftoff[lifted] = p_feet_world[lifted]
            self._swing_heights[lifted] = self.swing_height_m
        self._was_stance = stance if own else stance.copy()
        self._feet = p_feet_world if own else p_feet_world.copy()

    def _phase_rate(self, t_s: float, progress: np.ndarray) -> np.ndarray:
        """(4,) ds/dt of the swing phase [1/s]: 1 / T_sw in swing, 0 in stance and on late legs.

        A plan with ``swing_duration_s`` (the gaits) gives it directly. For any other plan
        (aperiodic phase sequences): the larger of a backward and a forward difference of
        ``gait.swing_progress`` (piecewise linear in t), exact also right after lift-off and right
        before touchdown, where one of the two reaches into stance.
        """
        duration = getattr(self.gait, "swing_duration_s", None)
        if duration is not None:
            swing_rate = 1.0 / duration if duration > 0.0 else 0.0
            return np.array(
                [
                    swing_rate if not stance and s < 1.0 else 0.0
                    for stance, s in zip(self.gait.in_stance(t_s).tolist(), progress.tolist())
                ]
            )
        step = PHASE_RATE_STEP_S
        backward = progress - self.gait.swing_progress(t_s - step)
        forward = self.gait.swing_progress(t_s + step) - progress
        return np.maximum(np.maximum(backward, forward), 0.0) / step

    def swing_targets(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired foot ground-contact points at ``t_s`` in {S}: position [m], velocity [m/s] and
        acceleration [m/s^2], each (4, 3).

        Swing legs follow their swing curve toward the foothold of the latest MPC tick (late legs of
        an event-based plan reach ``late_depth_m`` below it); stance legs keep the latest measured
        feet, at rest.
        """
        progress = self.gait.swing_progress(t_s)
        return self._swing_targets(t_s, progress, self._phase_rate(t_s, progress))

    def _swing_targets(
        self, t_s: float, progress: np.ndarray, rate: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`swing_targets` with the swing progress (4,) and its rate (4,) [1/s] at ``t_s`` given."""
        stance = self.gait.in_stance(t_s)
        late_legs = getattr(self.gait, "late_legs", None)  # event-based gaits: reach for the ground
        if self._compiled:
            late = np.zeros(4, dtype=bool) if late_legs is None else late_legs(t_s)
            curves = swing_feet(
                self._feet, self._liftoff, self._footholds, ~stance, late, progress, rate,
                self._swing_heights, self.touchdown_depth_m, getattr(self.gait, "late_depth_m", 0.0),
            )  # fmt: skip
            return curves[0], curves[1], curves[2]
        position, velocity, acceleration = self._feet.tolist(), [[0.0] * 3] * 4, [[0.0] * 3] * 4
        late = late_legs(t_s).tolist() if late_legs is not None else [False] * 4
        liftoff, footholds = self._liftoff.tolist(), self._footholds.tolist()
        progress, rate = progress.tolist(), rate.tolist()
        heights, depth = self._swing_heights.tolist(), self.touchdown_depth_m
        for leg, in_stance in enumerate(stance.tolist()):
            if in_stance:
                continue
            p, velocity[leg], acceleration[leg] = swing_foot_point(
                liftoff[leg], footholds[leg], progress[leg], rate[leg], heights[leg], depth
            )
            position[leg] = (p[0], p[1], p[2] - self.gait.late_depth_m) if late[leg] else p
        return np.array(position), np.array(velocity), np.array(acceleration)

    def _plan_footholds(
        self, state: BodyState, reference: HorizonReference, progress: np.ndarray, rate: np.ndarray
    ) -> None:
        """Eq. 50 footholds of all legs, shoulders moved ahead to the legs' touchdown times (swing
        progress (4,) and its rate (4,) [1/s] now)."""
        v_des, omega_des = reference.v_com_world[0], reference.omega_body[0]
        if self._compiled:
            robot = self.robot
            self._footholds = touchdown_footholds(
                state.p_com_world, state.v_com_world, state.R_world_from_body, state.omega_body, v_des,
                omega_des, robot.shoulder_positions_body, self.foothold_gain * self.gait.stance_duration_s,
                math.sqrt(robot.nominal_height_m / GRAVITY_MPS2), MAX_STEP_M, progress, rate,
                np.ascontiguousarray(self.foothold_offsets_world, dtype=float),
            )  # fmt: skip
            return
        footholds = capture_point_footholds(
            state, v_des, self.gait.stance_duration_s, self.robot, self.foothold_gain
        )
        # each shoulder moved ahead by the reference motion until its leg's touchdown
        motion = shoulder_motion(state.R_world_from_body, v_des, omega_des, self.robot)
        shift = []
        for (_, (vx, vy, _)), s, s_rate in zip(motion, progress.tolist(), rate.tolist()):
            to_touchdown = (1.0 - s) / s_rate if s_rate > 0.0 else 0.0
            shift.append((to_touchdown * vx, to_touchdown * vy, 0.0))
        footholds += shift
        self._footholds = footholds + self.foothold_offsets_world

    def update(self, t_s: float, state: BodyState, p_feet_world: np.ndarray) -> LocomotionCommand:
        """One control tick at ``t_s`` from the measured body state and feet (4, 3).

        On a periodic gait (time-based or the event-based plan over one) with the compiled kernels
        and a one-call MPC update
        (:attr:`rfmpc.mpc.RFMPC.fused`), everything after the contact schedule and the reference is
        one compiled call (:func:`rfmpc.tick_kernels.periodic_tick`); the MPC result's
        ``solve_time_s`` is then that call's time.
        """
        config = self.mpc.config
        contact = self.gait.contact_schedule(t_s, config.horizon, config.dt_pred_s)
        reference = self.reference.horizon(t_s, contact, config.dt_pred_s, state, p_feet_world)
        if self._compiled and getattr(self.mpc, "fused", False):
            schedule = self.gait.schedule if type(self.gait) is EventBasedGait else self.gait
            if type(schedule) is GaitSchedule and not schedule.params.always_stance:
                return self._periodic_tick(t_s, state, p_feet_world, contact, reference, schedule)
        self._observe_feet(contact[0], p_feet_world)
        progress = self.gait.swing_progress(t_s)
        rate = self._phase_rate(t_s, progress)
        self._plan_footholds(state, reference, progress, rate)
        feet = p_feet_world
        if self.footholds_in_mpc:
            feet = np.where(contact[0][:, None], p_feet_world, self._footholds)
        result = self.mpc.update(state, feet, reference)
        self.last_command = LocomotionCommand(result, self._swing_targets(t_s, progress, rate)[0], reference)
        return self.last_command

    def _periodic_tick(
        self, t_s: float, state: BodyState, p_feet_world: np.ndarray, contact: np.ndarray,
        reference: HorizonReference, schedule: GaitSchedule,
    ) -> LocomotionCommand:  # fmt: skip
        """:meth:`update` after the reference, in one compiled call (a periodic ``schedule`` under the
        plan, the fused MPC)."""
        mpc, robot, gait = self.mpc, self.robot, self.gait
        event = gait is not schedule
        start = time.perf_counter()
        mpc._check_inputs(state, p_feet_world, reference)
        footholds, code, steps, plan, predicted, swing = periodic_tick(
            t_s, state.R_world_from_body, state.omega_body, state.p_com_world, state.v_com_world,
            p_feet_world, contact, self._was_stance, self._liftoff, self._swing_heights,
            schedule.timing_array, event,
            contact[0], robot.shoulder_positions_body, self.foothold_gain * schedule.stance_duration_s,
            math.sqrt(robot.nominal_height_m / GRAVITY_MPS2), MAX_STEP_M,
            np.ascontiguousarray(self.foothold_offsets_world, dtype=float), self.footholds_in_mpc,
            self.swing_height_m, self.touchdown_depth_m, gait.late_depth_m if event else 0.0, mpc._u_op,
            *mpc.fused_arguments(reference),
        )  # fmt: skip
        elapsed = time.perf_counter() - start
        self._was_stance, self._feet, self._footholds = contact[0].copy(), p_feet_world.copy(), footholds
        result = mpc.fused_result(code, steps, plan, predicted, state, reference, start, elapsed)
        self.last_command = LocomotionCommand(result, swing, reference)
        return self.last_command

    def applied_forces(self, forces_world: np.ndarray) -> np.ndarray:
        """(4, 3) the MPC's forces plus :attr:`force_residual_world`, each kept in the friction
        pyramid (|f_x|, |f_y| <= mu f_z, f_z >= 0) [N]; the forces themselves without a residual."""
        if self.force_residual_world is None:
            return forces_world
        forces = forces_world + self.force_residual_world
        forces[:, 2] = np.maximum(forces[:, 2], 0.0)
        bound = self.mpc.config.mu * forces[:, 2:3]
        forces[:, :2] = np.clip(forces[:, :2], -bound, bound)
        return forces

    def joint_torques(
        self, t_s: float, body: BodyState, q: np.ndarray, dq: np.ndarray, tau: np.ndarray | None = None
    ) -> np.ndarray:
        """(12,) joint torques for a robot measuring ``body``, joint angles and rates (12,) at ``t_s``.

        Runs the MPC at ``config.rate_hz`` (the first call runs it); every call maps the latest
        forces to stance-leg torques and servoes the swing feet along their curves evaluated at
        ``t_s`` (eqs. 47-49, :func:`rfmpc.leg_control.leg_torques`). Feet come from the leg
        kinematics, as on the real robot. ``tau`` (12,) [N m] is the joint torque the robot measured
        or estimated over the last step, for an event-based plan's observer; None uses the torques
        this controller commanded last.
        """
        observe = getattr(self.gait, "observe", None)
        if tau is None:
            tau = self._last_torques
        if observe is not None and tau is not None:
            observe(t_s, dq[KNEE_JOINTS], tau[KNEE_JOINTS])
        feet = feet_world(body.p_com_world, body.R_world_from_body, q, self.robot)
        stance = self.gait.in_stance(t_s)
        self._observe_feet(stance, feet, own=True)
        if t_s >= self._next_mpc_s - 1e-9:
            self.update(t_s, body, feet)
            period = 1.0 / self.mpc.config.rate_hz
            self._next_mpc_s = t_s + period if np.isinf(self._next_mpc_s) else self._next_mpc_s + period
        position, velocity, acceleration = self.swing_targets(t_s)
        position[:, 2] += self.robot.foot_radius_m  # the servo tracks the foot sphere centre
        if self.swing_residual_world is not None:
            position += self.swing_residual_world
        self._last_torques = leg_torques(
            q, dq, body.R_world_from_body, body.omega_body, body.v_com_world, stance,
            self.applied_forces(self.last_command.mpc.forces_world), position, body.p_com_world, self.robot,
            self.actuators,
            self.swing_gains, velocity, acceleration, self.leg_inertia,
        )  # fmt: skip
        return self._last_torques
