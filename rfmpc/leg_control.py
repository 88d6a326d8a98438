"""Joint torques from the MPC forces (stance) and the swing-foot plan (swing), paper Sec. IV-B.

Stance (paper IV-B): the leg pushes the ground with -u, so tau = -J(q)^T R^T u, u the MPC's
world-frame ground-reaction force. Swing: a workspace PD on the foot, tau = J^T (K_p (p_d - p) +
K_d (v_d - v)), in {B} (the feed-forward of eqs. 47-49 is negligible for legs under 2 % of the mass
each and is left out). Every torque is clipped to the actuator limit and NaN never leaves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfmpc.errors import ConfigError
from rfmpc.leg import foot_jacobian, foot_position_body
from rfmpc.robot import ActuatorParams, RobotParams


@dataclass(frozen=True)
class SwingGains:
    """Workspace PD gains of the swing foot, per axis in {B} [N/m, N s/m]."""

    kp: tuple[float, float, float] = (400.0, 400.0, 400.0)
    kd: tuple[float, float, float] = (8.0, 8.0, 8.0)

    def __post_init__(self) -> None:
        if min(self.kp) < 0.0 or min(self.kd) < 0.0:
            raise ConfigError(f"SwingGains must be non-negative, got {self!r}")


def leg_torques(
    q: np.ndarray,
    dq: np.ndarray,
    R_world_from_body: np.ndarray,
    omega_body: np.ndarray,
    v_body_world: np.ndarray,
    stance: np.ndarray,
    forces_world: np.ndarray,
    swing_feet_world: np.ndarray,
    p_com_world: np.ndarray,
    robot: RobotParams,
    actuators: ActuatorParams,
    gains: SwingGains,
) -> np.ndarray:
    """(12,) joint torques [N m] for the legs in ``stance`` (4,) and in swing.

    Args:
        q, dq: (12,) joint angles and rates.
        R_world_from_body, omega_body, v_body_world, p_com_world: the measured body state.
        forces_world: (4, 3) MPC ground-reaction forces (used on stance legs).
        swing_feet_world: (4, 3) desired swing-foot positions in {S} (used on swing legs); the
            desired swing-foot velocity is zero relative to the world.
    """
    torques = np.zeros(12)
    rotation_t = R_world_from_body.T
    kp, kd = np.asarray(gains.kp), np.asarray(gains.kd)
    for leg in range(4):
        joints = slice(3 * leg, 3 * leg + 3)
        jacobian = foot_jacobian(leg, q[joints], robot)
        if stance[leg]:
            torques[joints] = -jacobian.T @ (rotation_t @ forces_world[leg])
            continue
        foot_body = foot_position_body(leg, q[joints], robot)
        target_body = rotation_t @ (swing_feet_world[leg] - p_com_world)
        # foot velocity relative to the world, in {B}: body motion plus leg motion
        foot_velocity = rotation_t @ v_body_world + np.cross(omega_body, foot_body) + jacobian @ dq[joints]
        torques[joints] = jacobian.T @ (kp * (target_body - foot_body) - kd * foot_velocity)
    torques = np.nan_to_num(torques, nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(torques, -actuators.max_torque_Nm, actuators.max_torque_Nm)
