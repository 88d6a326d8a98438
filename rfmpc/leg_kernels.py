"""Compiled kernels of the 1 kHz leg work: kinematic feet, stance and swing torques, the complementary
filter's step and the knee momentum observer's.

Each kernel restates, operation for operation, the implementation it replaces (its oracle, kept in
:mod:`rfmpc.leg`, :mod:`rfmpc.leg_control`, :mod:`rfmpc.leg_dynamics`, :mod:`rfmpc.estimation` and
:mod:`rfmpc.contact`, used under ``jit.kernels("numpy")``), so that the two agree to rounding (bit
for bit where :func:`rfmpc.jit.njit` allows no fast-math rewriting); the formulas, frames and
equation numbers are documented there. The constants of a robot, its actuators, gains and leg links
reach the kernels as small read-only arrays, built once per parameter object by the modules that own
the parameters (:func:`packed`).

Joint vectors are (12,), legs FL, FR, HL, HR, each (ABAD, HIP, KNEE). Tables the kernels take:

* legs (4, 4): per leg y0 = SIDE[leg] * abad_offset_m and the ABAD axis point in {B} (3) [m]
  (:func:`rfmpc.leg.leg_table`);
* gains (4, 3): the rows kp [N/m], kd [N s/m], kp_ff [1/s^2], kd_ff [1/s] of a
  :class:`rfmpc.leg_control.SwingGains`;
* links (4, 3, 13): per leg and link (ABAD, thigh, shank) the mass [kg], the CoM in the link frame
  (3) [m] and the inertia about it (3, 3) row-major [kg m^2]; no rows for no leg model.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from rfmpc import jit

_PACKS: dict[tuple, tuple[tuple, object]] = {}
_MAX_PACKS = 64


def packed(build: Callable, *objects):
    """``build(*objects)``, the array(s) a kernel takes for parameter objects, built once and kept
    while the objects are: keyed by their identities (an entry holds its objects, so no other object
    can take their identities while it is kept), at most 64 entries, the oldest dropped first. The
    objects are taken as immutable (frozen parameter dataclasses, tuples of them)."""
    key = (build, *[id(o) for o in objects])
    entry = _PACKS.get(key)
    if entry is None:
        if len(_PACKS) >= _MAX_PACKS:
            del _PACKS[next(iter(_PACKS))]
        entry = _PACKS[key] = (objects, build(*objects))
    return entry[1]


def read_only(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only (a packed parameter table is shared)."""
    array.flags.writeable = False
    return array


# --- kinematics (rfmpc.leg) ----------------------------------------------------------------------
@jit.njit
def foot_kinematics(y0, l1, l2, q0, q1, q2):
    """:func:`rfmpc.leg.foot_kinematics`: (trig (6), foot relative to the ABAD axis point (3) [m],
    Jacobian row-major (9) [m/rad])."""
    c0, s0, c1, s1 = math.cos(q0), math.sin(q0), math.cos(q1), math.sin(q1)
    c2, s2, c12, s12 = math.cos(q2), math.sin(q2), math.cos(q1 + q2), math.sin(q1 + q2)
    x, z = -l1 * s1 - l2 * s12, -l1 * c1 - l2 * c12
    dz1, dz2 = l1 * s1 + l2 * s12, l2 * s12
    jacobian = (
        0.0, z, -l2 * c12,
        -s0 * y0 - c0 * z, -s0 * dz1, -s0 * dz2,
        c0 * y0 - s0 * z, c0 * dz1, c0 * dz2,
    )  # fmt: skip
    return (c0, s0, c1, s1, c2, s2), (x, c0 * y0 - s0 * z, s0 * y0 + c0 * z), jacobian


