"""The SRB backend's Panther/Trot-v0 built on the compiled kernels (the default) against the same
environment built on the numpy code (``rfmpc.jit.kernels("numpy")``): the same 2 s rollout."""

import gymnasium
import numpy as np

import envs  # noqa: F401 - registers the ids
from rfmpc import jit

SECONDS = 2.0
TOLERANCE = 1e-9
"""The body states, joint angles and rates agree to this [m, m/s, 1, rad/s, rad, rad/s]."""
FLOAT32_ULP = 2.0**-23
"""The observations are float32: a difference of 1e-9 before the cast may round either way."""


def rollout(kernels: str):
    """(observations, float64 states: body (18) + joint angles and rates (24), rewards) of 2 s of
    zero actions from the seed-0 reset, the environment built and reset on ``kernels``."""
    with jit.kernels(kernels):
        env = gymnasium.make("Panther/Trot-v0", backend="srb")
        observation, _ = env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    observations, states, rewards = [observation], [], []
    for _ in range(round(SECONDS / env.unwrapped.decision_period_s)):
        observation, reward, terminated, truncated, _ = env.step(action)
        assert not (terminated or truncated)
        body, measurement = env.unwrapped.body, env.unwrapped.measurement
        observations.append(observation)
        rewards.append(reward)
        states.append(
            np.concatenate(
                [body.p_com_world, body.v_com_world, body.R_world_from_body.ravel(), body.omega_body,
                 measurement.q, measurement.dq]
            )
        )  # fmt: skip
    env.close()
    return np.array(observations), np.array(states), np.array(rewards)


def test_the_compiled_srb_env_gives_the_numpy_rollout():
    oracle, compiled = rollout("numpy"), rollout("numba")
    np.testing.assert_allclose(compiled[1], oracle[1], rtol=0.0, atol=TOLERANCE)
    np.testing.assert_allclose(compiled[0], oracle[0], rtol=FLOAT32_ULP, atol=TOLERANCE)
    np.testing.assert_allclose(compiled[2], oracle[2], rtol=0.0, atol=TOLERANCE)
    assert np.abs(oracle[1][:, 3]).max() > 0.2  # it trotted forward: a rollout with content
