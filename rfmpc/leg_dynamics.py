"""Rigid-body dynamics of one 3-DoF leg on a stationary base (paper Sec. IV-B, for eq. 47).

tau = D(q) ddq + h(q, dq): D the (3, 3) joint-space inertia, h the Coriolis, centrifugal and gravity
torques, computed by the recursive Newton-Euler algorithm over the ABAD, thigh and shank links
(the foot's mass is lumped into the shank). Link inertial data are given in :class:`LegInertia`;
:func:`rfmpc.robot.leg_inertia` builds them from the leg mass model (the URDF's); a test checks D and
h against PyBullet's own inverse dynamics of the URDF.
"""

from __future__ import annotations

import math

import numpy as np

from rfmpc.leg import SIDE
from rfmpc.robot import GRAVITY_MPS2, LegInertia, RobotParams


def _link_wrench(omega, alpha, accel, mass, com, inertia):
    """Force and moment about the link's joint that move one link, in its frame (Newton-Euler)."""
    wx, wy, wz = omega
    ax, ay, az = alpha
    cx, cy, cz = com
    # omega x com, then the CoM acceleration accel + alpha x com + omega x (omega x com)
    ux, uy, uz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
    fx = mass * (accel[0] + ay * cz - az * cy + wy * uz - wz * uy)
    fy = mass * (accel[1] + az * cx - ax * cz + wz * ux - wx * uz)
    fz = mass * (accel[2] + ax * cy - ay * cx + wx * uy - wy * ux)
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = inertia
    hx = i00 * wx + i01 * wy + i02 * wz  # I omega
    hy = i10 * wx + i11 * wy + i12 * wz
    hz = i20 * wx + i21 * wy + i22 * wz
    # I alpha + omega x (I omega) + com x f
    nx = i00 * ax + i01 * ay + i02 * az + wy * hz - wz * hy + cy * fz - cz * fy
    ny = i10 * ax + i11 * ay + i12 * az + wz * hx - wx * hz + cz * fx - cx * fz
    nz = i20 * ax + i21 * ay + i22 * az + wx * hy - wy * hx + cx * fy - cy * fx
    return (fx, fy, fz), (nx, ny, nz)


