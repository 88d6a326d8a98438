"""Z-Y-X Euler angles, the Euler-rate map T_Theta of eq. 41 and its singularity measure (eq. 43).

Theta = [phi, theta, psi] (roll, pitch, yaw) with R = Rz(psi) Ry(theta) Rx(phi) (eq. 40), body to
world. T_Theta maps Euler-angle rates to the world-frame angular velocity, omega = T_Theta Theta_dot;
it is singular at theta = +-pi/2 (gimbal lock), where kappa^-1(T_Theta) = 1 / cond(T_Theta) -> 0.
"""

from __future__ import annotations

import numpy as np

from rfmpc.so3 import rot_x, rot_y, rot_z


def rotation_from_euler_zyx(angles: np.ndarray) -> np.ndarray:
    """(3,) [roll, pitch, yaw] [rad] -> (3, 3) R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return rot_z(angles[2]) @ rot_y(angles[1]) @ rot_x(angles[0])


def euler_zyx_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (3,) [roll, pitch, yaw] [rad], pitch in [-pi/2, pi/2].

    At the singularity (|pitch| = pi/2) roll and yaw are not separable; roll is then set to 0 and
    the whole rotation about z is reported as yaw, which is the ambiguity the paper's EA-MPC
    suffers from.
    """
    r = rotation
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if abs(r[2, 0]) < 1.0 - 1e-12:
        roll = float(np.arctan2(r[2, 1], r[2, 2]))
        yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    else:
        roll = 0.0
        yaw = float(np.arctan2(-r[0, 1], r[1, 1]))
    return np.array([roll, pitch, yaw])


def euler_rate_matrix(angles: np.ndarray) -> np.ndarray:
    """T_Theta (3, 3) of eq. 41: world-frame omega = T_Theta @ [roll_dot, pitch_dot, yaw_dot]."""
    _, pitch, yaw = angles
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([[cp * cy, -sy, 0.0], [cp * sy, cy, 0.0], [-sp, 0.0, 1.0]])


def inverse_condition_number(matrix: np.ndarray) -> float:
    """kappa^-1 = sigma_min / sigma_max in [0, 1] (eq. 43); 0 at a singular matrix."""
    singular_values = np.linalg.svd(matrix, compute_uv=False)
    return float(singular_values[-1] / singular_values[0])


def unwrap_toward(angles: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Shift each angle by multiples of 2 pi to lie within pi of ``reference`` (same shape)."""
    return reference + (angles - reference + np.pi) % (2.0 * np.pi) - np.pi
