"""Compiled kernels of the single-rigid-body plant (numba, :func:`rfmpc.jit.njit`).

Each kernel restates, operation for operation and in the same order, a numpy function that stays
the readable oracle (and is what ``with rfmpc.jit.kernels("numpy"):`` runs):

* :func:`integrate`: consecutive steps of :func:`rfmpc.srb.rk4_step` (RKMK4 on eq. 4) under one set
  of held forces, feet and external wrench, all of a held interval in one call (:func:`rk4_steps`
  on a :class:`rfmpc.srb.BodyState`);
* :func:`transmitted`: :meth:`envs.srb_sim.SRBSimulator.transmitted` (no pull, friction cone);
* :func:`held_step`: one held interval of :meth:`envs.srb_sim.SRBSimulator.step` on fixed ground
  (kinematic feet, touchdown projection, stance forces, friction, integration);
* :func:`joint_angles`: :meth:`envs.srb_backend.SRBBackend.joint_angles`, the inverse kinematics
  (:func:`rfmpc.leg.inverse_kinematics`) of the four kinematic feet.

Results agree with the oracles to rounding, not to the bit: numpy's 3 x 3 products go through
BLAS, and the compiled code may fuse multiply-adds; the tests require 1e-9 over 2 s rollouts.

Frames and units as in :mod:`rfmpc.srb`: positions [m] and forces [N] in the world frame {S},
``R`` the body-to-world rotation, ``omega`` the body angular velocity in {B} [rad/s].
"""

from __future__ import annotations

import math

import numpy as np

from rfmpc.jit import njit
from rfmpc.robot import GRAVITY_MPS2, RobotParams
from rfmpc.srb import BodyState, ExternalWrench


