"""Control of the backflip on the jointed robot (paper V-D): RF-MPC through the two stance phases,
the swing servo of eqs. 47-49 tucking the front legs, joint-space impedance for the landing.

Phases, on the controller's clock (the flip starts at ``start_s``; plan time is t - start_s), switched
by the plan's schedule (:class:`rfmpc.backflip.BackflipContacts`):

- hold (t < start_s): every leg holds the start posture by joint PD plus the static forces of the
  rigid body at rest, the front feet on the stage;
- four-leg stance and hind stance: the MPC tracks the plan (:class:`rfmpc.backflip.BackflipReference`:
  the plan's forces are the horizon's force reference) at its rate, the stance legs apply -J^T R^T u;
- front legs after their lift-off: a minimum-jerk joint path folds each leg forward over the body
  into the landing posture within ``tuck_s``, tracked by the swing servo of eqs. 47-49 on the path's
  foot while that foot is well below the hip, by joint impedance above (where the foot nears the
  ABAD axis's height and the workspace servo is singular);
- hind legs after their lift-off: joint impedance along a path that swings the thighs backward over
  the body's back, the knees folded halfway so the feet clear the ground, into the landing posture
  just before the planned touchdown; every leg holds it by joint impedance through the landing.

The landing posture (:func:`landing_posture`) stands the robot upside down on its four feet within
the joint ranges of :data:`rfmpc.robot.JOINT_LIMITS_RAD`: every foot at the same distance from its
hip along the body's z axis, which points down once the body is upside down.

A knee momentum observer (eq. 52), when given, confirms each scheduled lift-off (its residual falls
below the threshold) and detects the touchdown (it rises above it); :attr:`BackflipController.events`
records both, for the evaluation of the flip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from rfmpc.backflip import BackflipContacts, BackflipPlan, BackflipReference, feet_world, initial_pose
from rfmpc.contact import KneeMomentumObserver
from rfmpc.errors import ConfigError
from rfmpc.leg import feet_jacobian, feet_position_body, foot_jacobian, foot_position_leg, inverse_kinematics
from rfmpc.leg import feet_world as kinematic_feet_world
from rfmpc.leg_control import SwingGains, jacobian_rate_product, swing_leg_torques
from rfmpc.locomotion import LocomotionCommand
from rfmpc.reference import HorizonReference
from rfmpc.robot import GRAVITY_MPS2, JOINT_LIMITS_RAD, PANTHER, ActuatorParams, LegInertia, RobotParams
from rfmpc.so3 import rot_y
from rfmpc.srb import BodyState

FRONT_LEGS = (0, 1)
KNEE_JOINTS = [2, 5, 8, 11]
TUCK_SERVO_DEPTH_M = 0.06
"""The front legs' workspace servo runs while the path's foot is this far below the hip [m]."""
TOUCHDOWN_BLANKING_S = 0.05
"""The observer looks for a leg's touchdown only this long after its lift-off [s]."""


class FlipEvents(NamedTuple):
    """Per leg FL, FR, HL, HR: when the knee momentum observer confirmed the lift-off and when it
    saw the touchdown [s] (NaN: not yet)."""

    liftoff_s: np.ndarray
    touchdown_s: np.ndarray


