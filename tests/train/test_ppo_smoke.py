"""SB3 smoke training: PPO learns for a few thousand steps on Panther/Trot-v0 (srb backend).

What "learns" means here, with the numbers measured on seeds 0-5 (3072 steps, the PPO defaults of
:class:`train.config.TrainConfig` but rollouts of 512 steps; evaluation seed 100, deterministic actions):

* **The critic fits the returns**: the value loss of the last PPO update is below 0.6 of the first
  update's (the untrained critic outputs ~0 against normalised returns of O(1)). Measured ratio
  0.36, 0.47, 0.38, 0.41, 0.37, 0.39 (seeds 0-5); 0.02-0.03 with the start-up fixed (3 seeds).
* **The actor improves where there is room**: on the current environment every nonzero gait-timing
  action in the first decision collapses the trot's diagonal phase offsets (``GaitSchedule.retimed``
  inside the lengthened start-up stance), so the untrained policy - whose mean action is ~1e-3, not
  exactly 0 - falls within 0.5-1 s (return 9.6-23.5 of the zero action's ~391). After training the
  deterministic policy must survive longer with a return higher by more than 10: measured 9.6 -> 237.1,
  9.6 -> 38.6, 23.5 -> 53.3, 9.7 -> 145.1, 23.5 -> 85.4, 9.7 -> 52.3 (seeds 0-5). If the untrained
  policy does not fall (start-up fixed), the check is instead that training does not degrade it by
  more than 3 %: measured 399.8 -> 399.2 and 397.8 -> 399.0 (seeds 0, 1, on a patched copy).

Explained variance is not used: it rises from -0.05..-0.41 to 0.08-0.18 here, but with the start-up
fixed (all episodes full length, nearly constant returns) it is -1 to -7.
"""

import csv
import json
import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from stable_baselines3 import PPO

from train.heldout import model_actor, run_episodes
from train.ppo import MODEL_NAME, SUMMARY_NAME, PPOConfig, build_model, main, make_vec_env, train

SMOKE_STEPS = 3072
EVAL_SEEDS = (100,)
EPISODE_STEPS = 250
SHORT_EVAL = ["--eval-episodes", "1", "--eval-every", "0"]  # one held-out episode, of the final model only


def smoke_config(seed: int, out_dir) -> PPOConfig:
    """The smoke run: the default hyperparameters, with rollouts of 512 steps (6 PPO iterations)."""
    return PPOConfig(
        env_id="Panther/Trot-v0",
        backend="srb",
        total_timesteps=SMOKE_STEPS,
        seed=seed,
        out_dir=str(out_dir),
        n_steps=512,
        checkpoint_every=1024,
        eval_every=0,
        eval_episodes=1,
    )


def rollout_returns(model, config: PPOConfig) -> list[tuple[float, int]]:
    """Return and length of the deterministic policy's episode on each of :data:`EVAL_SEEDS`."""
    env = gymnasium.make(config.env_id, backend=config.backend)
    try:
        return [(e.total, e.length) for e in run_episodes(env, model_actor(model), list(EVAL_SEEDS))]
    finally:
        env.close()