@njit
def _cross(a, b):
    """a x b of two 3-tuples of floats."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit
def _rotate(theta, v):
    """exp(hat(theta)) v (Rodrigues' formula, Taylor series below |theta| = 1e-4), as
    ``rfmpc.srb._rotate``."""
    t2 = theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2]
    if t2 < 1e-8:
        a, b = 1.0 - t2 / 6.0 + t2 * t2 / 120.0, 0.5 - t2 / 24.0 + t2 * t2 / 720.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    c = _cross(theta, v)
    d = _cross(theta, c)
    return (v[0] + a * c[0] + b * d[0], v[1] + a * c[1] + b * d[1], v[2] + a * c[2] + b * d[2])


@njit
def _exp_times(r, x, y, z, out):
    """out = r exp(hat((x, y, z))) for (3, 3) arrays, the exponential as :func:`rfmpc.so3.exp`."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:
        a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
        b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
        c = 1.0 - t2 / 2.0 + t2 * t2 / 24.0
    else:
        t = math.sqrt(t2)
        c = math.cos(t)
        a, b = math.sin(t) / t, (1.0 - c) / t2
    bx, by, bz = b * x, b * y, b * z
    e = (
        (c + bx * x, bx * y - a * z, bx * z + a * y),
        (bx * y + a * z, c + by * y, by * z - a * x),
        (bx * z - a * y, by * z + a * x, c + bz * z),
    )
    for i in range(3):
        for j in range(3):
            out[i, j] = r[i, 0] * e[0][j] + r[i, 1] * e[1][j] + r[i, 2] * e[2][j]


@njit
def _derivative(p, theta, omega, torque_feet, feet_force, r0, inertia, has_external, point, push):
    """(theta_dot, omega_dot) of one RKMK4 stage, as the ``derivative`` closure of
    :func:`rfmpc.srb.rk4_step`: eq. 4's angular part at R = r0 exp(hat(theta)), and
    theta_dot = dexp^-1_{-theta}(omega) to the theta^2 term."""
    c = _cross(p, feet_force)
    torque = (torque_feet[0] - c[0], torque_feet[1] - c[1], torque_feet[2] - c[2])  # in {S}
    if has_external:
        x, y, z = _rotate(theta, point)
        lever = (
            r0[0, 0] * x + r0[0, 1] * y + r0[0, 2] * z,
            r0[1, 0] * x + r0[1, 1] * y + r0[1, 2] * z,
            r0[2, 0] * x + r0[2, 1] * y + r0[2, 2] * z,
        )
        c = _cross(lever, push)
        torque = (torque[0] + c[0], torque[1] + c[1], torque[2] + c[2])
    x, y, z = torque
    torque_body = _rotate(  # R^T torque = exp(-theta^) r0^T torque
        (-theta[0], -theta[1], -theta[2]),
        (
            r0[0, 0] * x + r0[1, 0] * y + r0[2, 0] * z,
            r0[0, 1] * x + r0[1, 1] * y + r0[2, 1] * z,
            r0[0, 2] * x + r0[1, 2] * y + r0[2, 2] * z,
        ),
    )
    gyroscopic = _cross(omega, (inertia[0] * omega[0], inertia[1] * omega[1], inertia[2] * omega[2]))
    omega_dot = (
        (torque_body[0] - gyroscopic[0]) / inertia[0],
        (torque_body[1] - gyroscopic[1]) / inertia[1],
        (torque_body[2] - gyroscopic[2]) / inertia[2],
    )
    twist = _cross(theta, omega)
    turn = _cross(theta, twist)
    k = 1.0 / 12.0
    theta_dot = (
        omega[0] + 0.5 * twist[0] + k * turn[0],
        omega[1] + 0.5 * twist[1] + k * turn[1],
        omega[2] + 0.5 * twist[2] + k * turn[2],
    )
    return theta_dot, omega_dot


@njit
def _scaled(k, y):
    """k y for a 3-tuple y."""
    return (k * y[0], k * y[1], k * y[2])


@njit
def _plus(x, k, y):
    """x + k y for 3-tuples x, y."""
    return (x[0] + k * y[0], x[1] + k * y[1], x[2] + k * y[2])


@njit
def integrate(p, v, R, omega, forces, feet, mass, inertia, has_external, push, point, dt, steps):
    """``steps`` RKMK4 steps of ``dt`` [s] under held inputs (:func:`rfmpc.srb.rk4_step` repeated).

    Args:
        p, v, omega: (3,) CoM position [m] and velocity [m/s] in {S}, body angular velocity [rad/s].
        R: (3, 3) body-to-world rotation.
        forces: (4, 3) ground-reaction forces in {S} [N] at the (4, 3) ``feet`` [m].
        mass: body mass [kg]; inertia: (3, 3) the diagonal body inertia I_B [kg m^2] (principal
            axes; only its diagonal is read).
        has_external: whether the wrench ``push`` (3,) [N] in {S} at ``point`` (3,) in {B} relative
            to the CoM [m] acts.
        dt: step [s]; steps: how many.

    Returns:
        (p, v, R, omega) after the steps, new arrays.
    """
    # held inputs: sum_i r_i x u_i = sum_i p_f,i x u_i - p x sum_i u_i, so only p x F varies
    feet_force = torque_feet = (0.0, 0.0, 0.0)
    for i in range(4):
        f = (forces[i, 0], forces[i, 1], forces[i, 2])
        c = _cross((feet[i, 0], feet[i, 1], feet[i, 2]), f)
        feet_force = (feet_force[0] + f[0], feet_force[1] + f[1], feet_force[2] + f[2])
        torque_feet = (torque_feet[0] + c[0], torque_feet[1] + c[1], torque_feet[2] + c[2])
    total = feet_force
    if has_external:
        total = (total[0] + push[0], total[1] + push[1], total[2] + push[2])
    inertia_t = (inertia[0, 0], inertia[1, 1], inertia[2, 2])
    p_ddot = _plus((0.0, 0.0, -GRAVITY_MPS2), 1.0 / mass, total)
    point_t, push_t = (point[0], point[1], point[2]), (push[0], push[1], push[2])
    r0, r_end = R.copy(), np.empty((3, 3))
    p0, v0, w0 = (p[0], p[1], p[2]), (v[0], v[1], v[2]), (omega[0], omega[1], omega[2])
    h = 0.5 * dt
    half, full = 0.5 * h * h, 0.5 * dt * dt
    sixth = dt / 6.0
    zero = (0.0, 0.0, 0.0)
    for _ in range(steps):
        # translation under a constant force is exact: p(t) = p0 + v0 t + a t^2 / 2
        p_half = (
            p0[0] + h * v0[0] + half * p_ddot[0],
            p0[1] + h * v0[1] + half * p_ddot[1],
            p0[2] + h * v0[2] + half * p_ddot[2],
        )
        args = (torque_feet, feet_force, r0, inertia_t, has_external, point_t, push_t)
        t1, a1 = _derivative(p0, zero, w0, *args)
        t2, a2 = _derivative(p_half, _scaled(h, t1), _plus(w0, h, a1), *args)
        t3, a3 = _derivative(p_half, _scaled(h, t2), _plus(w0, h, a2), *args)
        p1 = (
            p0[0] + dt * v0[0] + full * p_ddot[0],
            p0[1] + dt * v0[1] + full * p_ddot[1],
            p0[2] + dt * v0[2] + full * p_ddot[2],
        )
        t4, a4 = _derivative(p1, _scaled(dt, t3), _plus(w0, dt, a3), *args)
        theta = (
            sixth * (t1[0] + 2.0 * t2[0] + 2.0 * t3[0] + t4[0]),
            sixth * (t1[1] + 2.0 * t2[1] + 2.0 * t3[1] + t4[1]),
            sixth * (t1[2] + 2.0 * t2[2] + 2.0 * t3[2] + t4[2]),
        )
        w0 = (
            w0[0] + sixth * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0]),
            w0[1] + sixth * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1]),
            w0[2] + sixth * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2]),
        )
        _exp_times(r0, theta[0], theta[1], theta[2], r_end)
        r0[:, :] = r_end
        v0 = _plus(v0, dt, p_ddot)
        p0 = p1
    return np.array(p0), np.array(v0), r_end, np.array(w0)


