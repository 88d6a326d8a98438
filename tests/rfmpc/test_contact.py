import numpy as np
import pytest

from rfmpc.contact import KneeMomentumObserver
from rfmpc.errors import ConfigError


def test_residual_converges_to_an_external_knee_torque_with_the_observer_bandwidth():
    inertia, gain, dt = 2.5e-4, 100.0, 1e-4
    observer = KneeMomentumObserver(inertia, gain, dt)
    external = np.array([0.5, -0.2, 0.0, 1.0])
    commanded = np.array([0.1, 0.0, -0.3, 0.2])
    dq = np.zeros(4)
    for step in range(1, 2001):  # 0.2 s = 20 time constants
        dq += (commanded + external) / inertia * dt  # the knee obeys I ddq = tau + tau_ext
        residual = observer.update(dq, commanded)
        if step == 100:  # one time constant (10 ms)
            np.testing.assert_allclose(residual, external * (1 - np.exp(-1.0)), rtol=0.02, atol=1e-6)
    np.testing.assert_allclose(residual, external, rtol=1e-6, atol=1e-9)


def test_touchdown_requires_the_threshold_and_late_swing():
    observer = KneeMomentumObserver(1e-3, 50.0)
    observer.residual = np.array([0.6, 0.6, 0.1, -0.7])
    progress = np.array([0.8, 0.3, 0.9, 0.6])
    np.testing.assert_array_equal(observer.touchdown(0.5, progress), [True, False, False, True])


def test_bad_parameters_and_non_finite_inputs():
    with pytest.raises(ConfigError):
        KneeMomentumObserver(-1.0)
    observer = KneeMomentumObserver(1e-3)
    assert np.isfinite(observer.update(np.array([np.nan, 0, 0, 0]), np.zeros(4))).all()
