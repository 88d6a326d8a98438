"""A simulated IMU (VN-100-like AHRS): orientation, gyro and accelerometer with noise and bias.

Noise and bias levels are assumptions of the order of a VN-100 data sheet: gyro white noise
0.05 rad/s and bias up to 0.02 rad/s, accelerometer white noise 0.1 m/s^2 and bias up to
0.2 m/s^2, attitude error 0.005 rad. Biases are drawn once per episode from the generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfmpc.robot import GRAVITY_MPS2
from rfmpc.so3 import quaternion_from_rotation_vector, quaternion_multiply
from rfmpc.srb import BodyState

NOISE_BLOCK = 250
"""IMU readings whose white noise is drawn at once."""


@dataclass(frozen=True)
class ImuNoise:
    """Standard deviations and bias ranges (SI units)."""

    gyro_noise: float = 0.05
    gyro_bias: float = 0.02
    accel_noise: float = 0.1
    accel_bias: float = 0.2
    attitude_noise: float = 0.005


class SimulatedImu:
    """Turns the true body motion into noisy, biased IMU readings.

    The white noise is drawn from ``rng`` in blocks of :data:`NOISE_BLOCK` readings (one generator
    call instead of three per 1 kHz sample); the sequence is as seeded as a per-sample draw.
    """

    def __init__(self, rng: np.random.Generator, noise: ImuNoise | None = None) -> None:
        self.noise = ImuNoise() if noise is None else noise
        self.rng = rng
        self.gyro_bias = rng.uniform(-1.0, 1.0, 3) * self.noise.gyro_bias
        self.accel_bias = rng.uniform(-1.0, 1.0, 3) * self.noise.accel_bias
        self._gyro_bias, self._accel_bias = self.gyro_bias.tolist(), self.accel_bias.tolist()
        n = self.noise
        self._scale = np.repeat([n.attitude_noise, n.gyro_noise, n.accel_noise], 3)
        self._block: list[list[float]] = []
        self._next = 0

    def _white_noise(self) -> list[float]:
        """Nine floats: attitude [rad], gyro [rad/s] and accelerometer [m/s^2] noise of one reading."""
        if self._next == len(self._block):
            self._block = (self.rng.standard_normal((NOISE_BLOCK, 9)) * self._scale).tolist()
            self._next = 0
        self._next += 1
        return self._block[self._next - 1]

    def read(
        self, body: BodyState, quaternion_wxyz, acceleration_world
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A reading for the true state, its orientation quaternion (w, x, y, z) and the true CoM
        acceleration in {S} [m/s^2] ((3,) array or three floats): (quaternion (4,) with the attitude
        error applied in {B}, gyro (3,) in {B} [rad/s], specific force R^T (a - g) (3,) in {B} [m/s^2]).

        On Python floats (it runs every physics step, on 3-vectors).
        """
        white = self._white_noise()
        quaternion = quaternion_multiply(quaternion_wxyz, quaternion_from_rotation_vector(white[0:3]))
        wx, wy, wz = body.omega_body.tolist()
        bx, by, bz = self._gyro_bias
        gyro = (wx + bx + white[3], wy + by + white[4], wz + bz + white[5])
        ax, ay, az = (
            acceleration_world.tolist() if isinstance(acceleration_world, np.ndarray) else acceleration_world
        )
        az += GRAVITY_MPS2  # a - g, g = (0, 0, -9.81)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = body.R_world_from_body.tolist()
        fx, fy, fz = self._accel_bias
        accel = (
            r00 * ax + r10 * ay + r20 * az + fx + white[6],
            r01 * ax + r11 * ay + r21 * az + fy + white[7],
            r02 * ax + r12 * ay + r22 * az + fz + white[8],
        )
        return np.array(quaternion), np.array(gyro), np.array(accel)
