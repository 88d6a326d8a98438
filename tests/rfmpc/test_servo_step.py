"""The compiled servo step (:mod:`rfmpc.servo_step`) leaves the PyBullet stack as the unfused compiled
step drives it, bit for bit: observations, the robot's and the estimator's state and every touchdown
the event-based gait records, over rollouts with a zero action, with random gait, foothold and body
actions (retimed gaits), and with random force and swing residuals. A non-finite measurement gives
the damping command and changes nothing; a measurement of other dtypes takes the general step."""

import gymnasium
import numpy as np
import pytest

import envs  # noqa: F401 - registers the ids
from rfmpc import jit, servo_step
from rfmpc.stack import JointCommand

pytestmark = pytest.mark.skipif(not jit.compiled(), reason="the compiled kernels are switched off")


def rollout(fused: bool, action: str, random: bool, decisions: int = 50, seed: int = 3):
    """(observations, float64 states, touchdowns) of a trot on PyBullet, fused or not."""
    applies = servo_step.FusedServoStep.applies
    if not fused:
        servo_step.FusedServoStep.applies = staticmethod(lambda controller, estimator: False)
    try:
        env = gymnasium.make("Panther/Trot-v0", backend="pybullet", action=action)
        observation, _ = env.reset(seed=seed)
        assert (env.unwrapped.stack._fused is not None) == fused
        rng = np.random.default_rng(seed)
        observations, states = [observation], []
        for _ in range(decisions):
            a = rng.uniform(-1.0, 1.0, env.action_space.shape) if random else np.zeros(env.action_space.shape)
            observation, _, terminated, truncated, _ = env.step(a.astype(np.float32))
            m, estimate = env.unwrapped.measurement, env.unwrapped.controller_body
            observations.append(observation)
            states.append(np.concatenate([m.q, m.dq, estimate.p_com_world, estimate.v_com_world]))
            if terminated or truncated:
                break
        touchdowns = list(env.unwrapped.stack.controller.gait.touchdown_times)
        env.close()
    finally:
        servo_step.FusedServoStep.applies = applies
    return np.array(observations), np.array(states), touchdowns


@pytest.mark.parametrize(
    "action, random", [("gait_footholds_body", False), ("gait_footholds_body", True), ("residual", True)]
)
def test_fused_step_gives_the_bits_of_the_unfused_step(action, random):
    observations, states, touchdowns = rollout(True, action, random)
    expected_observations, expected_states, expected_touchdowns = rollout(False, action, random)
    assert np.array_equal(observations, expected_observations)
    assert np.array_equal(states, expected_states)
    assert touchdowns == expected_touchdowns
    assert len(touchdowns) >= 8  # legs landed


def test_non_finite_measurement_gives_damping_and_changes_nothing():
    env = gymnasium.make("Panther/Trot-v0", backend="pybullet")
    env.reset(seed=1)
    for _ in range(5):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    stack, m = env.unwrapped.stack, env.unwrapped.measurement
    estimator, gait = stack._estimator, stack.controller.gait
    before = (estimator.p.copy(), estimator.v.copy(), gait.observer._integral.copy(), list(gait._stance))
    for field in ("q", "imu_gyro_body", "imu_quaternion_wxyz"):
        bad = getattr(m, field).copy()
        bad[1] = np.nan
        command = stack.step(m._replace(**{field: bad}))
        assert np.array_equal(command.kd, JointCommand.damping(stack.config.damping_kd).kd)
        assert np.array_equal(command.tau_ff, np.zeros(12))
    after = (estimator.p, estimator.v, gait.observer._integral, gait._stance)
    assert all(np.array_equal(a, b) for a, b in zip(before, after))
    env.close()


def test_measurement_of_other_dtypes_takes_the_general_step():
    env = gymnasium.make("Panther/Trot-v0", backend="pybullet")
    env.reset(seed=2)
    stack, m = env.unwrapped.stack, env.unwrapped.measurement
    calls = []
    fused_step = stack._fused.step
    stack._fused.step = lambda *args: calls.append(args) or fused_step(*args)
    command = stack.step(m._replace(q=m.q.astype(np.float32), dq=m.dq.astype(np.float32)))
    assert not calls
    assert np.isfinite(command.tau_ff).all() and np.abs(command.tau_ff).max() > 0.0
    stack.step(m)
    assert len(calls) == 1
    env.close()
