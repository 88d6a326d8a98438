"""``Panther/Backflip-v0``: Gymnasium's checker on both backends, the zero action's flip, and careless
input refused at the edge."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs  # noqa: F401 - registers the ids
from envs.backflip_env import REWARD_WEIGHTS
from rfmpc.errors import ActionError


def run_zero_action(env, seed: int = 0, options: dict | None = None):
    obs, info = env.reset(seed=seed, options=options)
    rewards, infos = [], []
    while True:
        obs, reward, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
        assert env.observation_space.contains(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            return rewards, infos, terminated


@pytest.mark.parametrize("backend", ["pybullet", "srb"])
def test_the_checker_passes_as_it_comes(backend):
    env = gymnasium.make("Panther/Backflip-v0", backend=backend)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_the_zero_action_flips_through_the_singular_pose_and_lands_upside_down():
    env = gymnasium.make("Panther/Backflip-v0")
    try:
        rewards, infos, terminated = run_zero_action(env)
        outcome = infos[-1]["outcome"]
        assert terminated and outcome["landed"] and not outcome["body_contact"]
        assert outcome["min_kappa_inv"] < 0.1  # measured 0.005: it passed upright
        assert outcome["qp_failures"] == 0 and "mean_mpc_solve_ms" not in outcome
        terms = infos[-1]["reward_terms"]
        assert terms["landed"] == REWARD_WEIGHTS["landed"] and terms["attitude"] > 1.5
        assert sum(rewards) == pytest.approx(sum(sum(i["reward_terms"].values()) for i in infos))
        assert [i["phase"] for i in infos][::12] == [-1, 0, 1, 3, 3]  # hold, stances, landing
        # the higher stage of the paper's perturbed trial, with the same (80 mm) reference
        _, infos, _ = run_zero_action(env, seed=1, options={"stage_mm": 130})
        assert infos[-1]["outcome"]["landed"]
    finally:
        env.close()


def test_on_the_srb_plant_the_episode_ends_at_the_planned_touchdown():
    env = gymnasium.make("Panther/Backflip-v0", backend="srb")
    try:
        _, infos, terminated = run_zero_action(env)
        flip = env.unwrapped.stack.controller
        assert terminated and abs(infos[-1]["t"] - flip.touchdown_s) <= 1e-3  # the physics step
        assert infos[-1]["outcome"]["landed"]  # measured attitude error 0.034 rad
    finally:
        env.close()


def test_careless_input_is_refused_at_the_edge():
    with pytest.raises(ValueError, match="backend"):
        gymnasium.make("Panther/Backflip-v0", backend="mujoco")
    with pytest.raises(ValueError, match="stage_mm"):
        gymnasium.make("Panther/Backflip-v0", stage_mm=500)
    with pytest.raises(ValueError, match="no IMU"):
        gymnasium.make("Panther/Backflip-v0", backend="srb", state_source="estimator")
    with pytest.raises(ValueError, match="unknown terms"):
        gymnasium.make("Panther/Backflip-v0", reward_weights={"speed": 1.0})
    env = gymnasium.make("Panther/Backflip-v0", backend="srb").unwrapped
    try:
        bad_options = (
            ({"stage": 80}, "unknown reset options"), ({"mass_scale": 9}, "mass_scale"),
            ({"friction": -1}, "friction"), ([1, 2], "options must be a dict"),
        )  # fmt: skip
        for options, message in bad_options:
            with pytest.raises(ValueError, match=message):
                env.reset(seed=0, options=options)
        env.reset(seed=0)
        for action in (np.zeros(3), [np.nan] * 4, "jump"):
            with pytest.raises(ActionError):
                env.step(action)
        while not env.step(np.ones(4))[2]:  # +1 everywhere is accepted and clipped
            pass
        with pytest.raises(RuntimeError, match="reset"):
            env.step(np.zeros(4))
    finally:
        env.close()
