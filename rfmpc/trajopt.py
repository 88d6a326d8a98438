"""Offline trajectory optimisation of the twist jump off a slope (paper III-D and III-F2).

Single shooting over three phases with fixed timing: all four feet on the slope (0.1 s), hind feet
only (0.1 s), flight (0.3 s). The variables are the constant ground-reaction force of every leg in
each stance phase (4 legs x 2 phases x 3 = 24; the front legs' phase-2 forces are fixed at zero).
The cost weighs control effort against the deviation from the landing pose (level, facing away from
the slope, i.e. yaw pi). Constraints: fixed initial state; bounded final state; friction pyramid and
normal-force bounds in the slope frame; kinematic reachability (foot within reach of its shoulder);
collision avoidance (CoM and body ends above the slope and the ground). Solved with CasADi/IPOPT.

The terrain: a slope rising toward +x meets the level ground z = 0 (the design slope has its foot at
x = 0); the robot stands on the slope facing uphill (+x) and jumps backward onto the level ground.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rfmpc.gait import TIME_EPS_S
from rfmpc.reference import HorizonReference
from rfmpc.robot import GRAVITY_MPS2, PANTHER, RobotParams
from rfmpc.so3 import rot_y, rot_z
from rfmpc.srb import GRAVITY_WORLD, BodyState, rk4_step


@dataclass(frozen=True)
class TwistJumpSpec:
    """Parameters of the twist jump (SI units, angles in radians).

    Attributes:
        slope_rad: slope angle beta of the terrain (paper: 45 degrees, 53.6 in the robustness test).
        design_slope_rad: the slope the initial CoM position is laid out for (45 degrees).
        four_leg_s, hind_s, flight_s: phase durations (paper: 0.1, 0.1, 0.3).
        hind_feet_from_edge_m: distance along the slope from its foot to the hind feet.
        mu: friction coefficient of the pyramid in the slope frame.
        max_normal_force_N: per-leg normal-force bound.
        reach_m: maximum foot-to-shoulder distance (legs 0.14 + 0.14 m).
        clearance_m: minimum CoM height above slope and ground; body ends keep half of it.
        landing_height_m: CoM height above the ground at the end of the flight (nominal z0).
        liftoff_nose_up_min: lower bound on the z-component of the body x-axis at lift-off; the
            backflip direction (without it IPOPT finds a plain half twist that never comes near
            the singular pose: min kappa^-1 0.35, measured).
        dt_s: shooting step of the optimisation model.
    """

    slope_rad: float = np.deg2rad(45.0)
    design_slope_rad: float = np.deg2rad(45.0)
    four_leg_s: float = 0.1
    hind_s: float = 0.1
    flight_s: float = 0.3
    hind_feet_from_edge_m: float = 0.03
    mu: float = 0.8
    max_normal_force_N: float = 120.0
    reach_m: float = 0.27
    clearance_m: float = 0.08
    landing_height_m: float = 0.2
    liftoff_nose_up_min: float = 0.995
    dt_s: float = 0.005

    @property
    def duration_s(self) -> float:
        """Total time of the manoeuvre [s]."""
        return self.four_leg_s + self.hind_s + self.flight_s

    @property
    def slope_normal(self) -> np.ndarray:
        """(3,) unit normal of the slope in {S}."""
        return rot_y(-self.slope_rad) @ np.array([0.0, 0.0, 1.0])

    def phase_of(self, t_s: np.ndarray | float) -> np.ndarray:
        """0 (four legs), 1 (hind legs) or 2 (flight) at times ``t_s``."""
        t = np.asarray(t_s, dtype=float) + TIME_EPS_S  # as the gait FSM: on a switch is after it
        return np.where(t < self.four_leg_s, 0, np.where(t < self.four_leg_s + self.hind_s, 1, 2))

    def contact(self, t_s: np.ndarray | float) -> np.ndarray:
        """Shape(t) + (4,) bool: legs on the slope at ``t_s``."""
        phase = self.phase_of(t_s)
        front = phase == 0
        hind = phase <= 1
        return np.stack([front, front, hind, hind], axis=-1)


def initial_configuration(spec: TwistJumpSpec, robot: RobotParams = PANTHER) -> tuple[BodyState, np.ndarray]:
    """The robot at rest on the slope, body parallel to it, facing uphill; feet (4, 3) on the slope.

    The CoM starts where it does on the design slope (``design_slope_rad``, hind feet
    ``hind_feet_from_edge_m`` up from the slope's foot); on another slope angle the slope plane is
    turned about the point below the CoM, so a changed slope perturbs the initial orientation and
    the feet, not the CoM (the paper's robustness test, III-D).
    """
    design = rot_y(-spec.design_slope_rad)
    design_centre = (spec.hind_feet_from_edge_m + 0.5 * robot.body_length_m) * (
        design @ np.array([1.0, 0.0, 0.0])
    )
    p_com = design_centre + robot.nominal_height_m * (design @ np.array([0.0, 0.0, 1.0]))
    rotation = rot_y(-spec.slope_rad)
    shoulders_in_plane = robot.shoulder_positions_body * np.array([1.0, 1.0, 0.0])
    feet = slope_point(spec, robot) + shoulders_in_plane @ rotation.T
    return BodyState(p_com, np.zeros(3), rotation, np.zeros(3)), feet


def slope_point(spec: TwistJumpSpec, robot: RobotParams = PANTHER) -> np.ndarray:
    """(3,) the point of the slope plane below the initial CoM (the plane is that point and the normal)."""
    design = rot_y(-spec.design_slope_rad)
    centre = (spec.hind_feet_from_edge_m + 0.5 * robot.body_length_m) * (design @ np.array([1.0, 0.0, 0.0]))
    p_com = centre + robot.nominal_height_m * (design @ np.array([0.0, 0.0, 1.0]))
    return p_com - robot.nominal_height_m * spec.slope_normal


def terrain_clearance(
    points_world: np.ndarray, spec: TwistJumpSpec, robot: RobotParams = PANTHER
) -> np.ndarray:
    """(K,) height of points above the terrain, the higher of the slope plane and the ground z = 0 [m].

    The slope plane lies below the ground on the level side and above it on the slope side, so the
    clearance is the smaller of the two signed distances.
    """
    points = np.atleast_2d(points_world)
    return np.minimum((points - slope_point(spec, robot)) @ spec.slope_normal, points[:, 2])


LANDING_ROTATION = rot_z(np.pi)
"""Level and facing -x, away from the slope."""


@dataclass(frozen=True)
class TwistJumpSolution:
    """The optimal constant forces (2 phases, 4 legs, 3) in {S} [N] and IPOPT's report."""

    forces_world: np.ndarray
    cost: float
    success: bool
    solver_status: str
    solve_time_s: float


def solve_twist_jump(spec: TwistJumpSpec, robot: RobotParams = PANTHER) -> TwistJumpSolution:
    """Solve the twist-jump TO with IPOPT (single shooting, Lie-Euler steps of ``spec.dt_s``)."""
    import casadi as ca  # only the offline optimisation needs CasADi

    start_state, feet = initial_configuration(spec, robot)
    plane_offset = float(slope_point(spec, robot) @ spec.slope_normal)
    n_steps = round(spec.duration_s / spec.dt_s)
    h = spec.dt_s
    mass = robot.mass_kg
    inertia = np.diag(robot.inertia_matrix)
    normal = spec.slope_normal
    tangent_x = rot_y(-spec.slope_rad) @ np.array([1.0, 0.0, 0.0])
    tangent_y = np.array([0.0, 1.0, 0.0])

    variables = ca.SX.sym("u", 24)
    forces = ca.reshape(variables, 3, 8)  # column 4 * phase + leg

    def hat(w):
        return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0))

    def cayley(w):
        w_hat = hat(w)
        return ca.SX.eye(3) + 4.0 / (4.0 + ca.dot(w, w)) * (w_hat + 0.5 * w_hat @ w_hat)

    p = ca.SX(start_state.p_com_world)
    v = ca.SX(np.zeros(3))
    rotation = ca.SX(start_state.R_world_from_body)
    omega = ca.SX(np.zeros(3))
    constraints, lower, upper = [], [], []

    def bound(expression, low, high):
        constraints.append(expression)
        lower.append(low)
        upper.append(high)

    effort = 0
    liftoff_step = round((spec.four_leg_s + spec.hind_s) / h) - 1
    shoulders_body = robot.shoulder_positions_body
    ends_body = np.array([[0.5 * robot.body_length_m, 0.0, 0.0], [-0.5 * robot.body_length_m, 0.0, 0.0]])
    for step in range(n_steps):
        t = step * h
        phase = int(spec.phase_of(t + 0.5 * h))
        contact = spec.contact(t + 0.5 * h)
        total_force = ca.SX(np.zeros(3))
        torque = ca.SX(np.zeros(3))
        if phase < 2:
            for leg in range(4):
                if contact[leg]:
                    u = forces[:, 4 * phase + leg]
                    total_force += u
                    torque += ca.cross(ca.SX(feet[leg]) - p, u)
                    effort += h * ca.dot(u, u)
                    shoulder = p + rotation @ ca.SX(shoulders_body[leg])
                    reach = shoulder - ca.SX(feet[leg])
                    bound(ca.dot(reach, reach), 0.0, spec.reach_m**2)
        acceleration = total_force / mass + GRAVITY_WORLD
        inertia_omega = inertia * omega
        omega_dot = (rotation.T @ torque - ca.cross(omega, inertia_omega)) / inertia
        omega_mid = omega + 0.5 * h * omega_dot
        p = p + h * v + 0.5 * h * h * acceleration
        v = v + h * acceleration
        rotation = rotation @ cayley(h * omega_mid)
        omega = omega + h * omega_dot
        if step == liftoff_step:
            # The backflip: at lift-off the nose points up (body x-axis near vertical, the Euler-
            # singular region the paper's reference passes during the hind stance).
            bound(rotation[2, 0], spec.liftoff_nose_up_min, 1.0)
        if phase == 2 or step == n_steps - 1:
            bound(ca.dot(p, ca.SX(normal)) - plane_offset, spec.clearance_m, ca.inf)  # above the slope
            bound(p[2], spec.clearance_m, ca.inf)  # above the ground
            for end in ends_body:
                corner = p + rotation @ ca.SX(end)
                bound(ca.dot(corner, ca.SX(normal)) - plane_offset, 0.5 * spec.clearance_m, ca.inf)
                bound(corner[2], 0.5 * spec.clearance_m, ca.inf)
    # bounded final state: over level ground, at landing height, moderate spin
    bound(p[0], -0.8, -0.1)
    bound(p[1], -0.15, 0.15)
    bound(p[2], spec.landing_height_m - 0.03, spec.landing_height_m + 0.1)
    for axis in range(3):
        bound(omega[axis], -8.0, 8.0)
    for phase in range(2):
        for leg in range(4):
            u = forces[:, 4 * phase + leg]
            u_n = ca.dot(u, ca.SX(normal))
            bound(u_n, 0.0, spec.max_normal_force_N)
            for tangent in (tangent_x, tangent_y):
                u_t = ca.dot(u, ca.SX(tangent))
                bound(u_t - spec.mu * u_n, -ca.inf, 0.0)
                bound(u_t + spec.mu * u_n, 0.0, ca.inf)
    landing_error = rotation - ca.SX(LANDING_ROTATION)
    cost = 1e-3 * effort + 10.0 * ca.sumsqr(landing_error) + 0.1 * ca.sumsqr(omega)
    front_phase_two = [3 * 4 + 3 * leg + axis for leg in (0, 1) for axis in range(3)]  # 4*1+leg columns
    lbx = -np.inf * np.ones(24)
    ubx = np.inf * np.ones(24)
    lbx[front_phase_two] = 0.0
    ubx[front_phase_two] = 0.0
    guess = np.zeros((8, 3))
    guess[:4] = 0.25 * mass * GRAVITY_MPS2 * normal
    guess[6:8] = 0.5 * mass * GRAVITY_MPS2 * normal
    solver = ca.nlpsol(
        "twist_jump",
        "ipopt",
        {"x": variables, "f": cost, "g": ca.vertcat(*constraints)},
        {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 500, "ipopt.tol": 1e-8},
    )
    started = time.perf_counter()
    result = solver(
        x0=guess.reshape(-1), lbx=lbx, ubx=ubx, lbg=np.array(lower, float), ubg=np.array(upper, float)
    )
    elapsed = time.perf_counter() - started
    stats = solver.stats()
    solution = np.asarray(result["x"]).reshape(8, 3).reshape(2, 4, 3)
    return TwistJumpSolution(
        forces_world=solution,
        cost=float(result["f"]),
        success=bool(stats["success"]),
        solver_status=str(stats["return_status"]),
        solve_time_s=elapsed,
    )


