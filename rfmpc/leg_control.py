"""Joint torques from the MPC forces (stance) and the swing-foot plan (swing), paper Sec. IV-B, IV-D.

Stance (paper IV-B): the leg pushes the ground with -u, so tau = -J(q)^T R^T u, u the MPC's
world-frame ground-reaction force (leg inertia neglected, as in the paper).

Swing (paper IV-D, eqs. 47-49): the leg is a 3-link manipulator on a stationary base, its foot
servoed in the body frame {B} by workspace inverse dynamics plus feedback:

    a_fx   = a_d + K_p,ff (p_d - p) + K_d,ff (v_d - v)                       (48)
    tau_ff = D(q) J^-1 (a_fx - Jdot(q, dq) dq) + h(q, dq)                    (47)
    tau    = tau_ff + J^T (K_p,fb (p_d - p) + K_d,fb (v_d - v))              (49)

with p = FK(q), v = J dq the foot relative to the CoM in {B}, D and h from
:mod:`rfmpc.leg_dynamics` (RNEA, one call: D ddq + h = inverse_dynamics(q, dq, ddq)), gravity
R^T g in {B}. Eq. 49 leaves the space of K_fb open; here it is a workspace stiffness and damping
mapped by J^T. The desired motion comes in the world frame {S} and is expressed relative to the
body:

    p_d,B = R^T (p_d - p_com)
    v_d,B = R^T (v_d - v_com) - omega_B x p_d,B      (exact: keeps the foot on its world path)
    a_d,B = R^T a_d                                  (the paper's stationary base)

The stationary base drops the body's own linear and angular acceleration and the rotating frame's
centripetal and Coriolis terms from a_d,B and from h, the same simplification the paper makes for
the leg dynamics. Without a leg model (``leg_inertia=None``) tau_ff = 0 and only the eq. 49
feedback acts. J^-1 is a damped least-squares inverse, finite at the stretched-knee singularity.
Every torque is clipped to the actuator limit and NaN never leaves: a swing leg with a non-finite
input gets zero torque.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rfmpc import so3
from rfmpc.errors import ConfigError
from rfmpc.leg import SIDE, foot_jacobian, foot_position_body
from rfmpc.leg_dynamics import LegInertia, inverse_dynamics
from rfmpc.robot import GRAVITY_MPS2, ActuatorParams, RobotParams

DAMPING_M = 1e-3
"""lambda of the damped least-squares J^-1 = J^T (J J^T + lambda^2 I)^-1 [m/rad]."""

_DAMPING_SQUARED = DAMPING_M**2 * np.eye(3)


@dataclass(frozen=True)
class SwingGains:
    """Gains of the swing-foot servo, per axis of {B}.

    Attributes:
        kp, kd: eq. 49 feedback, a workspace stiffness [N/m] and damping [N s/m].
        kp_ff, kd_ff: eq. 48 gains inside the inverse-dynamics feed-forward [1/s^2, 1/s]
            (unused without a leg model).
    """

    kp: tuple[float, float, float] = (400.0, 400.0, 400.0)
    kd: tuple[float, float, float] = (8.0, 8.0, 8.0)
    kp_ff: tuple[float, float, float] = (1600.0, 1600.0, 1600.0)
    kd_ff: tuple[float, float, float] = (40.0, 40.0, 40.0)

    @cached_property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(kp, kd, kp_ff, kd_ff) as (3,) arrays."""
        return tuple(np.asarray(g, dtype=float) for g in (self.kp, self.kd, self.kp_ff, self.kd_ff))

    def __post_init__(self) -> None:
        gains = (self.kp, self.kd, self.kp_ff, self.kd_ff)
        if any(len(g) != 3 or not np.isfinite(g).all() or min(g) < 0.0 for g in gains):
            raise ConfigError(f"SwingGains must be three finite non-negative numbers each, got {self!r}")


