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
    torque_world = np.cross(lever, forces_world).sum(axis=0)
    if external is not None:
        total_force = total_force + external.force_world
        lever_ext = state.R_world_from_body @ external.point_body
        torque_world = torque_world + np.cross(lever_ext, external.force_world)
    inertia = robot.inertia_matrix
    omega = state.omega_body
    p_ddot = total_force / robot.mass_kg + GRAVITY_WORLD
    rhs = state.R_world_from_body.T @ torque_world - np.cross(omega, inertia @ omega)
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
    wrench are held over dt [s].
    """

    def derivative(p, v, theta, omega):
        stage = BodyState(p, v, r0 @ so3.exp(theta), omega)
        a, alpha = srb_accelerations(stage, forces_world, p_feet_world, robot, external)
        cross = np.cross(theta, omega)
        theta_dot = omega + 0.5 * cross + np.cross(theta, cross) / 12.0
        return v, a, theta_dot, alpha

    p0, v0, r0, w0 = state.p_com_world, state.v_com_world, state.R_world_from_body, state.omega_body
    zero = np.zeros(3)
    k1 = derivative(p0, v0, zero, w0)
    k2 = derivative(*(x + 0.5 * dt * dx for x, dx in zip((p0, v0, zero, w0), k1)))
    k3 = derivative(*(x + 0.5 * dt * dx for x, dx in zip((p0, v0, zero, w0), k2)))
    k4 = derivative(*(x + dt * dx for x, dx in zip((p0, v0, zero, w0), k3)))
    p1, v1, theta1, w1 = (
        x + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
        for x, a, b, c, d in zip((p0, v0, zero, w0), k1, k2, k3, k4)
    )
    return BodyState(p1, v1, r0 @ so3.exp(theta1), w1)