@jit.njit
def feet_world(p_com_world, R, q, legs, l1, l2, foot_radius):
    """:func:`rfmpc.leg.feet_world`: (4, 3) ground-contact points of the feet in {S} [m]."""
    feet = np.empty((4, 3))
    px, py, pz = p_com_world[0], p_com_world[1], p_com_world[2] - foot_radius
    for leg in range(4):
        _, (x, y, z), _ = foot_kinematics(legs[leg, 0], l1, l2, q[3 * leg], q[3 * leg + 1], q[3 * leg + 2])
        x, y, z = legs[leg, 1] + x, legs[leg, 2] + y, legs[leg, 3] + z
        feet[leg, 0] = px + R[0, 0] * x + R[0, 1] * y + R[0, 2] * z
        feet[leg, 1] = py + R[1, 0] * x + R[1, 1] * y + R[1, 2] * z
        feet[leg, 2] = pz + R[2, 0] * x + R[2, 1] * y + R[2, 2] * z
    return feet


# --- swing-leg dynamics (rfmpc.leg_control, rfmpc.leg_dynamics) ----------------------------------
@jit.njit
def _jacobian_rate(y0, l1, l2, trig, dq):
    """:func:`rfmpc.leg_control._jacobian_rate`: Jdot dq (3) [m/s^2]."""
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


@jit.njit
def _solve_damped(j, r0, r1, r2, damping_squared):
    """:func:`rfmpc.leg_control._solve_damped`: J^T (J J^T + lambda^2 I)^-1 r (3)."""
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = j
    m00 = j00 * j00 + j01 * j01 + j02 * j02 + damping_squared
    m11 = j10 * j10 + j11 * j11 + j12 * j12 + damping_squared
    m22 = j20 * j20 + j21 * j21 + j22 * j22 + damping_squared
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


@jit.njit
def _link_wrench(omega, alpha, accel, link):
    """:func:`rfmpc.leg_dynamics._link_wrench` of one link table row ``link`` (13,)."""
    wx, wy, wz = omega
    ax, ay, az = alpha
    mass, cx, cy, cz = link[0], link[1], link[2], link[3]
    ux, uy, uz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
    fx = mass * (accel[0] + ay * cz - az * cy + wy * uz - wz * uy)
    fy = mass * (accel[1] + az * cx - ax * cz + wz * ux - wx * uz)
    fz = mass * (accel[2] + ax * cy - ay * cx + wx * uy - wy * ux)
    i00, i01, i02, i10, i11, i12, i20, i21, i22 = (
        link[4], link[5], link[6], link[7], link[8], link[9], link[10], link[11], link[12],
    )  # fmt: skip
    hx = i00 * wx + i01 * wy + i02 * wz
    hy = i10 * wx + i11 * wy + i12 * wz
    hz = i20 * wx + i21 * wy + i22 * wz
    nx = i00 * ax + i01 * ay + i02 * az + wy * hz - wz * hy + cy * fz - cz * fy
    ny = i10 * ax + i11 * ay + i12 * az + wz * hx - wx * hz + cz * fx - cx * fz
    nz = i20 * ax + i21 * ay + i22 * az + wx * hy - wy * hx + cx * fy - cy * fx
    return (fx, fy, fz), (nx, ny, nz)


@jit.njit
def _rnea(y0, l1, trig, dq, ddq, links, gravity):
    """:func:`rfmpc.leg_dynamics.rnea` with the leg's links ``links`` (3, 13): joint torques (3) [N m]."""
    c0, s0, c1, s1, c2, s2 = trig
    w0, w1, w2 = dq
    d0, d1, d2 = ddq
    gx, gy, gz = gravity
    a0 = (-gx, -(c0 * gy + s0 * gz), -(c0 * gz - s0 * gy))
    tx, ty, tz = a0[0], a0[1] - w0 * w0 * y0, a0[2] + d0 * y0
    a1 = (c1 * tx - s1 * tz, ty, s1 * tx + c1 * tz)
    omega1 = (c1 * w0, w1, s1 * w0)
    alpha1 = (c1 * d0 - s1 * w0 * w1, d1, s1 * d0 + c1 * w0 * w1)
    (ox, oy, oz), (bx, by, bz), length = omega1, alpha1, -l1
    tx = a1[0] + (by + oz * ox) * length
    ty = a1[1] + (oz * oy - bx) * length
    tz = a1[2] - (ox * ox + oy * oy) * length
    a2 = (c2 * tx - s2 * tz, ty, s2 * tx + c2 * tz)
    px, pz = c2 * ox - s2 * oz, s2 * ox + c2 * oz
    omega2 = (px, oy + w2, pz)
    alpha2 = (c2 * bx - s2 * bz - pz * w2, by + d2, s2 * bx + c2 * bz + px * w2)
    f2, n2 = _link_wrench(omega2, alpha2, a2, links[2])
    f1, n1 = _link_wrench(omega1, alpha1, a1, links[1])
    fx, fy, fz = c2 * f2[0] + s2 * f2[2], f2[1], c2 * f2[2] - s2 * f2[0]
    mx = n1[0] + c2 * n2[0] + s2 * n2[2] - length * fy
    my = n1[1] + n2[1] + length * fx
    mz = n1[2] + c2 * n2[2] - s2 * n2[0]
    fx, fy, fz = f1[0] + fx, f1[1] + fy, f1[2] + fz
    _, n0 = _link_wrench((w0, 0.0, 0.0), (d0, 0.0, 0.0), a0, links[0])
    torque0 = n0[0] + c1 * mx + s1 * mz + y0 * (c1 * fz - s1 * fx)
    return torque0, my, n2[1]


