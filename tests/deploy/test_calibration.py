"""deploy.calibration: eqs. 53-55 and the bifilar pendulum on synthetic records with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deploy.calibration import (
    CalibrationError,
    bifilar_inertia,
    com_from_hanging,
    friction_torque,
    oscillation_period,
)  # fmt: skip
from rfmpc.robot import GRAVITY_MPS2, PANTHER


def test_friction_is_a_relaxed_sign_times_the_two_terms():
    omega = np.array([-5.0, -0.1, 0.0, 0.05, 0.1, 3.0])
    tau = np.full(6, 2.0)
    got = friction_torque(omega, tau, c1=0.3, c2=0.1, omega_threshold_radps=0.1)
    np.testing.assert_allclose(got, (0.3 + 0.2) * np.array([-1.0, -1.0, 0.0, 0.5, 1.0, 1.0]))
    with pytest.raises(CalibrationError):
        friction_torque(omega, tau, 0.3, 0.1, 0.0)


def test_the_com_is_recovered_from_hanging_readings():
    rng = np.random.default_rng(0)
    com = np.array([0.012, -0.004, -0.008])
    attachments = rng.uniform(-0.15, 0.15, (6, 3))
    up = attachments - com  # hanging still, the attachment is straight above the CoM
    readings = GRAVITY_MPS2 * up / np.linalg.norm(up, axis=1, keepdims=True)
    found, distances = com_from_hanging(attachments, readings)
    np.testing.assert_allclose(found, com, atol=1e-12)
    assert distances.max() < 1e-12
    noisy = readings + rng.normal(0.0, 0.02, readings.shape)  # 0.02 m/s^2 accelerometer noise
    found, distances = com_from_hanging(attachments, noisy)
    assert np.linalg.norm(found - com) < 1e-3 and distances.max() < 2e-3
    with pytest.raises(CalibrationError, match="parallel"):
        com_from_hanging(attachments[:2], np.tile([0.0, 0.0, 9.81], (2, 1)))
    with pytest.raises(CalibrationError):
        com_from_hanging(attachments[:1], readings[:1])
    with pytest.raises(CalibrationError):
        com_from_hanging(attachments, np.zeros((6, 3)))


def test_the_bifilar_pendulum_gives_back_the_inertia_it_swung_with():
    mass, inertia, b, length = PANTHER.mass_kg, PANTHER.inertia_body[2], 0.1, 1.2
    omega_n = math.sqrt(mass * GRAVITY_MPS2 * b**2 / (inertia * length))
    t = np.arange(0.0, 20.0, 0.002)  # a 500 Hz gyro record
    rate = 0.05 * omega_n * np.cos(omega_n * t + 0.3) + np.random.default_rng(1).normal(0.0, 1e-4, t.size)
    period = oscillation_period(t, rate)
    assert period == pytest.approx(2 * math.pi / omega_n, rel=1e-3)
    assert bifilar_inertia(mass, b, length, period) == pytest.approx(inertia, rel=2e-3)
    with pytest.raises(CalibrationError):
        oscillation_period(t[:10], rate[:10])
    with pytest.raises(CalibrationError):
        bifilar_inertia(mass, b, -1.0, period)
