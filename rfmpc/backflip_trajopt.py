"""The backflip's trajectory optimisation (paper III-F4): direct collocation on the sagittal single
rigid body, solved by IPOPT through CasADi (the one module besides :mod:`rfmpc.trajopt` that
imports it).

Decision variables: the state (x, z, theta, vx, vz, pitch rate) and the pair forces (front fx, fz,
hind fx, fz) at every knot, and the three phase durations (:class:`rfmpc.backflip.BackflipSpec`;
27 knots by default: 273 variables). Constraints:

- trapezoidal collocation of m p_dd = f_front + f_hind + m g and I_yy theta_dd = tau_y (the pitch
  torques of the pair forces about the CoM), knot spacing T_phase / (knots - 1);
- the fixed contact sequence: the front pair on the stage only in the four-leg stance, the hind
  pair on the ground until the end of the hind stance, no force in flight (forces vanish at each
  lift-off knot);
- unilateral contact and friction, |f_x| <= mu f_z, 0 <= f_z <= the pair's limit;
- kinematic reachability of every stance foot from its hip (distance, and the hip angle of the
  leg's inverse kinematics within the joint range), up to and including its lift-off knot;
- no collision of the body box's corners with the ground and the stage (a smooth step of height
  ``stage_m`` 4 cm behind the front feet);
- the start at rest with the front feet on the stage (:func:`rfmpc.backflip.initial_pose`), and the
  landing upside down (pitch -pi within a tolerance, CoM height in a range, falling, pitch rate
  bounded).

Cost: the squared pair forces integrated over time plus ``smoothness_weight`` times the squared
force change between knots (a convex quadratic: large ground forces penalised, smooth profiles
rewarded).
"""

from __future__ import annotations

import math
import time

import numpy as np

from rfmpc.backflip import (
    BODY_HALF_HEIGHT_M,
    BODY_HALF_LENGTH_M,
    BackflipPlan,
    BackflipSpec,
    initial_pose,
)
from rfmpc.robot import GRAVITY_MPS2, PANTHER, RobotParams

STAGE_EDGE_BEHIND_FOOT_M = 0.04
"""The stage's edge lies this far behind the front feet [m]."""
STAGE_EDGE_SHARPNESS_M = 0.005
"""Width of the smooth step that models the stage's edge in the collision constraint [m]."""
FORCE_SCALE_N = 100.0
"""Forces enter the cost divided by this (keeps IPOPT's numbers of order one)."""


def solve_backflip(spec: BackflipSpec | None = None, robot: RobotParams = PANTHER) -> BackflipPlan:
    """Solve the backflip TO of ``spec`` with IPOPT; the plan carries IPOPT's status.

    Raises:
        ImportError: CasADi is not installed (``pip install .[trajopt]``).
    """
    import casadi as ca  # only the offline optimisation needs CasADi

    spec = BackflipSpec() if spec is None else spec
    n = spec.n_knots
    p0, theta0, front_foot, hind_foot = initial_pose(spec.stage_m, robot)
    mass, inertia, half = robot.mass_kg, robot.inertia_body[1], 0.5 * robot.body_length_m
    opti = ca.Opti()
    X = opti.variable(6, n)
    U = opti.variable(4, n)
    T = opti.variable(3)
    phase = spec.phase_of_knot()
    front_off = spec.knots[0] - 1  # the front pair's lift-off knot
    hind_off = front_off + spec.knots[1] - 1  # the hind pair's lift-off knot
    edge = front_foot[0] - STAGE_EDGE_BEHIND_FOOT_M

    def derivative(x, u):
        r_front, r_hind = ca.DM(front_foot) - x[0:2], ca.DM(hind_foot) - x[0:2]
        torque = r_front[1] * u[0] - r_front[0] * u[1] + r_hind[1] * u[2] - r_hind[0] * u[3]
        return ca.vertcat(x[3], x[4], x[5], (u[0] + u[2]) / mass, (u[1] + u[3]) / mass - GRAVITY_MPS2,
                          torque / inertia)  # fmt: skip

    def hips(x):
        axis = ca.vertcat(ca.cos(x[2]), -ca.sin(x[2]))
        return x[0:2] + half * axis, x[0:2] - half * axis

    opti.subject_to(X[:, 0] == ca.DM([p0[0], p0[1], theta0, 0.0, 0.0, 0.0]))
    for i, (low, high) in enumerate(spec.phase_s_bounds):
        opti.subject_to(opti.bounded(low, T[i], high))
    cost = 0
    for k in range(n):
        x, u = X[:, k], U[:, k]
        if k < n - 1:
            h = T[phase[k]] / (spec.knots[phase[k]] - 1)
            opti.subject_to(
                X[:, k + 1] - x == 0.5 * h * (derivative(x, u) + derivative(X[:, k + 1], U[:, k + 1]))
            )
            cost += h * ca.sumsqr(u / FORCE_SCALE_N)
            cost += spec.smoothness_weight * ca.sumsqr((U[:, k + 1] - u) / FORCE_SCALE_N)
        front_hip, hind_hip = hips(x)
        for off, (fx, fz), foot, hip in (
            (front_off, (u[0], u[1]), front_foot, front_hip),
            (hind_off, (u[2], u[3]), hind_foot, hind_hip),
        ):
            if k < off:
                opti.subject_to(opti.bounded(0.0, fz, spec.max_pair_force_N))
                opti.subject_to(opti.bounded(-spec.friction * fz, fx, spec.friction * fz))
            else:
                opti.subject_to(ca.vertcat(fx, fz) == 0)
            if k > off:  # the foot has left the ground (it still stands on it at the lift-off knot)
                continue
            reach = ca.sumsqr(hip - ca.DM(foot))
            opti.subject_to(opti.bounded(spec.reach_m[0] ** 2, reach, spec.reach_m[1] ** 2))
            opti.subject_to(
                opti.bounded(
                    *spec.hip_range_rad[:1], _hip_angle(x[2], hip, foot, robot), spec.hip_range_rad[1]
                )
            )
        for sx in (-1.0, 1.0):  # the body box's four corners above the ground and the stage
            for sz in (-1.0, 1.0):
                cx = x[0] + sx * BODY_HALF_LENGTH_M * ca.cos(x[2]) + sz * BODY_HALF_HEIGHT_M * ca.sin(x[2])
                cz = x[1] - sx * BODY_HALF_LENGTH_M * ca.sin(x[2]) + sz * BODY_HALF_HEIGHT_M * ca.cos(x[2])
                step = 0.5 * spec.stage_m * (1.0 + ca.tanh((cx - edge) / STAGE_EDGE_SHARPNESS_M))
                opti.subject_to(cz >= step + spec.clearance_m)
    end = X[:, n - 1]
    tolerance = spec.landing_pitch_tolerance_rad
    opti.subject_to(
        opti.bounded(spec.landing_pitch_rad - tolerance, end[2], spec.landing_pitch_rad + tolerance)
    )
    opti.subject_to(opti.bounded(spec.landing_height_m[0], end[1], spec.landing_height_m[1]))
    opti.subject_to(opti.bounded(-spec.max_landing_speed_mps, end[4], 0.0))
    opti.subject_to(opti.bounded(-spec.max_landing_vx_mps, end[3], spec.max_landing_vx_mps))
    opti.subject_to(opti.bounded(-spec.max_landing_rate_radps, end[5], spec.max_landing_rate_radps))
    opti.minimize(cost)
    _initial_guess(opti, X, U, T, spec, p0, theta0, robot)
    opti.solver(
        "ipopt", {"print_time": False}, {"print_level": 0, "max_iter": 3000, "tol": 1e-9, "sb": "yes"}
    )
    start = time.perf_counter()
    try:
        solution = opti.solve()
        stats, values = solution.stats(), solution.value
    except RuntimeError:  # not converged: keep IPOPT's last iterate and status
        stats, values = opti.stats(), opti.debug.value
    elapsed = time.perf_counter() - start
    durations = np.asarray(values(T), dtype=float).reshape(3)
    steps = np.concatenate(
        [np.full(count - 1, durations[i] / (count - 1)) for i, count in enumerate(spec.knots)]
    )
    t = np.concatenate([[0.0], np.cumsum(steps)])
    return BackflipPlan(
        stage_m=spec.stage_m, t=t, phase_end_s=np.cumsum(durations),
        states=np.asarray(values(X), dtype=float).T, forces=np.asarray(values(U), dtype=float).T,
        front_foot=front_foot, hind_foot=hind_foot, variables=int(opti.nx), constraints=int(opti.ng),
        solve_time_s=elapsed, iterations=int(stats.get("iter_count", -1)), status=str(stats["return_status"]),
        cost=float(values(cost)),
    )  # fmt: skip