def progress_rows(out_dir) -> list[dict[str, float]]:
    """The rows of SB3's ``progress.csv`` that carry the statistics of a PPO update."""
    with open(f"{out_dir}/progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return [{k: float(v) for k, v in row.items() if v != ""} for row in rows if row.get("train/value_loss")]


def smoke_run(seed: int, out_dir) -> dict:
    """Train the smoke config and evaluate the untrained and the trained deterministic policy.

    Returns a dict with ``model``, ``config``, ``before`` / ``after`` (list of (return, length) on
    :data:`EVAL_SEEDS`) and ``updates`` (:func:`progress_rows`).
    """
    config = smoke_config(seed, out_dir)
    venv = make_vec_env(config, monitor_dir=None)
    untrained = build_model(config, venv)  # the same seed: the initial weights of the run below
    before = rollout_returns(untrained, config)
    venv.close()
    model = train(config)
    after = rollout_returns(model, config)
    return {
        "model": model,
        "config": config,
        "before": before,
        "after": after,
        "updates": progress_rows(out_dir),
    }


def learning_checks(run: dict) -> dict[str, bool]:
    """The learning criteria of the module docstring, each True when it holds."""
    updates = run["updates"]
    before_return = float(np.mean([r for r, _ in run["before"]]))
    after_return = float(np.mean([r for r, _ in run["after"]]))
    before_length = float(np.mean([n for _, n in run["before"]]))
    after_length = float(np.mean([n for _, n in run["after"]]))
    if before_length < EPISODE_STEPS:  # the untrained policy falls: room to learn
        actor = after_return > before_return + 10.0 and after_length > before_length
    else:
        actor = after_return >= before_return - 0.03 * abs(before_return)
    return {
        "critic": updates[-1]["train/value_loss"] < 0.6 * updates[0]["train/value_loss"],
        "actor": actor,
    }


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    return smoke_run(seed=0, out_dir=tmp_path_factory.mktemp("ppo-smoke"))


@pytest.mark.slow
def test_smoke_training_writes_the_run(smoke):
    out = smoke["config"].out_dir
    summary = json.loads(Path(f"{out}/{SUMMARY_NAME}").read_text())
    assert summary["timesteps"] == SMOKE_STEPS and summary["timesteps_this_run"] == SMOKE_STEPS
    assert summary["steps_per_s"] > 0 and summary["rollout_steps_per_s"] >= summary["steps_per_s"]
    assert summary["episodes"] > 10 and math.isfinite(summary["mean_return_last"])
    assert set(summary["versions"]) >= {"python", "torch", "stable-baselines3", "gymnasium"}
    assert summary["config"]["log_std_init"] == -1.0 and summary["config"]["n_steps"] == 512
    for steps in (1024, 2048, 3072):
        assert Path(f"{out}/checkpoints/ppo_{steps}_steps.zip").exists()
        assert Path(f"{out}/checkpoints/ppo_vecnormalize_{steps}_steps.pkl").exists()
    with open(f"{out}/monitor/0.monitor.csv") as f:
        lines = f.read().splitlines()
    assert lines[0].startswith("#") and lines[1] == "r,l,t" and len(lines) - 2 == summary["episodes"]


@pytest.mark.slow
def test_smoke_losses_are_finite(smoke):
    updates = smoke["updates"]
    assert len(updates) == SMOKE_STEPS // 512  # one row per PPO update, the last one included
    for row in updates:
        for key in (
            "train/value_loss",
            "train/policy_gradient_loss",
            "train/entropy_loss",
            "train/approx_kl",
        ):
            assert math.isfinite(row[key]), (key, row)
    assert np.isfinite(smoke["model"].policy.log_std.detach().numpy()).all()


@pytest.mark.slow
def test_saved_model_reloads_and_predicts_identically(smoke):
    model = smoke["model"]
    loaded = PPO.load(f"{smoke['config'].out_dir}/{MODEL_NAME}", device="cpu")
    obs = np.stack([model.observation_space.sample() for _ in range(64)])
    env = model.get_env()
    obs[0] = env.reset()[0]
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    sampled, _ = loaded.predict(obs, deterministic=False)
    for a in (actions, sampled):
        assert a.shape == (64, 17) and np.all(a >= -1.0) and np.all(a <= 1.0)


@pytest.mark.slow
def test_smoke_training_learns(smoke):
    checks = learning_checks(smoke)
    assert checks["critic"], [row["train/value_loss"] for row in smoke["updates"]]
    assert checks["actor"], (smoke["before"], smoke["after"])


def test_same_seed_same_model_and_resume_continues(tmp_path):
    """Two tiny same-seed runs give identical weights; ``--resume`` continues to the new total."""
    # 320 steps: one 250-step episode ends in the first run; the resumed run (a fresh episode) has 256
    tiny = ["--timesteps", "320", "--n-steps", "64", "--batch-size", "32", "--checkpoint-every", "64"]
    for name in ("a", "b"):
        assert main([*tiny, *SHORT_EVAL, "--seed", "5", "--out", str(tmp_path / name), "--verbose", "0"]) == 0
    a = PPO.load(tmp_path / "a" / MODEL_NAME, device="cpu").policy.state_dict()
    b = PPO.load(tmp_path / "b" / MODEL_NAME, device="cpu").policy.state_dict()
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    rows_before = (tmp_path / "a" / "monitor" / "0.monitor.csv").read_text().splitlines()
    assert len(rows_before) > 2  # header lines and episodes
    resume = str(tmp_path / "a" / "checkpoints" / "ppo_320_steps.zip")
    args = ["--timesteps", "576", "--n-steps", "64", "--batch-size", "32", "--checkpoint-every", "0"]
    assert main([*args, *SHORT_EVAL, "--resume", resume, "--out", str(tmp_path / "a"), "--verbose", "0"]) == 0
    summary = json.loads((tmp_path / "a" / SUMMARY_NAME).read_text())
    assert summary["timesteps"] == 576 and summary["timesteps_this_run"] == 256
    rows_after = (tmp_path / "a" / "monitor" / "0.monitor.csv").read_text().splitlines()
    assert rows_after[: len(rows_before)] == rows_before  # appended, not overwritten
    assert len(rows_after) > len(rows_before)
    assert (tmp_path / "a" / "progress_until_320.csv").exists() and (tmp_path / "a" / "progress.csv").exists()


def test_config_rejects_minibatches_that_do_not_divide_the_rollout():
    with pytest.raises(ValueError, match=r"batch_size 64 must divide n_steps x n_envs = 100 x 1 = 100"):
        PPOConfig(n_steps=100, batch_size=64)


def test_two_env_copies_write_a_monitor_file_each(tmp_path):
    config = PPOConfig(
        total_timesteps=128,
        n_envs=2,
        n_steps=32,
        batch_size=32,
        out_dir=str(tmp_path),
        eval_episodes=1,
        eval_every=0,
    )
    model = train(config)
    assert model.n_envs == 2 and model.num_timesteps == 128
    for rank in (0, 1):
        assert (tmp_path / "monitor" / f"{rank}.monitor.csv").exists()
    summary = json.loads((tmp_path / SUMMARY_NAME).read_text())
    assert summary["config"]["n_envs"] == 2 and summary["timesteps"] == 128
