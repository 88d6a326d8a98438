"""The compiled kernels leave the PyBullet trot as the oracles drive it: a 2 s ``Panther/Trot-v0``
rollout (zero action, fixed seed) run inside ``jit.kernels("numpy")`` and one run with the default
kernels agree to 1e-9 in the observations and in the simulator's and the estimator's float64 state
(and the motor energy); the simulated drivers' motor power kernel equals its oracle."""

import gymnasium
import numpy as np
import pytest

import envs  # noqa: F401 - registers the ids
from envs.pybullet_backend import PyBulletBackend
from rfmpc import jit

pytestmark = pytest.mark.skipif(not jit.compiled(), reason="the compiled kernels are switched off")


def rollout(seconds: float = 2.0, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """(observations, float64 states) at every decision of a zero-action trot."""
    env = gymnasium.make("Panther/Trot-v0", backend="pybullet")
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    observation, _ = env.reset(seed=seed)
    observations, states = [observation], []
    for _ in range(round(seconds / env.unwrapped.decision_period_s)):
        observation, _, terminated, truncated, _ = env.step(action)
        assert not (terminated or truncated)
        m, truth, estimate = env.unwrapped.measurement, env.unwrapped.body, env.unwrapped.controller_body
        observations.append(observation)
        states.append(
            np.concatenate(
                [m.q, m.dq, truth.p_com_world, truth.v_com_world, estimate.p_com_world, estimate.v_com_world,
                 [env.unwrapped.plant.motor_work_J]]
            )
        )  # fmt: skip
    env.close()
    return np.array(observations, dtype=float), np.array(states)


def test_compiled_trot_rollout_equals_the_numpy_oracle_rollout():
    with jit.kernels("numpy"):
        oracle_observations, oracle_states = rollout()
    observations, states = rollout()
    np.testing.assert_allclose(observations, oracle_observations, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(states, oracle_states, rtol=0.0, atol=1e-9)
    assert np.abs(oracle_states[-1, 24:27] - oracle_states[0, 24:27]).max() > 0.2  # it walked


def test_motor_power_kernel_equals_its_oracle():
    compiled = PyBulletBackend()
    with jit.kernels("numpy"):
        oracle = PyBulletBackend()
    rng = np.random.default_rng(11)
    for k in range(200):
        tau, dq = (rng.normal(size=12) * 10.0).tolist(), rng.normal(size=12) * 20.0
        if k % 50 == 49:
            dq[k % 12] = np.nan
        a, b = compiled._motor_power(tau, dq), oracle._motor_power(tau, dq)
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9, nan_ok=True)
    compiled.close()
    oracle.close()