def _hip_angle(theta, hip, foot, robot: RobotParams):
    """The hip angle of :func:`rfmpc.backflip.sagittal_leg_angles` in CasADi symbols."""
    import casadi as ca

    dx, dz = foot[0] - hip[0], foot[1] + robot.foot_radius_m - hip[1]
    x_b = ca.cos(theta) * dx - ca.sin(theta) * dz
    z_b = ca.sin(theta) * dx + ca.cos(theta) * dz
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    cos_knee = (x_b**2 + z_b**2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    sin_knee = ca.sqrt(ca.fmax(1.0 - cos_knee**2, 1e-9))  # sin(-q_knee) >= 0 on the knee-backward branch
    return ca.atan2(-x_b, -z_b) + ca.atan2(l2 * sin_knee, l1 + l2 * cos_knee)


def _initial_guess(opti, X, U, T, spec: BackflipSpec, p0, theta0: float, robot: RobotParams) -> None:
    """A start for IPOPT: pitch turning linearly to the landing, the CoM rising and falling, the
    weight shared by the stance pairs."""
    durations = np.array([np.mean(bounds) for bounds in spec.phase_s_bounds])
    n = spec.n_knots
    s = np.linspace(0.0, 1.0, n)
    theta = theta0 + (spec.landing_pitch_rad - theta0) * s
    z = p0[1] + 0.15 * np.sin(np.pi * s)
    guess = np.zeros((6, n))
    guess[0], guess[1], guess[2] = p0[0] - 0.1 * s, z, theta
    guess[5] = (spec.landing_pitch_rad - theta0) / durations.sum()
    weight = robot.mass_kg * GRAVITY_MPS2
    forces = np.zeros((4, n))
    front_off = spec.knots[0] - 1
    hind_off = front_off + spec.knots[1] - 1
    forces[1, :front_off] = 0.5 * weight
    forces[3, :front_off] = 0.5 * weight
    forces[3, front_off:hind_off] = 1.5 * weight
    opti.set_initial(X, guess)
    opti.set_initial(U, forces)
    opti.set_initial(T, durations)


def pitch_upright_time(plan: BackflipPlan) -> float:
    """When the plan's body passes upright (theta = -pi/2) [s] (NaN if it never does)."""
    t = np.linspace(plan.t[0], plan.t[-1], 2001)
    theta = plan.sample(t)[0][:, 2]
    crossed = np.flatnonzero(theta <= -0.5 * math.pi)
    return float(t[crossed[0]]) if crossed.size else float("nan")