@dataclass(frozen=True)
class FlipGains:
    """Gains of the backflip's leg control outside the MPC.

    Attributes:
        hold_kp, hold_kd: joint PD of the hold before the flip [N m/rad, N m s/rad].
        landing_kp, landing_kd: per joint (ABAD, HIP, KNEE) impedance of the landing and of the
            hind legs' flight [N m/rad, N m s/rad] (a knee's damping is bounded by the shank's
            small inertia: kd dt / I < 2 at the servo step dt, or the explicit law oscillates).
        tuck_s: how long the front legs take from lift-off into the landing posture [s].
        arrive_early_s: the hind legs reach the landing posture this long before the planned
            touchdown [s].
        retract_knee_rad: the hind knees' angle halfway through their swing [rad].
        swing: the eqs. 48-49 gains of the front legs' swing servo.
    """

    hold_kp: float = 40.0
    hold_kd: float = 0.5
    landing_kp: tuple[float, float, float] = (30.0, 30.0, 30.0)
    landing_kd: tuple[float, float, float] = (0.15, 0.3, 0.15)
    tuck_s: float = 0.25
    arrive_early_s: float = 0.01
    retract_knee_rad: float = -2.2
    swing: SwingGains = field(default_factory=SwingGains)

    def __post_init__(self) -> None:
        for name in ("hold_kp", "hold_kd", "tuck_s", "arrive_early_s", "landing_kp", "landing_kd"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape not in ((), (3,)) or not (np.isfinite(values).all() and (values >= 0.0).all()):
                raise ConfigError(f"FlipGains.{name} must be >= 0 and finite, got {getattr(self, name)!r}")


def landing_posture(
    robot: RobotParams = PANTHER, height_m: float = 0.2, front_hip_rad: float = -2.1
) -> np.ndarray:
    """(12,) joint angles [rad] of the upside-down stance, each foot ``height_m`` from its hip
    along the body's z axis (which points down once the body is upside down).

    Every leg takes the same shape: the front thighs fold forward to ``front_hip_rad``, the hind
    thighs swing backward over the body's back to ``front_hip_rad + 2 pi`` (the same direction in
    the body); the knees bend to the height.

    Raises:
        ConfigError: the legs cannot reach ``height_m`` at that hip angle, or an angle is out of its
            range (:data:`rfmpc.robot.JOINT_LIMITS_RAD`).
    """
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    cosine = -(height_m + l1 * math.cos(front_hip_rad)) / l2  # cos(hip + knee): foot z_B = height
    if abs(cosine) > 1.0:
        raise ConfigError(f"landing_posture: no knee reaches {height_m:.3f} m at hip {front_hip_rad} rad")
    knee = -math.pi - math.acos(-cosine) - front_hip_rad  # the knee-backward branch
    legs = {"front": (0.0, front_hip_rad, knee), "hind": (0.0, front_hip_rad + 2.0 * math.pi, knee)}
    for pair, q in legs.items():
        for joint, value in zip(("abad", "hip", "knee"), q):
            low, high = JOINT_LIMITS_RAD[joint]
            if not low <= value <= high:
                raise ConfigError(f"landing_posture: {pair} {joint} {value:.3f} rad outside [{low}, {high}]")
    return np.array([*legs["front"], *legs["front"], *legs["hind"], *legs["hind"]])


def start_posture(
    plan: BackflipPlan, stage_m: float | None = None, pitch_error_rad: float = 0.0,
    x_error_m: float = 0.0, robot: RobotParams = PANTHER,
) -> tuple[BodyState, np.ndarray, np.ndarray]:  # fmt: skip
    """The robot at rest before the flip: body state, (12,) joint angles [rad] and (4, 3) foot
    contact points [m] in {S}.

    The feet stand where the plan's start puts them for a stage of ``stage_m`` (default: the
    plan's), the front pair on the stage; the body sits at :func:`rfmpc.backflip.initial_pose`'s CoM
    and pitch plus ``x_error_m`` and ``pitch_error_rad`` (an initial pose error), the legs solved
    by inverse kinematics to keep the feet in place.
    """
    stage = plan.stage_m if stage_m is None else float(stage_m)
    p, theta, front, hind = initial_pose(stage, robot)
    feet = feet_world(plan, robot)
    feet[:2, [0, 2]], feet[2:, [0, 2]] = front, hind
    rotation = rot_y(theta + pitch_error_rad)
    p_com = np.array([p[0] + x_error_m, 0.0, p[1]])
    q = np.zeros(12)
    for leg in range(4):
        sphere = feet[leg] + np.array([0.0, 0.0, robot.foot_radius_m])
        p_leg = rotation.T @ (sphere - p_com) - robot.hip_positions_body[leg]
        q[3 * leg : 3 * leg + 3] = inverse_kinematics(leg, p_leg, robot)
    return BodyState(p_com, np.zeros(3), rotation, np.zeros(3)), q, feet


def static_forces(body: BodyState, p_feet_world: np.ndarray, robot: RobotParams = PANTHER) -> np.ndarray:
    """(4, 3) vertical forces [N] in {S} that hold the rigid body at rest on its four feet: the
    weight split between the front and the hind pair so that their pitch moments about the CoM
    cancel (each pair's share halved over its legs)."""
    dx = p_feet_world[:, 0] - body.p_com_world[0]
    front, hind = dx[:2].mean(), dx[2:].mean()
    weight = robot.mass_kg * GRAVITY_MPS2
    share_front = weight * -hind / (front - hind)
    forces = np.zeros((4, 3))
    forces[:2, 2], forces[2:, 2] = 0.5 * share_front, 0.5 * (weight - share_front)
    return forces


def _min_jerk(s: float) -> tuple[float, float, float]:
    """The minimum-jerk blend at s in [0, 1] and its first two derivatives in s."""
    s = min(max(s, 0.0), 1.0)
    return (
        s**3 * (10.0 - 15.0 * s + 6.0 * s * s),
        30.0 * s * s * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


class BackflipController:
    """The backflip's controller for the jointed robot and for the force-driven SRB plant (see the
    module docstring).

    Args:
        plan: the flip to track.
        mpc: the convex MPC of the stance phases (RF-MPC or the Euler-angle baseline), configured
            with the Exp. Backflip gains (:data:`rfmpc.config.EXP_BACKFLIP`).
        hold_q: (12,) joint angles of the hold before the flip [rad] (where the robot stands).
        start_s: when the flip starts on the controller's clock [s].
        reference: the MPC's reference source, on plan time (default: the plan's own,
            :class:`rfmpc.backflip.BackflipReference`).
        landing_q: (12,) the landing posture [rad]; None: :func:`landing_posture`.
        gains: the gains outside the MPC.
        leg_inertia: the four legs' links for the eq. 47 feed-forward of the swing servo; None for
            feedback only.
        actuators: joint torque limit [N m].
        observer: a knee momentum observer (eq. 52) that confirms the scheduled lift-offs and
            detects the touchdown (:attr:`events`); None for none.
        observer_threshold_Nm: the observer's contact threshold [N m].
    """

    def __init__(
        self, plan: BackflipPlan, mpc, hold_q: np.ndarray, start_s: float = 0.5, reference=None,
        landing_q: np.ndarray | None = None, gains: FlipGains | None = None,
        leg_inertia: tuple[LegInertia, ...] | None = None, actuators: ActuatorParams | None = None,
        robot: RobotParams = PANTHER, observer: KneeMomentumObserver | None = None,
        observer_threshold_Nm: float = 0.3,
    ) -> None:  # fmt: skip
        self.mpc, self.robot = mpc, robot
        self.hold_q = np.asarray(hold_q, dtype=float).copy()
        self.start_s = float(start_s)
        self.landing_q = landing_posture(robot) if landing_q is None else np.asarray(landing_q, float).copy()
        self.gains = FlipGains() if gains is None else gains
        self._landing_kp = np.asarray(self.gains.landing_kp, dtype=float)
        self._landing_kd = np.asarray(self.gains.landing_kd, dtype=float)
        self.leg_inertia = leg_inertia
        self.limit = (ActuatorParams() if actuators is None else actuators).max_torque_Nm
        self.replan(plan, BackflipReference(plan) if reference is None else reference)
        self.observer, self.observer_threshold_Nm = observer, float(observer_threshold_Nm)
        self.events = FlipEvents(np.full(4, np.nan), np.full(4, np.nan))
        """What the observer saw: per leg the confirmed lift-off and the touchdown [s] (NaN: not
        yet, or no observer)."""
        self.last_command: LocomotionCommand | None = None
        """The latest MPC tick's command (None before the first)."""
        self._liftoff_q = self.hold_q.copy()
        self._next_mpc_s = self.start_s
        self._forces = np.zeros((4, 3))
        self._was_stance = np.ones(4, dtype=bool)
        self._last_torques: np.ndarray | None = None
        self._hold_state: BodyState | None = None

    def replan(self, plan: BackflipPlan, reference) -> None:
        """Track ``plan`` with ``reference`` (its reference source, on plan time) from now on: for a
        change before the flip starts."""
        self.plan, self.reference = plan, reference
        self.contacts = BackflipContacts(plan)
        self.liftoff_s = self.start_s + np.array([*[plan.phase_end_s[0]] * 2, *[plan.phase_end_s[1]] * 2])
        self.touchdown_s = self.start_s + float(plan.phase_end_s[2])

    def in_stance(self, t_s) -> np.ndarray:
        """(4,) bool (or (n, 4) for n times): legs the controller has in stance at ``t_s`` (all
        during the hold)."""
        t = np.asarray(t_s, dtype=float)
        return self.contacts.in_stance(t - self.start_s) | (t < self.start_s)[..., None]

    def phase(self, t_s: float) -> int:
        """-1 hold, 0 four-leg stance, 1 hind stance, 2 flight, 3 after the planned touchdown."""
        if t_s < self.start_s:
            return -1
        return int(self.plan.phase_at(t_s - self.start_s))

    # --- the jointed robot ---------------------------------------------------------------------------
    def joint_torques(
        self, t_s: float, body: BodyState, q: np.ndarray, dq: np.ndarray, tau: np.ndarray | None = None
    ) -> np.ndarray:
        """(12,) joint torques [N m] for the robot measuring ``body`` and joint angles and rates q,
        dq (12,) at ``t_s``, clipped to the actuator limit. ``tau`` (12,): the joint torques of the
        last step for the observer (None: the ones this controller commanded)."""
        self._observe(t_s, dq, self._last_torques if tau is None else tau)
        stance = self.in_stance(t_s)
        for leg in np.flatnonzero(self._was_stance & ~stance):
            self._liftoff_q[3 * leg : 3 * leg + 3] = q[3 * leg : 3 * leg + 3]
        self._was_stance = stance
        feet = kinematic_feet_world(body.p_com_world, body.R_world_from_body, q, self.robot)
        torques = np.zeros(12)
        if t_s < self.start_s:
            torques += self._stance_torques(q, body, static_forces(body, feet, self.robot), stance)
            torques += self.gains.hold_kp * (self.hold_q - q) - self.gains.hold_kd * dq
        else:
            if stance.any():
                if t_s >= self._next_mpc_s - 1e-9:
                    self._mpc_tick(t_s, body, feet)
                torques += self._stance_torques(q, body, np.where(stance[:, None], self._forces, 0.0), stance)
            for leg in np.flatnonzero(~stance):
                joints = slice(3 * leg, 3 * leg + 3)
                if leg in FRONT_LEGS and t_s < self.touchdown_s:
                    torques[joints] = self._tuck_torques(leg, t_s, body, q[joints], dq[joints])
                else:
                    torques[joints] = self._impedance(leg, t_s, q[joints], dq[joints])
        self._last_torques = np.clip(torques, -self.limit, self.limit)
        return self._last_torques

    def _observe(self, t_s: float, dq: np.ndarray, tau: np.ndarray | None) -> None:
        """Run the observer; record the first low residual after each scheduled lift-off and the
        first high one after it (the touchdown)."""
        if self.observer is None or tau is None:
            return
        residual = np.abs(self.observer.update(dq[KNEE_JOINTS], tau[KNEE_JOINTS]))
        lifted = t_s >= self.liftoff_s
        confirm = lifted & np.isnan(self.events.liftoff_s) & (residual < self.observer_threshold_Nm)
        self.events.liftoff_s[confirm] = t_s
        airborne = ~np.isnan(self.events.liftoff_s) & (t_s >= self.liftoff_s + TOUCHDOWN_BLANKING_S)
        down = airborne & np.isnan(self.events.touchdown_s) & (residual > self.observer_threshold_Nm)
        self.events.touchdown_s[down] = t_s

    def _mpc_tick(self, t_s: float, body: BodyState, feet: np.ndarray) -> LocomotionCommand:
        config = self.mpc.config
        t_plan = t_s - self.start_s
        contact = self.contacts.contact_schedule(t_plan, config.horizon, config.dt_pred_s)
        reference = self.reference.horizon(t_plan, contact, config.dt_pred_s, body, feet)
        result = self.mpc.update(body, feet, reference)
        self._forces = result.forces_world
        self._next_mpc_s = max(self._next_mpc_s + 1.0 / config.rate_hz, t_s)
        self.last_command = LocomotionCommand(result, self._landing_feet(body, feet), reference)
        return self.last_command

    def _stance_torques(self, q, body: BodyState, forces_world: np.ndarray, stance: np.ndarray) -> np.ndarray:
        """-J^T R^T u on the stance legs (12,)."""
        jacobians = feet_jacobian(q, self.robot)
        forces_body = forces_world @ body.R_world_from_body
        torques = np.zeros(12)
        for leg in np.flatnonzero(stance):
            torques[3 * leg : 3 * leg + 3] = -jacobians[leg].T @ forces_body[leg]
        return torques

    @staticmethod
    def _joint_path(t_s: float, waypoints) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired joint angles, rates and accelerations (3,) on minimum-jerk segments through
        ``waypoints`` ((time [s], angles (3,) [rad]), ...), held at the last."""
        segment = max(i for i in range(len(waypoints) - 1) if i == 0 or t_s >= waypoints[i][0])
        (t0, q0), (t1, q1) = waypoints[segment], waypoints[segment + 1]
        span = max(t1 - t0, 1e-3)
        s, ds, dds = _min_jerk((t_s - t0) / span)
        rate = 0.0 if t_s >= t1 else 1.0
        return q0 + s * (q1 - q0), rate * ds / span * (q1 - q0), rate * dds / span**2 * (q1 - q0)

    def _waypoints(self, leg: int):
        """A leg's joint path after its lift-off: the front legs fold into the landing posture
        within ``tuck_s``; the hind legs swing over the back into it, their knees folded to
        ``retract_knee_rad`` halfway (the feet clear of the ground), arriving ``arrive_early_s``
        before the planned touchdown."""
        joints = slice(3 * leg, 3 * leg + 3)
        start, q0, q1 = self.liftoff_s[leg], self._liftoff_q[joints], self.landing_q[joints]
        if leg in FRONT_LEGS:
            return ((start, q0), (start + self.gains.tuck_s, q1))
        end = max(self.touchdown_s - self.gains.arrive_early_s, start + 2e-3)
        via = 0.5 * (q0 + q1)
        via[2] = self.gains.retract_knee_rad
        return ((start, q0), (0.5 * (start + end), via), (end, q1))

    def _tuck_torques(self, leg: int, t_s: float, body: BodyState, q, dq) -> np.ndarray:
        """A front leg on its tuck path: the swing torques of eqs. 47-49 toward the path's foot
        while that foot is at least :data:`TUCK_SERVO_DEPTH_M` below the hip, joint impedance
        once the leg folds up past it (there the foot nears the ABAD axis's height, where the
        leg cannot move it sideways and the workspace servo is singular)."""
        q_d, dq_d, ddq_d = self._joint_path(t_s, self._waypoints(leg))
        foot = foot_position_leg(leg, q_d, self.robot)
        if foot[2] > -TUCK_SERVO_DEPTH_M:
            return self._landing_kp * (q_d - q) + self._landing_kd * (dq_d - dq)
        jacobian = foot_jacobian(leg, q_d, self.robot)
        p_des = self.robot.hip_positions_body[leg] + foot
        v_des = jacobian @ dq_d
        a_des = jacobian @ ddq_d + jacobian_rate_product(leg, q_d, dq_d, self.robot)
        gravity_body = body.R_world_from_body.T @ np.array([0.0, 0.0, -GRAVITY_MPS2])
        inertia = None if self.leg_inertia is None else self.leg_inertia[leg]
        return swing_leg_torques(
            leg, q, dq, p_des, v_des, a_des, self.robot, self.gains.swing, inertia, gravity_body
        )

    def _impedance(self, leg: int, t_s: float, q, dq) -> np.ndarray:
        """Joint impedance toward the leg's path to the landing posture (arriving at touchdown)."""
        q_d, dq_d, _ = self._joint_path(t_s, self._waypoints(leg))
        return self._landing_kp * (q_d - q) + self._landing_kd * (dq_d - dq)

    # --- the force-driven SRB plant ------------------------------------------------------------------
    def update(self, t_s: float, body: BodyState, p_feet_world: np.ndarray) -> LocomotionCommand:
        """One MPC tick for a plant that takes forces (the SRB plant, which has no legs to tuck or
        land on): before the flip the MPC holds the first state it saw on the static forces, then
        it tracks the plan; the swing feet are the landing posture's."""
        if t_s >= self.start_s:
            self._next_mpc_s = t_s
            return self._mpc_tick(t_s, body, p_feet_world)
        if self._hold_state is None:
            self._hold_state = body
        config = self.mpc.config
        n, hold = config.horizon, self._hold_state
        reference = HorizonReference(
            np.tile(hold.p_com_world, (n + 1, 1)), np.zeros((n + 1, 3)),
            np.tile(hold.R_world_from_body, (n + 1, 1, 1)), np.zeros((n + 1, 3)),
            np.tile(static_forces(hold, p_feet_world, self.robot), (n, 1, 1)), np.ones((n, 4), dtype=bool),
        )  # fmt: skip
        result = self.mpc.update(body, p_feet_world, reference)
        self.last_command = LocomotionCommand(result, p_feet_world.copy(), reference)
        return self.last_command

    def _landing_feet(self, body: BodyState, feet: np.ndarray) -> np.ndarray:
        """(4, 3) the feet in {S}: stance feet where they are, the others where the landing
        posture puts them on the current body."""
        posture = feet_position_body(self.landing_q, self.robot)
        landing = body.p_com_world + posture @ body.R_world_from_body.T
        landing[:, 2] -= self.robot.foot_radius_m
        stance = self.contacts.in_stance(max(self._next_mpc_s - self.start_s, 0.0))
        return np.where(stance[:, None], feet, landing)
