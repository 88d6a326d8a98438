"""A simulated IMU (VN-100-like AHRS): orientation, gyro and accelerometer with noise and bias.

Noise and bias levels are assumptions of the order of a VN-100 data sheet: gyro white noise
0.05 rad/s and bias up to 0.02 rad/s, accelerometer white noise 0.1 m/s^2 and bias up to
0.2 m/s^2, attitude error 0.005 rad. Biases are drawn once per episode from the generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfmpc import so3
from rfmpc.estimation import ImuReading
from rfmpc.srb import GRAVITY_WORLD, BodyState


@dataclass(frozen=True)
class ImuNoise:
    """Standard deviations and bias ranges (SI units)."""

    gyro_noise: float = 0.05
    gyro_bias: float = 0.02
    accel_noise: float = 0.1
    accel_bias: float = 0.2
    attitude_noise: float = 0.005


class SimulatedImu:
    """Turns the true body motion into noisy, biased IMU readings."""

    def __init__(self, rng: np.random.Generator, noise: ImuNoise | None = None) -> None:
        self.noise = ImuNoise() if noise is None else noise
        self.rng = rng
        self.gyro_bias = rng.uniform(-1.0, 1.0, 3) * self.noise.gyro_bias
        self.accel_bias = rng.uniform(-1.0, 1.0, 3) * self.noise.accel_bias

    def read(self, body: BodyState, acceleration_world: np.ndarray) -> ImuReading:
        """A reading for the true state and the true CoM acceleration (3,) in {S}."""
        noise, rng = self.noise, self.rng
        rotation = body.R_world_from_body @ so3.exp(rng.normal(0.0, noise.attitude_noise, 3))
        gyro = body.omega_body + self.gyro_bias + rng.normal(0.0, noise.gyro_noise, 3)
        specific_force = body.R_world_from_body.T @ (acceleration_world - GRAVITY_WORLD)
        accel = specific_force + self.accel_bias + rng.normal(0.0, noise.accel_noise, 3)
        return ImuReading(rotation, gyro, accel)
