"""Rigid-body dynamics of one 3-DoF leg on a stationary base (paper Sec. IV-B, for eq. 47).

tau = D(q) ddq + h(q, dq): D the (3, 3) joint-space inertia, h the Coriolis, centrifugal and gravity
torques, computed by the recursive Newton-Euler algorithm over the ABAD, thigh and shank links
(the foot's mass is lumped into the shank). Link inertial data are given in :class:`LegInertia`;
:func:`envs.panther_urdf.leg_inertia` builds them from the URDF's mass model; a test checks D and
h against PyBullet's own inverse dynamics of the URDF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rfmpc.leg import SIDE
from rfmpc.robot import RobotParams


@dataclass(frozen=True)
class LegInertia:
    """Mass [kg], centre of mass (3,) in the link frame [m] and inertia (3, 3) about it [kg m^2]
    of the ABAD link, thigh and shank (foot included), in joint order."""

    masses: tuple[float, float, float]
    coms: tuple[np.ndarray, np.ndarray, np.ndarray]
    inertias: tuple[np.ndarray, np.ndarray, np.ndarray]

    @cached_property
    def as_floats(self):
        """(masses, coms, inertias) as nested tuples of Python floats, for the scalar RNEA."""
        return (
            tuple(float(m) for m in self.masses),
            tuple(tuple(float(x) for x in c) for c in self.coms),
            tuple(tuple(tuple(float(x) for x in row) for row in np.asarray(i)) for i in self.inertias),
        )


def _joint_offsets(leg: int, robot: RobotParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Origin of each joint frame in its parent's frame: hip position, ABAD offset, thigh."""
    return (
        robot.hip_positions_body[leg],
        np.array([0.0, SIDE[leg] * robot.abad_offset_m, 0.0]),
        np.array([0.0, 0.0, -robot.thigh_length_m]),
    )


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(k, v):
    return (k * v[0], k * v[1], k * v[2])


def _to_child(joint: int, c: float, s: float, v):
    """R^T v for the joint's rotation (about x for ABAD, y for HIP and KNEE)."""
    if joint == 0:
        return (v[0], c * v[1] + s * v[2], c * v[2] - s * v[1])
    return (c * v[0] - s * v[2], v[1], s * v[0] + c * v[2])


def _to_parent(joint: int, c: float, s: float, v):
    """R v for the joint's rotation."""
    if joint == 0:
        return (v[0], c * v[1] - s * v[2], s * v[1] + c * v[2])
    return (c * v[0] + s * v[2], v[1], c * v[2] - s * v[0])


def _matvec(m, v):
    return tuple(row[0] * v[0] + row[1] * v[1] + row[2] * v[2] for row in m)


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
    The recursion runs on Python floats (3-vectors as tuples): on 3-vectors numpy's per-call
    overhead made it 6x slower, and it runs for every swing leg at every servo step.
    """
    gravity = (0.0, 0.0, -9.81) if gravity_body is None else tuple(float(g) for g in gravity_body)
    offsets = [tuple(float(x) for x in o) for o in _joint_offsets(leg, robot)]
    q, dq, ddq = [float(x) for x in q], [float(x) for x in dq], [float(x) for x in ddq]
    trig = [(math.cos(angle), math.sin(angle)) for angle in q]
    masses, coms, inertias = inertia.as_floats
    axes = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0))
    omega, alpha, accel = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), _scale(-1.0, gravity)  # the base, in {B}
    kinematics = []
    for i in range(3):
        c, s = trig[i]
        joint_rate = _scale(dq[i], axes[i])
        transport = _add(_add(accel, _cross(alpha, offsets[i])), _cross(omega, _cross(omega, offsets[i])))
        accel = _to_child(i, c, s, transport)
        omega_parent = _to_child(i, c, s, omega)
        alpha = _add(
            _add(_to_child(i, c, s, alpha), _scale(ddq[i], axes[i])), _cross(omega_parent, joint_rate)
        )
        omega = _add(omega_parent, joint_rate)
        kinematics.append((omega, alpha, accel))
    torques = np.zeros(3)
    force, moment = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)  # wrench the child link exerts, child frame
    for i in (2, 1, 0):
        omega, alpha, accel = kinematics[i]
        com, mass, link_inertia = coms[i], masses[i], inertias[i]
        accel_com = _add(_add(accel, _cross(alpha, com)), _cross(omega, _cross(omega, com)))
        if i < 2:
            c, s = trig[i + 1]
            child_force = _to_parent(i + 1, c, s, force)
            moment = _add(_to_parent(i + 1, c, s, moment), _cross(offsets[i + 1], child_force))
            force = child_force
        inertial_force = _scale(mass, accel_com)
        force = _add(force, inertial_force)
        rotational = _add(_matvec(link_inertia, alpha), _cross(omega, _matvec(link_inertia, omega)))
        moment = _add(_add(moment, rotational), _cross(com, inertial_force))
        torques[i] = moment[0] if i == 0 else moment[1]  # the joint axis: x for ABAD, y otherwise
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
