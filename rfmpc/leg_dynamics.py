"""Rigid-body dynamics of one 3-DoF leg on a stationary base (paper Sec. IV-B, for eq. 47).

tau = D(q) ddq + h(q, dq): D the (3, 3) joint-space inertia, h the Coriolis, centrifugal and gravity
torques, computed by the recursive Newton-Euler algorithm over the ABAD, thigh and shank links
(the foot's mass is lumped into the shank). Link inertial data are given in :class:`LegInertia`;
:func:`envs.panther_urdf.leg_inertia` builds them from the URDF's mass model; a test checks D and
h against PyBullet's own inverse dynamics of the URDF.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfmpc import so3
from rfmpc.leg import SIDE
from rfmpc.robot import RobotParams
from rfmpc.so3 import rot_x, rot_y

_AXES = (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 1.0, 0.0]))


@dataclass(frozen=True)
class LegInertia:
    """Mass [kg], centre of mass (3,) in the link frame [m] and inertia (3, 3) about it [kg m^2]
    of the ABAD link, thigh and shank (foot included), in joint order."""

    masses: tuple[float, float, float]
    coms: tuple[np.ndarray, np.ndarray, np.ndarray]
    inertias: tuple[np.ndarray, np.ndarray, np.ndarray]


def _joint_offsets(leg: int, robot: RobotParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Origin of each joint frame in its parent's frame: hip position, ABAD offset, thigh."""
    return (
        robot.hip_positions_body[leg],
        np.array([0.0, SIDE[leg] * robot.abad_offset_m, 0.0]),
        np.array([0.0, 0.0, -robot.thigh_length_m]),
    )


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
    (0, 0, -9.81), a level base). Each link frame sits at its joint, rotated by the joint angle.
    """
    gravity = np.array([0.0, 0.0, -9.81]) if gravity_body is None else np.asarray(gravity_body, dtype=float)
    offsets = _joint_offsets(leg, robot)
    rotations = (rot_x(q[0]), rot_y(q[1]), rot_y(q[2]))  # parent_from_child
    omega, alpha, accel = np.zeros(3), np.zeros(3), -gravity  # the base, in {B}
    kinematics = []
    for i in range(3):
        to_child = rotations[i].T
        joint_rate = _AXES[i] * dq[i]
        accel = to_child @ (
            accel + so3.cross(alpha, offsets[i]) + so3.cross(omega, so3.cross(omega, offsets[i]))
        )
        omega_parent = to_child @ omega
        alpha = to_child @ alpha + _AXES[i] * ddq[i] + so3.cross(omega_parent, joint_rate)
        omega = omega_parent + joint_rate
        kinematics.append((omega, alpha, accel))
    torques = np.zeros(3)
    force, moment = np.zeros(3), np.zeros(3)  # wrench the child link exerts on this one, child frame
    for i in (2, 1, 0):
        omega, alpha, accel = kinematics[i]
        com, mass, link_inertia = inertia.coms[i], inertia.masses[i], inertia.inertias[i]
        accel_com = accel + so3.cross(alpha, com) + so3.cross(omega, so3.cross(omega, com))
        if i < 2:
            child_force = rotations[i + 1] @ force
            moment = rotations[i + 1] @ moment + so3.cross(offsets[i + 1], child_force)
            force = child_force
        force = force + mass * accel_com
        moment = (
            moment
            + link_inertia @ alpha
            + so3.cross(omega, link_inertia @ omega)
            + so3.cross(com, mass * accel_com)
        )
        torques[i] = moment @ _AXES[i]
    return torques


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