@jit.njit
def _swing_torques(leg, y0, hip, l1, l2, q, dq, p_des, v_des, a_des, gains, links, gravity, damping_squared):
    """:func:`rfmpc.leg_control._swing_torques` of leg ``leg`` (feedback only if ``links`` has no rows)."""
    trig, (x, y, z), j = foot_kinematics(y0, l1, l2, q[0], q[1], q[2])
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = j
    w0, w1, w2 = dq
    ex, ey, ez = p_des[0] - (hip[0] + x), p_des[1] - (hip[1] + y), p_des[2] - (hip[2] + z)
    ux = v_des[0] - (j00 * w0 + j01 * w1 + j02 * w2)
    uy = v_des[1] - (j10 * w0 + j11 * w1 + j12 * w2)
    uz = v_des[2] - (j20 * w0 + j21 * w1 + j22 * w2)
    kp, kd, kp_ff, kd_ff = gains[0], gains[1], gains[2], gains[3]
    fx, fy, fz = kp[0] * ex + kd[0] * ux, kp[1] * ey + kd[1] * uy, kp[2] * ez + kd[2] * uz
    t0, t1, t2 = (
        j00 * fx + j10 * fy + j20 * fz,
        j01 * fx + j11 * fy + j21 * fz,
        j02 * fx + j12 * fy + j22 * fz,
    )
    if links.shape[0] == 0:
        return t0, t1, t2
    jd = _jacobian_rate(y0, l1, l2, trig, dq)
    ddq = _solve_damped(
        j,
        a_des[0] + kp_ff[0] * ex + kd_ff[0] * ux - jd[0],
        a_des[1] + kp_ff[1] * ey + kd_ff[1] * uy - jd[1],
        a_des[2] + kp_ff[2] * ez + kd_ff[2] * uz - jd[2],
        damping_squared,
    )
    h0, h1, h2 = _rnea(y0, l1, trig, dq, ddq, links[leg], gravity)
    return t0 + h0, t1 + h1, t2 + h2


