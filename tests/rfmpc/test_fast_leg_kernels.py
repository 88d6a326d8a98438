"""The compiled leg kernels (:mod:`rfmpc.leg_kernels`) against their oracles, the Python-float code
that ``jit.kernels("numpy")`` selects: kinematic feet, stance and swing torques, the complementary
filter and the knee momentum observer, on random inputs; and the event-based gait's memoised
schedule queries against its plain numpy expressions."""

import numpy as np
import pytest

from rfmpc import jit, so3
from rfmpc.contact import KneeMomentumObserver
from rfmpc.estimation import ComplementaryFilter, ImuReading
from rfmpc.event_gait import EventBasedGait
from rfmpc.gait import WALKING_TROT, GaitSchedule
from rfmpc.leg import feet_world
from rfmpc.leg_control import SwingGains, leg_torques
from rfmpc.robot import GRAVITY_MPS2, PANTHER, ActuatorParams, LegMassModel, leg_inertia

STANDING = np.tile([0.0, 0.8, -1.6], 4)
LEGS = tuple(leg_inertia(leg, PANTHER, LegMassModel()) for leg in range(4))

pytestmark = pytest.mark.skipif(not jit.compiled(), reason="the compiled kernels are switched off")


def assert_close(compiled, oracle, rtol=1e-9):
    """Equal to ``rtol`` of the oracle's largest component (both given as arrays)."""
    compiled, oracle = np.asarray(compiled), np.asarray(oracle)
    np.testing.assert_allclose(compiled, oracle, rtol=0.0, atol=rtol * max(np.abs(oracle).max(), 1.0))


def random_body(rng):
    return rng.normal(size=3), so3.exp(rng.normal(size=3)), rng.normal(size=3), rng.normal(size=3) * 3.0


def test_feet_world_kernel_equals_its_oracle():
    rng = np.random.default_rng(1)
    for _ in range(200):
        p, R, _, _ = random_body(rng)
        q = STANDING + rng.normal(size=12) * 0.8
        compiled = feet_world(p, R, q, PANTHER)
        with jit.kernels("numpy"):
            oracle = feet_world(p, R, q, PANTHER)
        assert_close(compiled, oracle)


def leg_torque_cases(rng, n):
    """Random stance masks, swing targets near the feet, with and without the leg model, the swing
    velocities and accelerations, a low torque limit, and non-finite entries."""
    gains = SwingGains(kp=(300.0, 500.0, 400.0), kd=(6.0, 9.0, 8.0))
    for k in range(n):
        p, R, v, omega = random_body(rng)
        q, dq = STANDING + rng.normal(size=12) * 0.6, rng.normal(size=12) * 8.0
        targets = feet_world(p, R, q, PANTHER) + rng.normal(size=(4, 3)) * 0.05
        case = dict(
            q=q, dq=dq, R_world_from_body=R, omega_body=omega, v_body_world=v,
            stance=rng.random(4) < 0.5, forces_world=rng.normal(size=(4, 3)) * 20.0 + [0.0, 0.0, 15.0],
            swing_feet_world=targets, p_com_world=p, robot=PANTHER,
            actuators=ActuatorParams(max_torque_Nm=4.0 if k % 5 == 0 else 40.0), gains=gains,
            swing_velocities_world=None if k % 3 == 0 else rng.normal(size=(4, 3)),
            swing_accelerations_world=None if k % 4 == 0 else rng.normal(size=(4, 3)) * 10.0,
            leg_inertia=None if k % 2 else LEGS,
        )  # fmt: skip
        if k % 7 == 6:
            name = ("q", "dq", "forces_world", "swing_feet_world")[k % 4]
            case[name] = case[name].copy()
            case[name].flat[rng.integers(case[name].size)] = (np.nan, np.inf, -np.inf)[k % 3]
        yield case


