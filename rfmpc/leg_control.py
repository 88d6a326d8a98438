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

:func:`leg_torques` runs the compiled kernel :func:`rfmpc.leg_kernels.leg_torques` unless
``jit.kernels("numpy")`` is in force; the Python-float code here is its oracle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rfmpc import jit, leg_kernels
from rfmpc.errors import ConfigError
from rfmpc.leg import SIDE, foot_kinematics, leg_geometry, leg_table
from rfmpc.leg_dynamics import LegInertia, rnea
from rfmpc.robot import GRAVITY_MPS2, ActuatorParams, RobotParams

DAMPING_M = 1e-3
"""lambda of the damped least-squares J^-1 = J^T (J J^T + lambda^2 I)^-1 [m/rad]."""

_DAMPING_SQUARED = DAMPING_M**2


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
    def floats(self) -> tuple[tuple[float, float, float], ...]:
        """(kp, kd, kp_ff, kd_ff), three Python floats each."""
        return tuple(tuple(float(k) for k in g) for g in (self.kp, self.kd, self.kp_ff, self.kd_ff))

    def __post_init__(self) -> None:
        gains = (self.kp, self.kd, self.kp_ff, self.kd_ff)
        if any(len(g) != 3 or not np.isfinite(g).all() or min(g) < 0.0 for g in gains):
            raise ConfigError(f"SwingGains must be three finite non-negative numbers each, got {self!r}")


def _jacobian_rate(y0: float, l1: float, l2: float, trig, dq) -> tuple[float, float, float]:
    """Jdot dq of :func:`jacobian_rate_product` on floats (``trig`` as :func:`_kinematics` gives it)."""
    c0, s0, c1, s1, c2, s2 = trig
    s12, c12 = s1 * c2 + c1 * s2, c1 * c2 - s1 * s2
    w0, w1, w2 = dq
    w12 = w1 + w2
    z = -l1 * c1 - l2 * c12
    z_rate = l1 * s1 * w1 + l2 * s12 * w12
    x_acc = l1 * s1 * w1 * w1 + l2 * s12 * w12 * w12
    z_acc = l1 * c1 * w1 * w1 + l2 * c12 * w12 * w12
    y_leg, z_leg = c0 * y0 - s0 * z, s0 * y0 + c0 * z
    return (
        x_acc,
        -w0 * w0 * y_leg - 2.0 * c0 * w0 * z_rate - s0 * z_acc,
        -w0 * w0 * z_leg - 2.0 * s0 * w0 * z_rate + c0 * z_acc,
    )