@dataclass(frozen=True)
class ReferenceTrajectory:
    """States of the open-loop plant under the optimal forces, every ``dt_s`` from t = 0.

    Attributes:
        t: (K,) [s]; p, v: (K, 3); R: (K, 3, 3); omega: (K, 3) body; forces: (K, 4, 3) applied.
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    forces: np.ndarray

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Nearest-sample p, v, R, omega at ``times`` (clamped to the trajectory's span)."""
        index = np.clip(np.rint(np.asarray(times) / (self.t[1] - self.t[0])).astype(int), 0, len(self.t) - 1)
        return self.p[index], self.v[index], self.R[index], self.omega[index]


def reference_trajectory(
    spec: TwistJumpSpec, forces_world: np.ndarray, robot: RobotParams = PANTHER, dt_s: float = 1e-3
) -> ReferenceTrajectory:
    """Forward-simulate the SRB plant (RKMK4) with the phase forces (2, 4, 3): the reference X_d, U_d."""
    state, feet = initial_configuration(spec, robot)
    steps = round(spec.duration_s / dt_s)
    log = {k: [] for k in ("t", "p", "v", "R", "omega", "forces")}
    for step in range(steps + 1):
        t = step * dt_s
        phase = int(spec.phase_of(t))
        applied = (
            np.zeros((4, 3)) if phase == 2 else np.where(spec.contact(t)[:, None], forces_world[phase], 0.0)
        )
        for key, value in zip(
            log, (t, state.p_com_world, state.v_com_world, state.R_world_from_body, state.omega_body, applied)
        ):
            log[key].append(value)
        state = rk4_step(state, applied, feet, robot, dt_s)
    return ReferenceTrajectory(**{k: np.asarray(v) for k, v in log.items()})