@jit.njit
def leg_torques(q, dq, R, omega, v_com, p_com, stance, forces, targets, velocities, accelerations,
                legs, constants, gains, links):  # fmt: skip
    """:func:`rfmpc.leg_control.leg_torques`: (12,) clipped, finite joint torques [N m].

    ``constants``: thigh and shank lengths [m], the torque limit [N m], g [m/s^2] and lambda^2 of
    the damped J^-1 [m^2/rad^2]; ``links`` without rows: no eq. 47 feed-forward.
    """
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    l1, l2, limit, g, damping_squared = constants[0], constants[1], constants[2], constants[3], constants[4]
    px, py, pz = p_com[0], p_com[1], p_com[2]
    vx, vy, vz = v_com[0], v_com[1], v_com[2]
    wx, wy, wz = omega[0], omega[1], omega[2]
    gravity = (-g * r20, -g * r21, -g * r22)
    torques = np.empty(12)
    for leg in range(4):
        k = 3 * leg
        y0 = legs[leg, 0]
        if stance[leg]:
            j = foot_kinematics(y0, l1, l2, q[k], q[k + 1], q[k + 2])[2]
            j00, j01, j02, j10, j11, j12, j20, j21, j22 = j
            f0, f1, f2 = forces[leg, 0], forces[leg, 1], forces[leg, 2]
            ux = r00 * f0 + r10 * f1 + r20 * f2
            uy = r01 * f0 + r11 * f1 + r21 * f2
            uz = r02 * f0 + r12 * f1 + r22 * f2
            t0 = -(j00 * ux + j10 * uy + j20 * uz)
            t1 = -(j01 * ux + j11 * uy + j21 * uz)
            t2 = -(j02 * ux + j12 * uy + j22 * uz)
        else:
            e0, e1, e2 = targets[leg, 0] - px, targets[leg, 1] - py, targets[leg, 2] - pz
            p0 = r00 * e0 + r10 * e1 + r20 * e2
            p1 = r01 * e0 + r11 * e1 + r21 * e2
            p2 = r02 * e0 + r12 * e1 + r22 * e2
            e0, e1, e2 = velocities[leg, 0] - vx, velocities[leg, 1] - vy, velocities[leg, 2] - vz
            ux = r00 * e0 + r10 * e1 + r20 * e2
            uy = r01 * e0 + r11 * e1 + r21 * e2
            uz = r02 * e0 + r12 * e1 + r22 * e2
            v_leg = (ux - (wy * p2 - wz * p1), uy - (wz * p0 - wx * p2), uz - (wx * p1 - wy * p0))
            e0, e1, e2 = accelerations[leg, 0], accelerations[leg, 1], accelerations[leg, 2]
            a_leg = (
                r00 * e0 + r10 * e1 + r20 * e2,
                r01 * e0 + r11 * e1 + r21 * e2,
                r02 * e0 + r12 * e1 + r22 * e2,
            )
            hip = (legs[leg, 1], legs[leg, 2], legs[leg, 3])
            joints, rates = (q[k], q[k + 1], q[k + 2]), (dq[k], dq[k + 1], dq[k + 2])
            t0, t1, t2 = _swing_torques(
                leg, y0, hip, l1, l2, joints, rates, (p0, p1, p2), v_leg, a_leg, gains, links, gravity,
                damping_squared,
            )  # fmt: skip
        if math.isfinite(t0) and math.isfinite(t1) and math.isfinite(t2):
            torques[k] = min(max(t0, -limit), limit)
            torques[k + 1] = min(max(t1, -limit), limit)
            torques[k + 2] = min(max(t2, -limit), limit)
        else:
            torques[k] = torques[k + 1] = torques[k + 2] = 0.0
    return torques


