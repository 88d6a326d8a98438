"""Nonlinear single-rigid-body (SRB) dynamics, paper eq. 4, and a Lie-group RK4 step.

State: CoM position ``p`` and velocity ``v`` in the world frame {S} [m, m/s], orientation
``R`` (body-to-world rotation matrix), body angular velocity ``omega`` in {B} [rad/s].
Inputs: ground-reaction forces (4, 3) in {S} [N] applied at world-frame feet (4, 3) [m].
"""

from __future__ import annotations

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
    wrench are held over dt [s]; the dynamics are eq. 4, as :func:`srb_accelerations`.
    """
    # Held inputs: sum_i r_i x u_i = sum_i p_f,i x u_i - p x sum_i u_i, so only p x F varies.
    feet_force = forces_world.sum(axis=0)
    torque_feet = so3.cross(p_feet_world, forces_world).sum(axis=0)
    total_force = feet_force if external is None else feet_force + external.force_world
    inertia = np.asarray(robot.inertia_body, dtype=float)
    p_ddot = total_force / robot.mass_kg + GRAVITY_WORLD
    r0 = state.R_world_from_body

    def derivative(p, theta, omega):
        rotation = r0 @ so3.exp(theta)
        torque = torque_feet - so3.cross(p, feet_force)
        if external is not None:
            torque = torque + so3.cross(rotation @ external.point_body, external.force_world)
        omega_dot = (rotation.T @ torque - so3.cross(omega, inertia * omega)) / inertia
        twist = so3.cross(theta, omega)
        theta_dot = omega + 0.5 * twist + so3.cross(theta, twist) / 12.0
        return theta_dot, omega_dot

    p0, v0, w0 = state.p_com_world, state.v_com_world, state.omega_body
    zero = np.zeros(3)
    h = 0.5 * dt
    # translation under a constant force is exact: p(t) = p0 + v0 t + a t^2 / 2
    t1, a1 = derivative(p0, zero, w0)
    t2, a2 = derivative(p0 + h * v0 + 0.5 * h * h * p_ddot, h * t1, w0 + h * a1)
    t3, a3 = derivative(p0 + h * v0 + 0.5 * h * h * p_ddot, h * t2, w0 + h * a2)
    t4, a4 = derivative(p0 + dt * v0 + 0.5 * dt * dt * p_ddot, dt * t3, w0 + dt * a3)
    theta = dt / 6.0 * (t1 + 2.0 * t2 + 2.0 * t3 + t4)
    omega = w0 + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return BodyState(p0 + dt * v0 + 0.5 * dt * dt * p_ddot, v0 + dt * p_ddot, r0 @ so3.exp(theta), omega)