def rnea(
    y0: float, l1: float, trig: tuple[float, ...], dq, ddq, inertia: LegInertia, gravity
) -> tuple[float, float, float]:
    """The RNEA of :func:`inverse_dynamics` on Python floats: (3,) joint torques [N m].

    Args:
        y0: the leg plane's lateral offset from the ABAD axis, SIDE[leg] * abad_offset_m [m].
        l1: thigh length [m].
        trig: (cos q0, sin q0, cos q1, sin q1, cos q2, sin q2) of the joint angles.
        dq, ddq: three joint rates [rad/s] and accelerations [rad/s^2] each.
        gravity: the gravitational acceleration in {B}, three floats [m/s^2].

    The joint axes (x, then y, y) and offsets (ABAD to HIP (0, y0, 0), HIP to KNEE (0, 0, -l1))
    are written into the recursion, so that the zeros of a base at rest cost nothing; the hip's
    position on the body drops out (the base does not move). Every servo step runs this for
    each swing leg, and on 3-vectors numpy's per-call overhead made it 6x slower.
    """
    c0, s0, c1, s1, c2, s2 = trig
    w0, w1, w2 = dq
    d0, d1, d2 = ddq
    masses, coms, inertias = inertia.as_floats
    # forward: link 0 (ABAD, about x); the base's acceleration -g, in the link frame
    gx, gy, gz = gravity
    a0 = (-gx, -(c0 * gy + s0 * gz), -(c0 * gz - s0 * gy))
    # link 1 (HIP, about y), its joint at (0, y0, 0) in link 0
    tx, ty, tz = a0[0], a0[1] - w0 * w0 * y0, a0[2] + d0 * y0
    a1 = (c1 * tx - s1 * tz, ty, s1 * tx + c1 * tz)
    omega1 = (c1 * w0, w1, s1 * w0)
    alpha1 = (c1 * d0 - s1 * w0 * w1, d1, s1 * d0 + c1 * w0 * w1)
    # link 2 (KNEE, about y), its joint at (0, 0, -l1) in link 1
    (ox, oy, oz), (bx, by, bz), length = omega1, alpha1, -l1
    tx = a1[0] + (by + oz * ox) * length
    ty = a1[1] + (oz * oy - bx) * length
    tz = a1[2] - (ox * ox + oy * oy) * length
    a2 = (c2 * tx - s2 * tz, ty, s2 * tx + c2 * tz)
    px, pz = c2 * ox - s2 * oz, s2 * ox + c2 * oz  # omega1 in link 2
    omega2 = (px, oy + w2, pz)
    alpha2 = (c2 * bx - s2 * bz - pz * w2, by + d2, s2 * bx + c2 * bz + px * w2)
    # backward: wrenches about each joint, the child's carried over into the parent's frame
    f2, n2 = _link_wrench(omega2, alpha2, a2, masses[2], coms[2], inertias[2])
    f1, n1 = _link_wrench(omega1, alpha1, a1, masses[1], coms[1], inertias[1])
    fx, fy, fz = c2 * f2[0] + s2 * f2[2], f2[1], c2 * f2[2] - s2 * f2[0]
    mx = n1[0] + c2 * n2[0] + s2 * n2[2] - length * fy
    my = n1[1] + n2[1] + length * fx
    mz = n1[2] + c2 * n2[2] - s2 * n2[0]
    fx, fy, fz = f1[0] + fx, f1[1] + fy, f1[2] + fz
    _, n0 = _link_wrench((w0, 0.0, 0.0), (d0, 0.0, 0.0), a0, masses[0], coms[0], inertias[0])
    torque0 = n0[0] + c1 * mx + s1 * mz + y0 * (c1 * fz - s1 * fx)
    return torque0, my, n2[1]


def inverse_dynamics(
    leg: int,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    robot: RobotParams,
    inertia: LegInertia,
    gravity_body: np.ndarray | None = None,
) -> np.ndarray:
    """(3,) joint torques [N m] for angles, rates and accelerations (3,), base at rest (RNEA).

    ``gravity_body`` is the gravitational acceleration in the base frame {B} [m/s^2] (default
    (0, 0, -g), a level base). Each link frame sits at its joint, rotated by the joint angle;
    the recursion is :func:`rnea`.
    """
    gravity = (
        (0.0, 0.0, -GRAVITY_MPS2) if gravity_body is None else np.asarray(gravity_body, dtype=float).tolist()
    )
    trig = []
    for angle in np.asarray(q, dtype=float).tolist():
        trig += (math.cos(angle), math.sin(angle))
    dq, ddq = np.asarray(dq, dtype=float).tolist(), np.asarray(ddq, dtype=float).tolist()
    y0 = float(SIDE[leg]) * robot.abad_offset_m
    return np.array(rnea(y0, robot.thigh_length_m, tuple(trig), dq, ddq, inertia, gravity))


def mass_matrix(leg: int, q: np.ndarray, robot: RobotParams, inertia: LegInertia) -> np.ndarray:
    """(3, 3) joint-space inertia D(q): RNEA with unit accelerations, no gravity, no motion."""
    zero = np.zeros(3)
    return np.stack(
        [inverse_dynamics(leg, q, zero, unit, robot, inertia, gravity_body=zero) for unit in np.eye(3)],
        axis=1,
    )


def bias_torques(
    leg: int, q: np.ndarray, dq: np.ndarray, robot: RobotParams, inertia: LegInertia, gravity_body=None
) -> np.ndarray:
    """(3,) h(q, dq): Coriolis, centrifugal and gravity torques [N m]."""
    return inverse_dynamics(leg, q, dq, np.zeros(3), robot, inertia, gravity_body)
