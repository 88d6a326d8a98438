"""State estimation by complementary filters, paper eq. 51 (Sec. IV-E).

Velocity: the integrated accelerometer (high frequency, biased) corrected toward the leg-kinematics
velocity of the stance feet (low frequency, unbiased):

    v_{k+1} = v_k + a_k dt,   a_k = a_acc,k - K_v (v_k - v_enc,k),

with a_acc the world-frame acceleration from the IMU's specific force. Position likewise: the
estimated velocity integrated and pulled toward p_enc, the CoM seen from the stance feet's
touchdown points. Orientation and angular velocity come from the IMU (the VN-100 is an AHRS).
A foot on the ground does not move, so p_foot = p + R r with r = foot position in {B} gives
v_enc = -R (omega x r + J dq) for every stance foot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfmpc import so3
from rfmpc.errors import ConfigError
from rfmpc.leg import feet_jacobian, feet_position_body
from rfmpc.robot import RobotParams
from rfmpc.srb import GRAVITY_WORLD, BodyState


@dataclass(frozen=True)
class ImuReading:
    """One IMU sample: orientation (3, 3) body to world, gyro (3,) in {B} [rad/s], specific force (3,)
    in {B} [m/s^2] (what an accelerometer measures: R^T (a - g))."""

    R_world_from_body: np.ndarray
    gyro_body: np.ndarray
    specific_force_body: np.ndarray


class ComplementaryFilter:
    """CoM position and velocity from IMU and leg kinematics (eq. 51).

    Args:
        robot: leg geometry.
        dt_s: update period (the IMU rate, 1 kHz on Panther).
        velocity_gain: K_v (3,) or scalar [1/s], the crossover of the velocity filter.
        position_gain: K_p (3,) or scalar [1/s], the crossover of the position filter.
        ground_height_m: height of flat ground [m]: touchdown points are put on it (their foot
            sphere centre ``foot_radius_m`` above), which keeps the height observable; None
            trusts the kinematics alone (uneven ground).
    """

    def __init__(
        self, robot: RobotParams, dt_s: float = 1e-3, velocity_gain: float | np.ndarray = 10.0,
        position_gain: float | np.ndarray = 5.0, ground_height_m: float | None = 0.0,
    ) -> None:  # fmt: skip
        self.robot = robot
        self.ground_height_m = ground_height_m
        self.dt_s = float(dt_s)
        self.velocity_gain = np.broadcast_to(np.asarray(velocity_gain, float), (3,)).copy()
        self.position_gain = np.broadcast_to(np.asarray(position_gain, float), (3,)).copy()
        if not dt_s > 0.0 or (self.velocity_gain < 0).any() or (self.position_gain < 0).any():
            raise ConfigError(f"ComplementaryFilter needs dt > 0 and gains >= 0, got {dt_s}, {velocity_gain}")
        self.reset(np.array([0.0, 0.0, robot.nominal_height_m]), np.zeros(3), np.eye(3), np.zeros(12))

    def reset(
        self, p_world: np.ndarray, v_world: np.ndarray, R_world_from_body: np.ndarray, q: np.ndarray
    ) -> None:
        """Start at a known state; every foot's touchdown point is taken from the current kinematics."""
        self.p = np.array(p_world, dtype=float)
        self.v = np.array(v_world, dtype=float)
        self._anchors = self.p + self._feet_body(q) @ R_world_from_body.T
        self._stance = np.ones(4, dtype=bool)

    def _feet_body(self, q: np.ndarray) -> np.ndarray:
        return feet_position_body(q, self.robot)

    def update(self, imu: ImuReading, q: np.ndarray, dq: np.ndarray, stance: np.ndarray) -> BodyState:
        """One step with the IMU sample, joint angles and rates (12,), and the legs in stance (4,)."""
        rotation, omega = imu.R_world_from_body, imu.gyro_body
        feet_body = self._feet_body(q)
        touchdown = stance & ~self._stance
        self._anchors[touchdown] = self.p + feet_body[touchdown] @ rotation.T
        if self.ground_height_m is not None:
            self._anchors[touchdown, 2] = self.ground_height_m + self.robot.foot_radius_m
        self._stance = stance.copy()
        acceleration = rotation @ imu.specific_force_body + GRAVITY_WORLD
        if stance.any():
            legs = np.flatnonzero(stance)
            feet = feet_body[legs]
            leg_rates = np.einsum("lij,lj->li", feet_jacobian(q, self.robot)[legs], dq.reshape(4, 3)[legs])
            # mean over the stance feet of omega x r + J dq (the cross product is linear in r)
            v_enc = -rotation @ (so3.cross(omega, feet.mean(axis=0)) + leg_rates.mean(axis=0))
            p_enc = (self._anchors[legs] - feet @ rotation.T).mean(axis=0)
            acceleration = acceleration - self.velocity_gain * (self.v - v_enc)
            position_rate = self.v - self.position_gain * (self.p - p_enc)
        else:  # flight: inertial only
            position_rate = self.v
        self.p = self.p + position_rate * self.dt_s
        self.v = self.v + acceleration * self.dt_s
        return BodyState(self.p.copy(), self.v.copy(), rotation, omega)
