"""Nonlinear single-rigid-body (SRB) dynamics, paper eq. 4, and a Lie-group RK4 step.

State: CoM position ``p`` and velocity ``v`` in the world frame {S} [m, m/s], orientation
``R`` (body-to-world rotation matrix), body angular velocity ``omega`` in {B} [rad/s].
Inputs: ground-reaction forces (4, 3) in {S} [N] applied at world-frame feet (4, 3) [m].

:func:`rk4_step` is the integrator in numpy, the oracle of its compiled kernel
(:func:`rfmpc.srb_kernels.rk4_steps`, several held steps in one call).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfmpc import so3
from rfmpc.robot import GRAVITY_MPS2, RobotParams

GRAVITY_WORLD = np.array([0.0, 0.0, -GRAVITY_MPS2])
"""a_g of eq. 4 [m/s^2]."""


@dataclass(frozen=True)
class BodyState:
    """Rigid-body state (eq. 2).

    Attributes:
        p_com_world: (3,) CoM position in {S} [m].
        v_com_world: (3,) CoM velocity in {S} [m/s].
        R_world_from_body: (3, 3) rotation matrix of {B} in {S}.
        omega_body: (3,) angular velocity in {B} [rad/s].
    """

    p_com_world: np.ndarray
    v_com_world: np.ndarray
    R_world_from_body: np.ndarray
    omega_body: np.ndarray

    def is_finite(self) -> bool:
        """True when every entry is a finite number."""
        return bool(
            np.isfinite(self.p_com_world).all()
            and np.isfinite(self.v_com_world).all()
            and np.isfinite(self.R_world_from_body).all()
            and np.isfinite(self.omega_body).all()
        )

    @staticmethod
    def standing(robot: RobotParams, R_world_from_body: np.ndarray | None = None) -> BodyState:
        """At rest at the nominal height above the origin, level unless ``R`` is given."""
        return BodyState(
            p_com_world=np.array([0.0, 0.0, robot.nominal_height_m]),
            v_com_world=np.zeros(3),
            R_world_from_body=np.eye(3) if R_world_from_body is None else np.array(R_world_from_body),
            omega_body=np.zeros(3),
        )


@dataclass(frozen=True)
class ExternalWrench:
    """A force (3,) in {S} [N] applied at a point (3,) fixed in {B} relative to the CoM [m]."""

    force_world: np.ndarray
    point_body: np.ndarray


def srb_accelerations(
    state: BodyState,
    forces_world: np.ndarray,
    p_feet_world: np.ndarray,
    robot: RobotParams,
    external: ExternalWrench | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Linear acceleration (3,) in {S} [m/s^2] and angular acceleration (3,) in {B} [rad/s^2], eq. 4.

    p_ddot = (sum_i u_i + u_ext)/M + a_g;
    I omega_dot = R^T (sum_i r_i x u_i + (R p_ext) x u_ext) - omega x I omega, r_i = p_f,i - p.
    """
    total_force = forces_world.sum(axis=0)
    lever = p_feet_world - state.p_com_world
    torque_world = so3.cross(lever, forces_world).sum(axis=0)
    if external is not None:
        total_force = total_force + external.force_world
        lever_ext = state.R_world_from_body @ external.point_body
        torque_world = torque_world + so3.cross(lever_ext, external.force_world)
    inertia = robot.inertia_matrix
    omega = state.omega_body
    p_ddot = total_force / robot.mass_kg + GRAVITY_WORLD
    rhs = state.R_world_from_body.T @ torque_world - so3.cross(omega, inertia @ omega)
    omega_dot = np.linalg.solve(inertia, rhs)
    return p_ddot, omega_dot


def _cross(a, b) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _rotate(theta, v) -> tuple[float, float, float]:
    """exp(hat(theta)) v on floats: Rodrigues' formula v + (sin t / t) theta x v + ((1 - cos t) / t^2)
    theta x (theta x v), t = |theta|, with Taylor series below t = 1e-4."""
    t2 = theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2]
    if t2 < 1e-8:
        a, b = 1.0 - t2 / 6.0 + t2 * t2 / 120.0, 0.5 - t2 / 24.0 + t2 * t2 / 720.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    c = _cross(theta, v)
    d = _cross(theta, c)
    return v[0] + a * c[0] + b * d[0], v[1] + a * c[1] + b * d[1], v[2] + a * c[2] + b * d[2]


