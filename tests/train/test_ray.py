"""Ray scale-out on a local Ray (2 CPUs): env workers as Ray actors step exactly as in-process
copies do, and the benchmark's episodes as Ray tasks give the pool's results."""

from __future__ import annotations

import json
from functools import partial

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from train.benchmark import main as benchmark  # noqa: E402
from train.ppo import make_env  # noqa: E402
from train.ray_vec_env import RayVecEnv  # noqa: E402


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield "auto"  # the instance just started
    ray.shutdown()


def test_ray_actors_step_as_in_process_copies(local_ray):
    fns = [partial(make_env, "Panther/Trot-v0", "srb", 5 + rank, None, rank) for rank in range(2)]
    remote, local = RayVecEnv(fns, local_ray), DummyVecEnv(fns)
    try:
        for venv in (remote, local):
            venv.seed(3)
        np.testing.assert_array_equal(remote.reset(), local.reset())
        rng = np.random.default_rng(0)
        finished = 0
        for _ in range(260):  # past the 250-decision time limit: both copies reset on their own
            actions = rng.uniform(-1.0, 1.0, (2, 17)).astype(np.float32)
            (o1, r1, d1, i1), (o2, r2, d2, i2) = remote.step(actions), local.step(actions)
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_array_equal(r1.astype(np.float32), r2)  # DummyVecEnv keeps float32 rewards
            np.testing.assert_array_equal(d1, d2)
            for a, b in zip(i1, i2):
                if "terminal_observation" in b:
                    finished += 1
                    np.testing.assert_array_equal(a["terminal_observation"], b["terminal_observation"])
                    assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
        assert finished >= 2
        assert remote.get_attr("decision_period_s") == [0.04, 0.04]
        assert remote.env_method("get_episode_lengths") == local.env_method("get_episode_lengths")
    finally:
        remote.close()
        local.close()


def test_benchmark_episodes_as_ray_tasks_match_the_pool(local_ray, tmp_path):
    argv = ["speed-sweep", "--episodes", "3", "--seed", "2", "--backend", "srb", "--seconds", "2"]
    pooled = benchmark([*argv, "--workers", "2", "--out", str(tmp_path / "pool")])
    spread = benchmark([*argv, "--ray", local_ray, "--out", str(tmp_path / "ray")])
    assert json.dumps(spread["per_episode"]) == json.dumps(pooled["per_episode"])  # NaN equal to NaN