@njit
def transmitted(forces, normal, friction):
    """(4, 3) forces [N] a ground with unit ``normal`` (3,) and Coulomb coefficient ``friction``
    can transmit of the (4, 3) ``forces``: no pull, the tangential part clipped to the cone."""
    out = np.empty((4, 3))
    n0, n1, n2 = normal[0], normal[1], normal[2]
    for i in range(4):
        f0, f1, f2 = forces[i, 0], forces[i, 1], forces[i, 2]
        along = f0 * n0 + f1 * n1 + f2 * n2
        pressing = max(along, 0.0)
        t0, t1, t2 = f0 - along * n0, f1 - along * n1, f2 - along * n2
        size = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        limit = friction * pressing
        scale = limit / max(size, 1e-12) if size > limit else 1.0
        out[i, 0] = pressing * n0 + scale * t0
        out[i, 1] = pressing * n1 + scale * t1
        out[i, 2] = pressing * n2 + scale * t2
    return out


@njit
def held_step(
    p, v, R, omega, feet, was_stance, stance, swing_feet, forces, ground_point, ground_normal,
    has_friction, friction, has_external, push, point, mass, inertia, dt, steps,
):  # fmt: skip
    """One held interval of the plant on fixed ground: ``steps`` RKMK4 steps of ``dt`` [s].

    Updates ``feet`` (4, 3) in place (swing legs: ``swing_feet``; legs touching down, in stance now
    and not in ``was_stance``: ``swing_feet`` projected along the normal onto the plane through
    ``ground_point``) and ``was_stance`` (4,) to ``stance``; applies ``forces`` (4, 3) on the stance
    legs, through :func:`transmitted` when ``has_friction``. The other arguments and the result as
    in :func:`integrate`.
    """
    n0, n1, n2 = ground_normal[0], ground_normal[1], ground_normal[2]
    applied = np.zeros((4, 3))
    for i in range(4):
        if not stance[i]:
            feet[i, 0], feet[i, 1], feet[i, 2] = swing_feet[i, 0], swing_feet[i, 1], swing_feet[i, 2]
            continue
        if not was_stance[i]:
            x, y, z = swing_feet[i, 0], swing_feet[i, 1], swing_feet[i, 2]
            height = (x - ground_point[0]) * n0 + (y - ground_point[1]) * n1 + (z - ground_point[2]) * n2
            feet[i, 0], feet[i, 1], feet[i, 2] = x - height * n0, y - height * n1, z - height * n2
        applied[i, 0], applied[i, 1], applied[i, 2] = forces[i, 0], forces[i, 1], forces[i, 2]
    for i in range(4):
        was_stance[i] = stance[i]
    if has_friction:
        applied = transmitted(applied, ground_normal, friction)
    return integrate(p, v, R, omega, applied, feet, mass, inertia, has_external, push, point, dt, steps)


