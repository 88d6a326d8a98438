"""Kinematics of Panther's 3-DoF legs (ABAD, HIP, KNEE): forward kinematics, Jacobian, inverse.

Leg frame: the body frame {B} translated to the leg's ABAD axis (``RobotParams.hip_positions_body``).
ABAD rotates about +x, HIP and KNEE about the (abducted) +y; the leg plane sits ``abad_offset_m``
outboard (+y for left legs, -y for right legs). At zero angles thigh and shank point straight down.
The knee bends backward (knee angle < 0), the branch the inverse kinematics returns.

    p = Rx(q_abad) [ -l1 sin(q_hip) - l2 sin(q_hip + q_knee),  s d,  -l1 cos(q_hip) - l2 cos(q_hip + q_knee) ]
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from rfmpc import jit, leg_kernels
from rfmpc.errors import ShapeError
from rfmpc.robot import RobotParams

SIDE = np.array([1.0, -1.0, 1.0, -1.0])
"""+1 for left legs (FL, HL), -1 for right legs (FR, HR)."""


def _planar(q_hip: float, q_knee: float, l1: float, l2: float) -> tuple[float, float]:
    """Foot (x, z) in the leg plane before abduction."""
    return (
        -l1 * np.sin(q_hip) - l2 * np.sin(q_hip + q_knee),
        -l1 * np.cos(q_hip) - l2 * np.cos(q_hip + q_knee),
    )


def foot_position_leg(leg: int, q: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(3,) foot position relative to the leg's ABAD axis point, in {B} [m], for joint angles q (3,)."""
    q_abad, q_hip, q_knee = q
    x, z = _planar(q_hip, q_knee, robot.thigh_length_m, robot.shank_length_m)
    y = SIDE[leg] * robot.abad_offset_m
    c, s = np.cos(q_abad), np.sin(q_abad)
    return np.array([x, c * y - s * z, s * y + c * z])


