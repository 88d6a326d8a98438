"""Training on a benchmark's distribution: fresh draws per episode, the benchmark's own episode on
the same seed, the wrapped environment's identity, held-out seeds refused."""

from __future__ import annotations

import numpy as np
import pytest

from train.benchmark import run_episode
from train.benchmark_env import BenchmarkTrainingEnv
from train.policy_io import policy_metadata


def _episode_return(env, action, limit=60):
    total = 0.0
    for _ in range(limit):
        _, reward, terminated, truncated, _ = env.step(action)
        total += reward
        if terminated or truncated:
            break
    return total


def test_an_episode_is_the_benchmark_episode_of_the_same_seed():
    env = BenchmarkTrainingEnv("disturbances", "srb", seed=3)
    env.reset(seed=3)
    conditions = env.conditions
    total = _episode_return(env, np.zeros(17, dtype=np.float32), limit=250)
    result = run_episode("disturbances", "baseline", 3, 0, conditions, "srb", 10.0)
    assert total == pytest.approx(result["return"], rel=1e-12)


def test_every_reset_draws_new_conditions_on_the_same_spaces_and_identity():
    env = BenchmarkTrainingEnv("disturbances", "srb", action="residual", seed=5)
    spaces = (env.observation_space, env.action_space)
    drawn = []
    for _ in range(3):
        env.reset()
        drawn.append(env.conditions)
        assert (env.observation_space, env.action_space) == spaces
        assert env.unwrapped.mass_scale == pytest.approx(env.conditions["mass_scale"])
        assert env.unwrapped.friction == pytest.approx(env.conditions["friction"])
    assert drawn[0] != drawn[1] != drawn[2]
    metadata = policy_metadata(env)
    assert metadata["env_id"] == "Panther/Trot-v0" and metadata["action"] == "residual"
    env.reset(seed=5)
    assert env.conditions == BenchmarkTrainingEnv("disturbances", "srb", seed=5).conditions


def test_held_out_seeds_unknown_tasks_and_reset_options_are_refused():
    with pytest.raises(ValueError, match="held-out"):
        BenchmarkTrainingEnv("speed-sweep", "srb", seed=10_000)
    with pytest.raises(ValueError, match="task must be one of"):
        BenchmarkTrainingEnv("sprint", "srb")
    env = BenchmarkTrainingEnv("speed-sweep", "srb")
    with pytest.raises(ValueError, match="held-out"):
        env.reset(seed=1_010_000)
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"command": (0.5, 0.0, 0.0)})
