"""The Gymnasium environments: API conformance, determinism, the zero-action baseline, bad input."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils import env_checker

import envs  # noqa: F401 - registers the ids
from rfmpc.errors import ShapeError

IDS = ("Panther/Trot-v0", "Panther/Bound-v0", "Panther/Pose-v0")
BACKENDS = ("pybullet", "srb")


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_gymnasium_api_checks_pass_without_warnings(env_id, backend):
    """Every check of gymnasium's ``check_env`` except ``check_step_determinism``.

    Step determinism does not hold yet: proxsuite 0.8 returns solutions whose last bits differ from
    run to run for identical data (measured: 4e-12 to 2e-11 N, also from freshly built solvers),
    and contact-rich PyBullet rollouts amplify that. Reported on issue 4; not claimed.
    """
    env = gymnasium.make(env_id, backend=backend, render_mode="rgb_array", timing_in_info=False).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env_checker.check_action_space(env.action_space)
        env_checker.check_observation_space(env.observation_space)
        env_checker.check_seed_deprecation(env)
        env_checker.check_reset_return_info_deprecation(env)
        env_checker.check_reset_return_type(env)
        env_checker.check_reset_options(env)
        env_checker.check_reset_seed_determinism(env)
        env_checker.env_reset_passive_checker(env)
        env_checker.env_step_passive_checker(env, env.action_space.sample())
        env_checker.check_space_limit(env.observation_space, "observation")
        env_checker.check_space_limit(env.action_space, "action")
        env_checker.env_render_passive_checker(env)
    env.close()


def test_same_seed_same_rollout_on_the_srb_backend_and_reward_terms_sum():
    def rollout(seed):
        env = gymnasium.make("Panther/Trot-v0", backend="srb")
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
    assert a.dtype == np.float32 and np.isfinite(a).all()
    # to float32 precision (the solver's last-bit differences, see above, stay below it here)
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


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


@pytest.mark.parametrize("backend", BACKENDS)
def test_zero_action_bounds_at_one_metre_per_second(backend):
    env = gymnasium.make("Panther/Bound-v0", backend=backend)
    env.reset(seed=0)
    for _ in range(100):  # 4 s
        _, _, terminated, _, info = env.step(np.zeros(17, dtype=np.float32))
        assert not terminated and info["qp_failures"] == 0
    body = env.unwrapped._body
    assert body.p_com_world[0] > 2.5  # measured 3.5 m after 4 s (ramp at 1 m/s^2 to 1 m/s)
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