# --- estimation (rfmpc.estimation) ---------------------------------------------------------------
@jit.njit
def complementary_filter(p, v, anchors, was_stance, R, omega, specific_force, q, dq, stance,
                         legs, gains, constants):  # fmt: skip
    """:meth:`rfmpc.estimation.ComplementaryFilter.update`: one step of the state ``p``, ``v`` (3,)
    each, the touchdown points ``anchors`` (4, 3) and the previous stance ``was_stance`` (4,), all
    in place. ``gains`` (2, 3): K_v, K_p [1/s]; ``constants``: thigh and shank lengths [m], dt [s], g
    [m/s^2], the touchdown points' height (foot sphere centre on the ground) [m] or NaN to trust the
    kinematics.
    """
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    l1, l2, dt, g, touchdown_z = constants[0], constants[1], constants[2], constants[3], constants[4]
    px, py, pz = p[0], p[1], p[2]
    count = 0
    feet0 = feet1 = feet2 = 0.0
    rates0 = rates1 = rates2 = 0.0
    sum0 = sum1 = sum2 = 0.0
    for leg in range(4):
        if not stance[leg]:
            continue
        k = 3 * leg
        _, foot, j = foot_kinematics(legs[leg, 0], l1, l2, q[k], q[k + 1], q[k + 2])
        rx, ry, rz = legs[leg, 1] + foot[0], legs[leg, 2] + foot[1], legs[leg, 3] + foot[2]
        if not was_stance[leg]:
            anchors[leg, 0] = px + r00 * rx + r01 * ry + r02 * rz
            anchors[leg, 1] = py + r10 * rx + r11 * ry + r12 * rz
            anchors[leg, 2] = pz + r20 * rx + r21 * ry + r22 * rz
            if not math.isnan(touchdown_z):
                anchors[leg, 2] = touchdown_z
        w0, w1, w2 = dq[k], dq[k + 1], dq[k + 2]
        count += 1
        feet0, feet1, feet2 = feet0 + rx, feet1 + ry, feet2 + rz
        rates0 += j[0] * w0 + j[1] * w1 + j[2] * w2
        rates1 += j[3] * w0 + j[4] * w1 + j[5] * w2
        rates2 += j[6] * w0 + j[7] * w1 + j[8] * w2
        sum0, sum1, sum2 = sum0 + anchors[leg, 0], sum1 + anchors[leg, 1], sum2 + anchors[leg, 2]
    for leg in range(4):
        was_stance[leg] = stance[leg]
    f0, f1, f2 = specific_force[0], specific_force[1], specific_force[2]
    a0 = r00 * f0 + r01 * f1 + r02 * f2
    a1 = r10 * f0 + r11 * f1 + r12 * f2
    a2 = r20 * f0 + r21 * f1 + r22 * f2 - g
    v0, v1, v2 = v[0], v[1], v[2]
    if count:
        rx, ry, rz = feet0 / count, feet1 / count, feet2 / count
        wx, wy, wz = omega[0], omega[1], omega[2]
        bx = wy * rz - wz * ry + rates0 / count
        by = wz * rx - wx * rz + rates1 / count
        bz = wx * ry - wy * rx + rates2 / count
        e0 = -(r00 * bx + r01 * by + r02 * bz)
        e1 = -(r10 * bx + r11 * by + r12 * bz)
        e2 = -(r20 * bx + r21 * by + r22 * bz)
        c0 = sum0 / count - (r00 * rx + r01 * ry + r02 * rz)
        c1 = sum1 / count - (r10 * rx + r11 * ry + r12 * rz)
        c2 = sum2 / count - (r20 * rx + r21 * ry + r22 * rz)
        a0, a1, a2 = a0 - gains[0, 0] * (v0 - e0), a1 - gains[0, 1] * (v1 - e1), a2 - gains[0, 2] * (v2 - e2)
        d0, d1, d2 = v0 - gains[1, 0] * (px - c0), v1 - gains[1, 1] * (py - c1), v2 - gains[1, 2] * (pz - c2)
    else:
        d0, d1, d2 = v0, v1, v2
    p[0], p[1], p[2] = px + d0 * dt, py + d1 * dt, pz + d2 * dt
    v[0], v[1], v[2] = v0 + a0 * dt, v1 + a1 * dt, v2 + a2 * dt


# --- contact (rfmpc.contact) ---------------------------------------------------------------------
@jit.njit
def knee_momentum_residual(dq_knee, tau_knee, inertia, initial_momentum, integral, residual, gain, dt):
    """:meth:`rfmpc.contact.KneeMomentumObserver.update`: the new residual (4,) [N m], a new array;
    ``integral`` (4,) is advanced in place."""
    out = np.empty(4)
    for leg in range(4):
        integral[leg] += (tau_knee[leg] + residual[leg]) * dt
        r = gain * (inertia[leg] * dq_knee[leg] - initial_momentum[leg] - integral[leg])
        out[leg] = r if math.isfinite(r) else 0.0
    return out


# --- motor energy --------------------------------------------------------------------------------
@jit.njit
def motor_power(tau, dq, loss_per_nm2):
    """sum_j max(tau_j dq_j + loss tau_j^2, 0) [W] over joint torques ``tau`` [N m] and rates ``dq``
    [rad/s]: mechanical power plus copper losses, none recovered (as Python's ``max``, a NaN term
    stays NaN)."""
    total = 0.0
    for j in range(tau.shape[0]):
        p = tau[j] * dq[j] + loss_per_nm2 * tau[j] * tau[j]
        total += 0.0 if 0.0 > p else p
    return total