@njit
def held_span(p, v, R, omega, feet, was_stance, stance_grid, swing_feet, forces, ground_point, ground_normal,
              has_friction, friction, mass, inertia, physics_dt, max_held_dt, t):  # fmt: skip
    """The physics steps of a (n, 4) bool ``stance_grid`` (row k: the legs in stance over step k of
    ``physics_dt`` [s]) on fixed ground under held ``forces`` and ``swing_feet`` (4, 3), no external
    wrench: one :func:`held_step` per run of equal rows, in RKMK4 steps of at most ``max_held_dt``
    [s], as :meth:`envs.srb_sim.SRBSimulator.step` takes them one run at a time.

    Returns:
        (p, v, R, omega) after the last step and the time ``t`` [s] advanced by each run's
        duration in turn.
    """
    no_wrench = np.zeros(3)
    n = stance_grid.shape[0]
    start = 0
    while start < n:
        end = start + 1
        while end < n and (
            stance_grid[end, 0] == stance_grid[start, 0] and stance_grid[end, 1] == stance_grid[start, 1]
            and stance_grid[end, 2] == stance_grid[start, 2] and stance_grid[end, 3] == stance_grid[start, 3]
        ):  # fmt: skip
            end += 1
        duration = (end - start) * physics_dt
        pieces = max(1, math.ceil(duration / max_held_dt - 1e-9))
        p, v, R, omega = held_step(
            p, v, R, omega, feet, was_stance, stance_grid[start], swing_feet, forces, ground_point,
            ground_normal, has_friction, friction, False, no_wrench, no_wrench, mass, inertia,
            duration / pieces, pieces,
        )  # fmt: skip
        t += duration
        start = end
    return p, v, R, omega, t


@njit
def joint_angles(p, R, feet, foot_radius, hips, abad_offsets, l1, l2):
    """(12,) joint angles [rad] that put the (4, 3) foot contact points ``feet`` [m] in {S} where
    they are for the body at ``p`` (3,) [m], ``R`` (3, 3): each foot sphere's centre,
    ``foot_radius`` [m] above its contact point, relative to its leg's ABAD axis point ``hips``
    (4, 3) in {B}, through :func:`rfmpc.leg.inverse_kinematics` (knee backward, targets out of
    reach moved onto the workspace boundary) with the legs' lateral offsets ``abad_offsets`` (4,)
    (SIDE * abad_offset_m) and link lengths ``l1``, ``l2`` [m]. Non-finite inputs give NaN."""
    q = np.empty(12)
    low, high = abs(l1 - l2) + 1e-9, l1 + l2 - 1e-9
    for leg in range(4):
        c0, c1, c2 = feet[leg, 0] - p[0], feet[leg, 1] - p[1], feet[leg, 2] + foot_radius - p[2]
        x = c0 * R[0, 0] + c1 * R[1, 0] + c2 * R[2, 0] - hips[leg, 0]
        y = c0 * R[0, 1] + c1 * R[1, 1] + c2 * R[2, 1] - hips[leg, 1]
        z = c0 * R[0, 2] + c1 * R[1, 2] + c2 * R[2, 2] - hips[leg, 2]
        d = abad_offsets[leg]
        # ABAD: rotate (y, z) so the leg plane is at lateral offset d; the in-plane height is -h
        yz = math.hypot(y, z)
        h = math.sqrt(max(yz * yz - d * d, 1e-12))
        q_abad = math.atan2(z, y) - math.atan2(-h, d)
        q_abad = (q_abad + math.pi) % (2.0 * math.pi) - math.pi
        # HIP/KNEE: planar 2-link reaching (x, -h)
        reach = min(max(math.hypot(x, h), low), high)
        cos_knee = (reach * reach - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        q_knee = -math.acos(min(max(cos_knee, -1.0), 1.0))
        offset = math.atan2(l2 * math.sin(-q_knee), l1 + l2 * math.cos(q_knee))
        q[3 * leg], q[3 * leg + 1], q[3 * leg + 2] = q_abad, math.atan2(-x, h) + offset, q_knee
    return q


_NO_WRENCH = np.zeros(3)


def rk4_steps(
    state: BodyState,
    forces_world: np.ndarray,
    p_feet_world: np.ndarray,
    robot: RobotParams,
    dt: float,
    steps: int,
    external: ExternalWrench | None = None,
) -> BodyState:
    """``steps`` consecutive :func:`rfmpc.srb.rk4_step` of ``dt`` [s] under the same held forces
    (4, 3), feet (4, 3) and external wrench, in one call of :func:`integrate`."""
    push, point = (
        (_NO_WRENCH, _NO_WRENCH) if external is None else (external.force_world, external.point_body)
    )
    f64 = np.ascontiguousarray
    return BodyState(
        *integrate(
            f64(state.p_com_world, dtype=float), f64(state.v_com_world, dtype=float),
            f64(state.R_world_from_body, dtype=float), f64(state.omega_body, dtype=float),
            f64(forces_world, dtype=float), f64(p_feet_world, dtype=float), robot.mass_kg,
            robot.inertia_matrix, external is not None, f64(push, dtype=float), f64(point, dtype=float),
            float(dt), int(steps),
        )
    )  # fmt: skip