def _plus(x, k: float, y) -> tuple[float, float, float]:
    """x + k y for 3-vectors of floats."""
    return x[0] + k * y[0], x[1] + k * y[1], x[2] + k * y[2]


def _scaled(k: float, y) -> tuple[float, float, float]:
    """k y for a 3-vector of floats."""
    return k * y[0], k * y[1], k * y[2]


def rk4_step(
    state: BodyState,
    forces_world: np.ndarray,
    p_feet_world: np.ndarray,
    robot: RobotParams,
    dt: float,
    external: ExternalWrench | None = None,
) -> BodyState:
    """One step of Runge-Kutta-Munthe-Kaas 4 with zero-order-hold inputs, R exactly on SO(3).

    The orientation is integrated in exponential coordinates theta about the start rotation,
    R = R0 exp(theta^), with theta_dot = dexp^-1_{-theta}(omega) (body-frame omega) truncated
    after the theta^2 term, which keeps the scheme fourth order. Feet, forces and the external
    wrench are held over dt [s]; the dynamics are eq. 4, as :func:`srb_accelerations`. The stages
    run on Python floats (the SRB plant takes a step per held input).
    """
    # Held inputs: sum_i r_i x u_i = sum_i p_f,i x u_i - p x sum_i u_i, so only p x F varies.
    feet_force = forces_world.sum(axis=0).tolist()
    torque_feet = so3.cross(p_feet_world, forces_world).sum(axis=0).tolist()
    total_force = feet_force if external is None else _plus(feet_force, 1.0, external.force_world.tolist())
    inertia = tuple(float(i) for i in robot.inertia_body)
    p_ddot = _plus(GRAVITY_WORLD.tolist(), 1.0 / robot.mass_kg, total_force)
    r0 = state.R_world_from_body
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r0.tolist()
    if external is not None:
        point, push = external.point_body.tolist(), external.force_world.tolist()

    def derivative(p, theta, omega):
        torque = _plus(torque_feet, -1.0, _cross(p, feet_force))  # in {S}
        if external is not None:
            x, y, z = _rotate(theta, point)
            lever = (r00 * x + r01 * y + r02 * z, r10 * x + r11 * y + r12 * z, r20 * x + r21 * y + r22 * z)
            torque = _plus(torque, 1.0, _cross(lever, push))
        x, y, z = torque
        torque_body = _rotate(  # R^T torque = exp(-theta^) R0^T torque
            (-theta[0], -theta[1], -theta[2]),
            (r00 * x + r10 * y + r20 * z, r01 * x + r11 * y + r21 * z, r02 * x + r12 * y + r22 * z),
        )
        gyroscopic = _cross(omega, (inertia[0] * omega[0], inertia[1] * omega[1], inertia[2] * omega[2]))
        omega_dot = tuple((torque_body[k] - gyroscopic[k]) / inertia[k] for k in range(3))
        twist = _cross(theta, omega)
        theta_dot = _plus(_plus(omega, 0.5, twist), 1.0 / 12.0, _cross(theta, twist))
        return theta_dot, omega_dot

    p0, v0, w0 = state.p_com_world, state.v_com_world, state.omega_body.tolist()
    h = 0.5 * dt
    # translation under a constant force is exact: p(t) = p0 + v0 t + a t^2 / 2
    p_half = (p0 + h * v0 + 0.5 * h * h * np.array(p_ddot)).tolist()
    t1, a1 = derivative(p0.tolist(), (0.0, 0.0, 0.0), w0)
    t2, a2 = derivative(p_half, _scaled(h, t1), _plus(w0, h, a1))
    t3, a3 = derivative(p_half, _scaled(h, t2), _plus(w0, h, a2))
    p_end = p0 + dt * v0 + 0.5 * dt * dt * np.array(p_ddot)
    t4, a4 = derivative(p_end.tolist(), _scaled(dt, t3), _plus(w0, dt, a3))
    theta = [dt / 6.0 * (t1[k] + 2.0 * t2[k] + 2.0 * t3[k] + t4[k]) for k in range(3)]
    omega = [w0[k] + dt / 6.0 * (a1[k] + 2.0 * a2[k] + 2.0 * a3[k] + a4[k]) for k in range(3)]
    return BodyState(p_end, v0 + dt * np.array(p_ddot), r0 @ so3.exp(theta), np.array(omega))