def jacobian_rate_product(leg: int, q: np.ndarray, dq: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(3,) Jdot(q, dq) dq in {B} [m/s^2]: the foot's acceleration at zero joint acceleration.

    Analytic: in the leg plane the two-link foot (x, z) (see :mod:`rfmpc.leg`) has, at ddq = 0,
    x'' = l1 sin(a) a'^2 + l2 sin(a + b) (a' + b')^2 and z'' = l1 cos(a) a'^2 + l2 cos(a + b) (a' + b')^2
    (a, b the hip and knee angles); the ABAD rotation by q0 of (Y, Z) = R_x(q0) (s d, z) then adds
    Y'' = -q0'^2 Y - 2 cos(q0) q0' z' - sin(q0) z'' and Z'' = -q0'^2 Z - 2 sin(q0) q0' z' + cos(q0) z''.
    """
    q0, a, b = (float(v) for v in q)
    w0, wa, wb = (float(v) for v in dq)
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    sin_a, cos_a, sin_ab, cos_ab = math.sin(a), math.cos(a), math.sin(a + b), math.cos(a + b)
    w_ab = wa + wb
    z = -l1 * cos_a - l2 * cos_ab
    z_rate = l1 * sin_a * wa + l2 * sin_ab * w_ab
    x_acc = l1 * sin_a * wa * wa + l2 * sin_ab * w_ab * w_ab
    z_acc = l1 * cos_a * wa * wa + l2 * cos_ab * w_ab * w_ab
    c, s = math.cos(q0), math.sin(q0)
    y0 = SIDE[leg] * robot.abad_offset_m
    y_leg, z_leg = c * y0 - s * z, s * y0 + c * z
    return np.array(
        [
            x_acc,
            -w0 * w0 * y_leg - 2.0 * c * w0 * z_rate - s * z_acc,
            -w0 * w0 * z_leg - 2.0 * s * w0 * z_rate + c * z_acc,
        ]
    )


def swing_leg_torques(
    leg: int,
    q: np.ndarray,
    dq: np.ndarray,
    p_des_body: np.ndarray,
    v_des_body: np.ndarray,
    a_des_body: np.ndarray,
    robot: RobotParams,
    gains: SwingGains,
    inertia: LegInertia | None,
    gravity_body: np.ndarray,
) -> np.ndarray:
    """(3,) eq. 49 torques [N m] of one swing leg, before clipping.

    Args:
        leg: 0..3 (FL, FR, HL, HR).
        q, dq: (3,) the leg's joint angles [rad] and rates [rad/s].
        p_des_body, v_des_body, a_des_body: (3,) desired foot (sphere centre) position relative to
            the CoM [m], velocity [m/s] and acceleration [m/s^2] relative to the body, in {B}.
        gains: the eq. 48 and 49 gains.
        inertia: the leg's links for eq. 47; None leaves the feed-forward out.
        gravity_body: (3,) gravitational acceleration in {B} [m/s^2].
    """
    jacobian = foot_jacobian(leg, q, robot)
    position_error = p_des_body - foot_position_body(leg, q, robot)
    velocity_error = v_des_body - jacobian @ dq
    kp, kd, kp_ff, kd_ff = gains.arrays
    torques = jacobian.T @ (kp * position_error + kd * velocity_error)
    if inertia is None:
        return torques
    feedback = kp_ff * position_error + kd_ff * velocity_error
    rhs = a_des_body + feedback - jacobian_rate_product(leg, q, dq, robot)  # eq. 48, less Jdot dq
    ddq = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + _DAMPING_SQUARED, rhs)
    return torques + inverse_dynamics(leg, q, dq, ddq, robot, inertia, gravity_body)


def leg_torques(
    q: np.ndarray,
    dq: np.ndarray,
    R_world_from_body: np.ndarray,
    omega_body: np.ndarray,
    v_body_world: np.ndarray,
    stance: np.ndarray,
    forces_world: np.ndarray,
    swing_feet_world: np.ndarray,
    p_com_world: np.ndarray,
    robot: RobotParams,
    actuators: ActuatorParams,
    gains: SwingGains,
    swing_velocities_world: np.ndarray | None = None,
    swing_accelerations_world: np.ndarray | None = None,
    leg_inertia: Sequence[LegInertia] | None = None,
) -> np.ndarray:
    """(12,) joint torques [N m] for the legs in ``stance`` (4,) and in swing, clipped and finite.

    Args:
        q, dq: (12,) joint angles [rad] and rates [rad/s].
        R_world_from_body, omega_body, v_body_world, p_com_world: the measured body state (omega
            in {B}, the rest in {S}).
        forces_world: (4, 3) MPC ground-reaction forces [N] (used on stance legs).
        swing_feet_world: (4, 3) desired swing-foot (sphere centre) positions in {S} [m] (used on
            swing legs).
        swing_velocities_world, swing_accelerations_world: (4, 3) desired swing-foot velocity
            [m/s] and acceleration [m/s^2] in {S}; None for zero (a foot held still in the world).
        leg_inertia: the four legs' links for the eq. 47 feed-forward; None for feedback only.
    """
    torques = np.zeros(12)
    rotation_t = R_world_from_body.T
    velocities = np.zeros((4, 3)) if swing_velocities_world is None else swing_velocities_world
    accelerations = np.zeros((4, 3)) if swing_accelerations_world is None else swing_accelerations_world
    gravity_body = rotation_t @ np.array([0.0, 0.0, -GRAVITY_MPS2])
    for leg in range(4):
        joints = slice(3 * leg, 3 * leg + 3)
        if stance[leg]:
            torques[joints] = -foot_jacobian(leg, q[joints], robot).T @ (rotation_t @ forces_world[leg])
            continue
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # non-finite in: zero out
            p_des = rotation_t @ (swing_feet_world[leg] - p_com_world)
            v_des = rotation_t @ (velocities[leg] - v_body_world) - so3.cross(omega_body, p_des)
            swing = swing_leg_torques(
                leg, q[joints], dq[joints], p_des, v_des, rotation_t @ accelerations[leg], robot, gains,
                None if leg_inertia is None else leg_inertia[leg], gravity_body,
            )  # fmt: skip
        torques[joints] = swing if np.isfinite(swing).all() else 0.0
    limit = actuators.max_torque_Nm
    return np.minimum(np.maximum(np.where(np.isfinite(torques), torques, 0.0), -limit), limit)