class TwistJumpContacts:
    """The jump's fixed contact sequence as a :class:`rfmpc.locomotion.ContactPlan`."""

    def __init__(self, spec: TwistJumpSpec) -> None:
        self.spec = spec

    @property
    def stance_duration_s(self) -> float:
        """The hind legs' stance (both stance phases) [s]."""
        return self.spec.four_leg_s + self.spec.hind_s

    def in_stance(self, t: float) -> np.ndarray:
        """(4,) bool legs on the slope."""
        return self.spec.contact(t)

    def swing_progress(self, t: float) -> np.ndarray:
        """(4,) time since lift-off over the flight, clipped to [0, 1]; 0 while in stance."""
        spec = self.spec
        liftoff = np.array(
            [spec.four_leg_s, spec.four_leg_s, spec.four_leg_s + spec.hind_s, spec.four_leg_s + spec.hind_s]
        )
        progress = np.clip((t - liftoff) / (spec.duration_s - liftoff), 0.0, 1.0)
        return np.where(self.in_stance(t), 0.0, progress)

    def contact_schedule(self, t: float, n_steps: int, dt_s: float) -> np.ndarray:
        """(n_steps, 4) bool contacts at t + k dt_s."""
        return self.spec.contact(t + dt_s * np.arange(n_steps))


class TwistJumpReference:
    """The optimised trajectory X_d and forces U_d as a :class:`rfmpc.locomotion.ReferenceSource`."""

    def __init__(self, trajectory: ReferenceTrajectory) -> None:
        self.trajectory = trajectory

    def horizon(
        self, t_s: float, contact: np.ndarray, dt_pred_s: float, state: BodyState, p_feet_world: np.ndarray
    ):
        """Samples of X_d at t + k T_pred (k = 0..N) and U_d at k = 0..N-1 (zero where not in contact)."""
        n = contact.shape[0]
        times = t_s + dt_pred_s * np.arange(n + 1)
        p, v, rotations, omega = self.trajectory.sample(times)
        step = self.trajectory.t[1] - self.trajectory.t[0]
        index = np.clip(np.rint(times[:-1] / step).astype(int), 0, len(self.trajectory.t) - 1)
        forces = np.where(contact[:, :, None], self.trajectory.forces[index], 0.0)
        return HorizonReference(p, v, rotations, omega, forces, contact)