def foot_position_body(leg: int, q: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(3,) foot position in {B} relative to the CoM [m]."""
    return robot.hip_positions_body[leg] + foot_position_leg(leg, q, robot)


def foot_jacobian(leg: int, q: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(3, 3) d p_foot / d q in {B} (columns ABAD, HIP, KNEE)."""
    q_abad, q_hip, q_knee = q
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    _, z = _planar(q_hip, q_knee, l1, l2)
    y = SIDE[leg] * robot.abad_offset_m
    dx_dhip = -l1 * np.cos(q_hip) - l2 * np.cos(q_hip + q_knee)
    dx_dknee = -l2 * np.cos(q_hip + q_knee)
    dz_dhip = l1 * np.sin(q_hip) + l2 * np.sin(q_hip + q_knee)
    dz_dknee = l2 * np.sin(q_hip + q_knee)
    c, s = np.cos(q_abad), np.sin(q_abad)
    return np.array(
        [
            [0.0, dx_dhip, dx_dknee],
            [-s * y - c * z, -s * dz_dhip, -s * dz_dknee],
            [c * y - s * z, c * dz_dhip, c * dz_dknee],
        ]
    )


@lru_cache(maxsize=16)
def leg_geometry(robot: RobotParams) -> tuple[tuple[float, tuple[float, float, float]], ...]:
    """Per leg: (y0 = SIDE[leg] * abad_offset_m, the ABAD axis point in {B} (3 floats)) [m]."""
    hips = robot.hip_positions_body.tolist()
    return tuple((float(SIDE[leg]) * robot.abad_offset_m, tuple(hips[leg])) for leg in range(4))


def _leg_table(robot: RobotParams) -> np.ndarray:
    return leg_kernels.read_only(np.array([(y0, *hip) for y0, hip in leg_geometry(robot)]))


def leg_table(robot: RobotParams) -> np.ndarray:
    """(4, 4) :func:`leg_geometry` as the compiled kernels take it: per leg y0 and the ABAD axis
    point in {B} [m] (read-only, built once per ``robot``)."""
    return leg_kernels.packed(_leg_table, robot)


def foot_kinematics(y0: float, l1: float, l2: float, q0: float, q1: float, q2: float):
    """One leg's forward kinematics and Jacobian on Python floats, for the 1 kHz loops (on
    3-vectors numpy's per-call overhead costs more than the arithmetic).

    Args:
        y0, l1, l2: the leg plane's offset SIDE[leg] * abad_offset_m (:func:`leg_geometry`), thigh
            and shank lengths [m].
        q0, q1, q2: ABAD, HIP and KNEE angles [rad].

    Returns:
        (cos q0, sin q0, cos q1, sin q1, cos q2, sin q2); the foot relative to the ABAD axis
        point in {B} (3 floats) [m]; the Jacobian (3, 3) as 9 floats, row-major [m/rad].
    """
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


def feet_position_body(q: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(4, 3) all four feet in {B} relative to the CoM [m] for joint angles q (12,); vectorised
    :func:`foot_position_body`."""
    q_abad, q_hip, q_knee = np.asarray(q, dtype=float).reshape(4, 3).T
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    x = -l1 * np.sin(q_hip) - l2 * np.sin(q_hip + q_knee)
    z = -l1 * np.cos(q_hip) - l2 * np.cos(q_hip + q_knee)
    y = SIDE * robot.abad_offset_m
    c, s = np.cos(q_abad), np.sin(q_abad)
    feet = robot.hip_positions_body.copy()
    feet[:, 0] += x
    feet[:, 1] += c * y - s * z
    feet[:, 2] += s * y + c * z
    return feet


def feet_jacobian(q: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(4, 3, 3) d p_foot / d q in {B} of each leg for joint angles q (12,); vectorised
    :func:`foot_jacobian`."""
    q_abad, q_hip, q_knee = np.asarray(q, dtype=float).reshape(4, 3).T
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    sin_hip, cos_hip = np.sin(q_hip), np.cos(q_hip)
    sin_sum, cos_sum = np.sin(q_hip + q_knee), np.cos(q_hip + q_knee)
    z = -l1 * cos_hip - l2 * cos_sum
    y = SIDE * robot.abad_offset_m
    dx_dhip, dx_dknee = z, -l2 * cos_sum
    dz_dhip, dz_dknee = l1 * sin_hip + l2 * sin_sum, l2 * sin_sum
    c, s = np.cos(q_abad), np.sin(q_abad)
    jacobian = np.zeros((4, 3, 3))
    jacobian[:, 0, 1], jacobian[:, 0, 2] = dx_dhip, dx_dknee
    jacobian[:, 1, 0], jacobian[:, 1, 1], jacobian[:, 1, 2] = -s * y - c * z, -s * dz_dhip, -s * dz_dknee
    jacobian[:, 2, 0], jacobian[:, 2, 1], jacobian[:, 2, 2] = c * y - s * z, c * dz_dhip, c * dz_dknee
    return jacobian


def inverse_kinematics(leg: int, p_leg: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(3,) joint angles placing the foot at ``p_leg`` (relative to the ABAD axis point, {B}).

    Knee-backward branch. Targets out of reach are moved onto the workspace boundary (fully
    stretched, or folded to the shortest reach) so the result is always finite.
    """
    p = np.asarray(p_leg, dtype=float)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ShapeError(f"p_leg must be a finite (3,) array, got {p!r}")
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    d = SIDE[leg] * robot.abad_offset_m
    # ABAD: rotate (y, z) so the leg plane is at lateral offset d; the in-plane height is -h.
    yz = float(np.hypot(p[1], p[2]))
    h = float(np.sqrt(max(yz * yz - d * d, 1e-12)))
    q_abad = float(np.arctan2(p[2], p[1]) - np.arctan2(-h, d))
    q_abad = (q_abad + np.pi) % (2.0 * np.pi) - np.pi
    # HIP/KNEE: planar 2-link reaching (x, -h).
    reach = float(np.clip(np.hypot(p[0], h), abs(l1 - l2) + 1e-9, l1 + l2 - 1e-9))
    cos_knee = (reach * reach - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q_knee = -float(np.arccos(np.clip(cos_knee, -1.0, 1.0)))
    # angle of the foot direction from straight down, toward -x for positive hip angles
    direction = float(np.arctan2(-p[0], h))
    offset = float(np.arctan2(l2 * np.sin(-q_knee), l1 + l2 * np.cos(q_knee)))
    q_hip = direction + offset
    return np.array([q_abad, q_hip, q_knee])


def feet_world(
    p_com_world: np.ndarray, R_world_from_body: np.ndarray, q: np.ndarray, robot: RobotParams
) -> np.ndarray:
    """(4, 3) ground-contact points of the feet in {S}: kinematics to the foot sphere centre, then
    ``foot_radius_m`` straight down (the contact point on level ground).

    The servo loop calls it every step: the compiled kernel (:func:`rfmpc.leg_kernels.feet_world`)
    unless ``jit.kernels("numpy")`` is in force, then this function's own code on Python floats.
    """
    if jit.compiled():
        return leg_kernels.feet_world(
            p_com_world, R_world_from_body, q, leg_table(robot), robot.thigh_length_m, robot.shank_length_m,
            robot.foot_radius_m,
        )  # fmt: skip
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(R_world_from_body, dtype=float).tolist()
    px, py, pz = np.asarray(p_com_world, dtype=float).tolist()
    pz -= robot.foot_radius_m
    angles = np.asarray(q, dtype=float).tolist()
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    feet = []
    for leg, (y0, hip) in enumerate(leg_geometry(robot)):
        _, (x, y, z), _ = foot_kinematics(y0, l1, l2, *angles[3 * leg : 3 * leg + 3])
        x, y, z = hip[0] + x, hip[1] + y, hip[2] + z
        feet.append(
            (
                px + r00 * x + r01 * y + r02 * z,
                py + r10 * x + r11 * y + r12 * z,
                pz + r20 * x + r21 * y + r22 * z,
            )
        )
    return np.array(feet)