def jacobian_rate_product(leg: int, q: np.ndarray, dq: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(3,) Jdot(q, dq) dq in {B} [m/s^2]: the foot's acceleration at zero joint acceleration.

    Analytic: in the leg plane the two-link foot (x, z) (see :mod:`rfmpc.leg`) has, at ddq = 0,
    x'' = l1 sin(a) a'^2 + l2 sin(a + b) (a' + b')^2 and z'' = l1 cos(a) a'^2 + l2 cos(a + b) (a' + b')^2
    (a, b the hip and knee angles); the ABAD rotation by q0 of (Y, Z) = R_x(q0) (s d, z) then adds
    Y'' = -q0'^2 Y - 2 cos(q0) q0' z' - sin(q0) z'' and Z'' = -q0'^2 Z - 2 sin(q0) q0' z' + cos(q0) z''.
    """
    trig = []
    for angle in np.asarray(q, dtype=float).tolist():
        trig += (math.cos(angle), math.sin(angle))
    y0 = float(SIDE[leg]) * robot.abad_offset_m
    rates = np.asarray(dq, dtype=float).tolist()
    return np.array(_jacobian_rate(y0, robot.thigh_length_m, robot.shank_length_m, trig, rates))


def _solve_damped(j, r0: float, r1: float, r2: float) -> tuple[float, float, float]:
    """J^T (J J^T + lambda^2 I)^-1 r for the 9-float Jacobian ``j``: the adjugate of the symmetric
    positive-definite 3x3 (its determinant >= lambda^6 > 0)."""
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = j
    m00 = j00 * j00 + j01 * j01 + j02 * j02 + _DAMPING_SQUARED
    m11 = j10 * j10 + j11 * j11 + j12 * j12 + _DAMPING_SQUARED
    m22 = j20 * j20 + j21 * j21 + j22 * j22 + _DAMPING_SQUARED
    m01 = j00 * j10 + j01 * j11 + j02 * j12
    m02 = j00 * j20 + j01 * j21 + j02 * j22
    m12 = j10 * j20 + j11 * j21 + j12 * j22
    a00, a01, a02 = m11 * m22 - m12 * m12, m02 * m12 - m01 * m22, m01 * m12 - m02 * m11
    a11, a12, a22 = m00 * m22 - m02 * m02, m01 * m02 - m00 * m12, m00 * m11 - m01 * m01
    inverse_det = 1.0 / (m00 * a00 + m01 * a01 + m02 * a02)
    y0 = (a00 * r0 + a01 * r1 + a02 * r2) * inverse_det
    y1 = (a01 * r0 + a11 * r1 + a12 * r2) * inverse_det
    y2 = (a02 * r0 + a12 * r1 + a22 * r2) * inverse_det
    return j00 * y0 + j10 * y1 + j20 * y2, j01 * y0 + j11 * y1 + j21 * y2, j02 * y0 + j12 * y1 + j22 * y2


def _swing_torques(y0, hip, l1, l2, q, dq, p_des, v_des, a_des, gains, inertia, gravity):
    """:func:`swing_leg_torques` on Python floats (sequences of three each); three torques [N m].

    Written out per axis: on 3-vectors, loops and comprehensions cost more than the arithmetic.
    """
    trig, (x, y, z), j = foot_kinematics(y0, l1, l2, *q)
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = j
    w0, w1, w2 = dq
    ex, ey, ez = p_des[0] - (hip[0] + x), p_des[1] - (hip[1] + y), p_des[2] - (hip[2] + z)
    ux = v_des[0] - (j00 * w0 + j01 * w1 + j02 * w2)
    uy = v_des[1] - (j10 * w0 + j11 * w1 + j12 * w2)
    uz = v_des[2] - (j20 * w0 + j21 * w1 + j22 * w2)
    kp, kd, kp_ff, kd_ff = gains.floats
    fx, fy, fz = kp[0] * ex + kd[0] * ux, kp[1] * ey + kd[1] * uy, kp[2] * ez + kd[2] * uz  # eq. 49
    t0, t1, t2 = (
        j00 * fx + j10 * fy + j20 * fz,
        j01 * fx + j11 * fy + j21 * fz,
        j02 * fx + j12 * fy + j22 * fz,
    )
    if inertia is None:
        return t0, t1, t2
    jd = _jacobian_rate(y0, l1, l2, trig, dq)
    ddq = _solve_damped(  # eq. 48, less Jdot dq, through the damped J^-1
        j,
        a_des[0] + kp_ff[0] * ex + kd_ff[0] * ux - jd[0],
        a_des[1] + kp_ff[1] * ey + kd_ff[1] * uy - jd[1],
        a_des[2] + kp_ff[2] * ez + kd_ff[2] * uz - jd[2],
    )
    h0, h1, h2 = rnea(y0, l1, trig, dq, ddq, inertia, gravity)  # eq. 47: D ddq + h
    return t0 + h0, t1 + h1, t2 + h2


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
    y0, hip = leg_geometry(robot)[leg]
    vectors = (np.asarray(v, dtype=float).tolist() for v in (q, dq, p_des_body, v_des_body, a_des_body))
    return np.array(
        _swing_torques(
            y0,
            hip,
            robot.thigh_length_m,
            robot.shank_length_m,
            *vectors,
            gains,
            inertia,
            np.asarray(gravity_body, dtype=float).tolist(),
        )
    )


def _kernel_tables(
    robot: RobotParams, actuators: ActuatorParams, gains: SwingGains, legs: Sequence[LegInertia] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`rfmpc.leg_kernels.leg_torques` takes of the parameters: the leg table (4, 4), the
    constants (5,) (thigh and shank lengths, torque limit, g, lambda^2), the gain rows (4, 3) (kp, kd,
    kp_ff, kd_ff) and the link table (4, 3, 13) (per link: mass, CoM (3), inertia (3, 3) row-major;
    no rows without a leg model)."""
    lengths = (robot.thigh_length_m, robot.shank_length_m)
    constants = np.array([*lengths, actuators.max_torque_Nm, GRAVITY_MPS2, _DAMPING_SQUARED], dtype=float)
    links = np.zeros((0, 3, 13))
    if legs is not None:
        links = np.array(
            [
                [(m, *c, *(x for row in i for x in row)) for m, c, i in zip(*inertia.as_floats)]
                for inertia in legs
            ]
        )
    read_only = leg_kernels.read_only
    return leg_table(robot), read_only(constants), read_only(np.array(gains.floats)), read_only(links)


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

    Compiled by default (:func:`rfmpc.leg_kernels.leg_torques`); under ``jit.kernels("numpy")``
    on Python floats (on 3-vectors numpy's per-call overhead costs more than the arithmetic).
    """
    if jit.compiled():
        return leg_kernels.leg_torques(
            q, dq, R_world_from_body, omega_body, v_body_world, p_com_world, stance, forces_world,
            swing_feet_world, np.zeros((4, 3)) if swing_velocities_world is None else swing_velocities_world,
            np.zeros((4, 3)) if swing_accelerations_world is None else swing_accelerations_world,
            *leg_kernels.packed(_kernel_tables, robot, actuators, gains, leg_inertia),
        )  # fmt: skip
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_world_from_body.tolist()

    def to_body(v) -> tuple[float, float, float]:  # R^T v
        return (
            r00 * v[0] + r10 * v[1] + r20 * v[2],
            r01 * v[0] + r11 * v[1] + r21 * v[2],
            r02 * v[0] + r12 * v[1] + r22 * v[2],
        )

    zeros = [(0.0, 0.0, 0.0)] * 4
    forces, targets = forces_world.tolist(), swing_feet_world.tolist()
    velocities = zeros if swing_velocities_world is None else swing_velocities_world.tolist()
    accelerations = zeros if swing_accelerations_world is None else swing_accelerations_world.tolist()
    px, py, pz = p_com_world.tolist()
    vx, vy, vz = v_body_world.tolist()
    wx, wy, wz = omega_body.tolist()
    gravity = (-GRAVITY_MPS2 * r20, -GRAVITY_MPS2 * r21, -GRAVITY_MPS2 * r22)  # R^T (0, 0, -g)
    angles, rates, in_stance = q.tolist(), dq.tolist(), stance.tolist()
    l1, l2, limit = robot.thigh_length_m, robot.shank_length_m, actuators.max_torque_Nm
    torques = []
    for leg, (y0, hip) in enumerate(leg_geometry(robot)):
        joints = slice(3 * leg, 3 * leg + 3)
        try:
            if in_stance[leg]:
                j00, j01, j02, j10, j11, j12, j20, j21, j22 = foot_kinematics(y0, l1, l2, *angles[joints])[2]
                ux, uy, uz = to_body(forces[leg])
                tau = (
                    -(j00 * ux + j10 * uy + j20 * uz),
                    -(j01 * ux + j11 * uy + j21 * uz),
                    -(j02 * ux + j12 * uy + j22 * uz),
                )
            else:
                target, velocity = targets[leg], velocities[leg]
                p_leg = to_body((target[0] - px, target[1] - py, target[2] - pz))  # p_d,B
                ux, uy, uz = to_body((velocity[0] - vx, velocity[1] - vy, velocity[2] - vz))
                v_leg = (  # v_d,B = R^T (v_d - v_com) - omega x p_d,B
                    ux - (wy * p_leg[2] - wz * p_leg[1]),
                    uy - (wz * p_leg[0] - wx * p_leg[2]),
                    uz - (wx * p_leg[1] - wy * p_leg[0]),
                )
                a_leg = to_body(accelerations[leg])
                inertia = None if leg_inertia is None else leg_inertia[leg]
                tau = _swing_torques(
                    y0, hip, l1, l2, angles[joints], rates[joints], p_leg, v_leg, a_leg, gains, inertia,
                    gravity,
                )  # fmt: skip
        except (ValueError, OverflowError):  # non-finite input: math.cos(inf) and the like
            tau = (0.0, 0.0, 0.0)
        t0, t1, t2 = tau
        if math.isfinite(t0) and math.isfinite(t1) and math.isfinite(t2):
            torques += (min(max(t0, -limit), limit), min(max(t1, -limit), limit), min(max(t2, -limit), limit))
        else:
            torques += (0.0, 0.0, 0.0)
    return np.array(torques)
