"""The Gymnasium environments: API conformance, determinism, the zero-action baseline, bad input."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs  # noqa: F401 - registers the ids
from rfmpc.errors import ShapeError

IDS = ("Panther/Trot-v0", "Panther/Pose-v0")
BACKENDS = ("pybullet", "srb")


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_check_env_passes_without_warnings(env_id, backend):
    # timing_in_info=False: check_env compares the info of identical steps (see PantherEnv)
    env = gymnasium.make(env_id, backend=backend, render_mode="rgb_array", timing_in_info=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_rollout_to_solver_precision_and_reward_terms_sum(backend):
    def rollout(seed):
        env = gymnasium.make("Panther/Trot-v0", backend=backend)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(7)
        trace = [obs]
        for _ in range(10):
            obs, reward, _, _, info = env.step(rng.uniform(-0.3, 0.3, 17).astype(np.float32))
            assert reward == pytest.approx(sum(info["reward_terms"].values()))
            assert info["qp_status"] == ["solved"] and info["mpc_solve_ms"] > 0.0
            trace.append(obs)
        env.close()
        return np.array(trace)

    a, b = rollout(3), rollout(3)
    # Same up to the last bits of the QP solutions: proxsuite 0.8 returns solutions that differ by
    # ~1e-11 N for bit-identical H, g after updates of a reused solver (measured; not yet traced).
    np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-6)
    assert a.dtype == np.float32 and np.isfinite(a).all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_zero_action_trots_forward_like_the_baseline(backend):
    env = gymnasium.make("Panther/Trot-v0", backend=backend)
    env.reset(seed=0)
    for _ in range(50):  # 2 s
        _, _, terminated, _, info = env.step(np.zeros(17, dtype=np.float32))
        assert not terminated
    body = env.unwrapped._body
    assert body.p_com_world[0] > 0.5 and abs(body.p_com_world[2] - 0.2) < 0.02
    assert info["reward_terms"]["tracking"] > 0.5
    env.close()


def test_bad_actions_raise_a_clear_error():
    env = gymnasium.make("Panther/Pose-v0", backend="srb")
    env.reset(seed=0)
    with pytest.raises(ShapeError, match="shape"):
        env.step(np.zeros(5, dtype=np.float32))
    with pytest.raises(ShapeError, match="finite"):
        env.step(np.full(17, np.nan, dtype=np.float32))
    env.close()


def test_rgb_array_frames_show_the_robot():
    env = gymnasium.make("Panther/Trot-v0", backend="srb", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # not a blank image
    env.close()