def test_leg_torques_kernel_equals_its_oracle():
    rng = np.random.default_rng(2)
    clipped = zeroed = 0
    for case in leg_torque_cases(rng, 300):
        compiled = leg_torques(**case)
        with jit.kernels("numpy"):
            oracle = leg_torques(**case)
        assert np.isfinite(compiled).all()
        assert_close(compiled, oracle)
        clipped += int((np.abs(oracle) == case["actuators"].max_torque_Nm).any())
        zeroed += int((oracle.reshape(4, 3) == 0.0).all(axis=1).any())
    assert clipped > 10 and zeroed > 5  # the limit and the non-finite legs were exercised


@pytest.mark.parametrize("ground_height_m", [0.0, None])
def test_complementary_filter_kernel_equals_its_oracle(ground_height_m):
    rng = np.random.default_rng(3)
    dt, k_v, k_p = 1e-3, np.array([10.0, 8.0, 12.0]), np.array([5.0, 4.0, 6.0])
    compiled = ComplementaryFilter(PANTHER, dt, k_v, k_p, ground_height_m)
    with jit.kernels("numpy"):
        oracle = ComplementaryFilter(PANTHER, dt, k_v, k_p, ground_height_m)
    p0, v0, R0 = np.array([0.1, -0.05, 0.21]), np.array([0.3, -0.1, 0.05]), so3.exp([0.1, -0.2, 0.3])
    for estimator in (compiled, oracle):
        estimator.reset(p0, v0, R0, STANDING)
    stance = np.ones(4, bool)
    for k in range(300):
        stance = np.zeros(4, bool) if k % 40 in (20, 21) else stance ^ (rng.random(4) < 0.1)
        R = so3.exp(rng.normal(size=3) * 0.3)
        imu = ImuReading(R, rng.normal(size=3), R.T @ [0.0, 0.0, GRAVITY_MPS2] + rng.normal(size=3))
        q, dq = STANDING + rng.normal(size=12) * 0.2, rng.normal(size=12) * 3.0
        a, b = compiled.update(imu, q, dq, stance), oracle.update(imu, q, dq, stance)
        assert_close(a.p_com_world, b.p_com_world)
        assert_close(a.v_com_world, b.v_com_world)
    assert np.abs(compiled.v - v0).max() > 0.1  # the state moved well beyond rounding


def test_knee_momentum_observer_kernel_equals_its_oracle():
    rng = np.random.default_rng(4)
    inertia = np.array([1e-3, 1.2e-3, 0.9e-3, 1.1e-3])
    compiled = KneeMomentumObserver(inertia, 100.0, 1e-3)
    with jit.kernels("numpy"):
        oracle = KneeMomentumObserver(inertia, 100.0, 1e-3)
    dq0 = rng.normal(size=4)
    compiled.reset(dq0)
    oracle.reset(dq0)
    for k in range(300):
        dq, tau = rng.normal(size=4) * 10.0, rng.normal(size=4)
        if k % 50 == 49:
            dq[k % 4] = np.nan
        a, b = compiled.update(dq, tau), oracle.update(dq, tau)
        assert np.isfinite(a).all()
        assert_close(a, b)


class ScriptedObserver(KneeMomentumObserver):
    """An observer whose residual is drawn by the test."""

    def __init__(self, rng):
        super().__init__(1e-3)
        self.rng = rng

    def update(self, dq_knee, tau_knee):
        self.residual = np.where(self.rng.random(4) < 0.01, 1.0, 0.0)
        return self.residual


def test_event_gait_memoised_queries_equal_the_numpy_expressions():
    gait = EventBasedGait(GaitSchedule(WALKING_TROT), ScriptedObserver(np.random.default_rng(5)), 0.5)
    for t in np.arange(0.0, 3.0, 1e-3).tolist():
        gait.observe(t, np.zeros(4), np.zeros(4))
        scalar = np.asarray(t)  # a 0-d time takes the numpy expressions
        np.testing.assert_array_equal(gait.swing_progress(t), gait.swing_progress(scalar))
        np.testing.assert_array_equal(gait.late_legs(t), gait.late_legs(scalar))
    kinds = {kind for _, _, kind in gait.touchdown_times}
    assert {"early", "late", "timeout"} <= kinds, kinds
