"""``train.policy_io.load_policy``: a tiny trained PPO loads for its env and is refused elsewhere."""

import shutil

import gymnasium
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import envs  # noqa: F401 - registers the ids
from rfmpc.errors import ConfigError
from train.policy_io import (
    PolicyFileError,
    PolicyMismatchError,
    load_policy,
    metadata_path_for,
    policy_metadata,
    write_metadata,
)
from train.ppo import MODEL_NAME, PPOConfig, build_model, main, make_vec_env

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One rollout of 64 steps on Panther/Trot-v0 (srb), a checkpoint included."""
    out = tmp_path_factory.mktemp("policy-io") / "run"
    argv = ["--env", "Panther/Trot-v0", "--backend", "srb", "--timesteps", "64", "--n-steps", "64"]
    argv += [
        "--batch-size",
        "32",
        "--checkpoint-every",
        "64",
        "--seed",
        "2",
        "--out",
        str(out),
        "--verbose",
        "0",
        "--eval-episodes",
        "1",
    ]
    assert main(argv) == 0
    return out


@pytest.fixture
def make():
    """``gymnasium.make`` whose envs are closed after the test (none is reset: no simulator)."""
    made = []

    def _make(env_id="Panther/Trot-v0", **kwargs):
        kwargs.setdefault("backend", "srb")
        made.append(gymnasium.make(env_id, **kwargs))
        return made[-1]

    yield _make
    for env in made:
        env.close()


def test_loads_for_its_env_and_acts_deterministically(run_dir, make):
    env = make()
    policy = load_policy(run_dir / MODEL_NAME, env)
    obs, _ = env.reset(seed=0)
    action = policy(obs)
    assert action.shape == (17,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1.0)
    expected, _ = PPO.load(run_dir / MODEL_NAME, device="cpu").predict(obs, deterministic=True)
    np.testing.assert_array_equal(action, expected)
    np.testing.assert_array_equal(policy(obs), action)
    env.step(action)
    batch = np.stack([obs, obs])
    assert policy(batch).shape == (2, 17)
    # the path without .zip (as SB3 accepts), a checkpoint, and another backend are all fine
    load_policy(str(run_dir / "model"), env)
    load_policy(run_dir / "checkpoints" / "ppo_64_steps.zip", env)
    load_policy(run_dir / MODEL_NAME, make(backend="pybullet"))


def test_refused_for_another_task_with_the_same_spaces(run_dir, make):
    pose = make("Panther/Pose-v0")
    assert pose.observation_space.shape == (68,) and pose.action_space.shape == (17,)
    with pytest.raises(
        PolicyMismatchError, match="was trained on Panther/Trot-v0, not Panther/Pose-v0"
    ) as info:
        load_policy(run_dir / MODEL_NAME, pose)
    assert "\n" not in str(info.value) and isinstance(info.value, ValueError)
    with pytest.raises(PolicyMismatchError, match="not Panther/Pose-v0"):
        load_policy(run_dir / "checkpoints" / "ppo_64_steps.zip", pose)


def test_refused_for_another_action_parameterisation(run_dir, make):
    timing = make(action="gait_timing")
    with pytest.raises(PolicyMismatchError, match=r"observations of shape \(68,\).*gives \(57,\)") as info:
        load_policy(run_dir / MODEL_NAME, timing)
    assert "'gait_footholds_body'" in str(info.value) and "'gait_timing'" in str(info.value)


def test_missing_and_foreign_files(run_dir, tmp_path, make):
    env = make()
    with pytest.raises(PolicyFileError) as info:
        load_policy(tmp_path / "missing.zip", env)
    assert str(info.value) == f"{tmp_path / 'missing.zip'} does not exist"
    text = tmp_path / "notes.zip"
    text.write_text("not a zip\n")
    with pytest.raises(PolicyFileError, match="is not a stable-baselines3 PPO or SAC zip"):
        load_policy(text, env)
    with pytest.raises(PolicyFileError, match="is a directory"):
        load_policy(run_dir, env)
    assert issubclass(PolicyFileError, ConfigError) and issubclass(PolicyMismatchError, ValueError)


def test_without_metadata_the_spaces_still_count(tmp_path, make):
    config = PPOConfig(n_steps=64, batch_size=32, seed=4, out_dir=str(tmp_path))
    venv = make_vec_env(config, monitor_dir=None)
    build_model(config, venv).save(tmp_path / "bare.zip")  # no metadata: an older or foreign model
    venv.close()
    load_policy(tmp_path / "bare.zip", make("Panther/Pose-v0"))  # same spaces: nothing to object to
    with pytest.raises(PolicyMismatchError, match="shape"):
        load_policy(tmp_path / "bare.zip", make(action="gait_timing"))
    trot = make()
    write_metadata(tmp_path / "bare.zip", policy_metadata(trot))  # the sidecar is read when present
    assert metadata_path_for(tmp_path / "bare.zip") == tmp_path / "bare.meta.json"
    with pytest.raises(PolicyMismatchError, match="not Panther/Pose-v0"):
        load_policy(tmp_path / "bare.zip", make("Panther/Pose-v0"))
    metadata_path_for(tmp_path / "bare.zip").write_text("{not json")
    with pytest.raises(PolicyFileError, match="not readable JSON"):
        load_policy(tmp_path / "bare.zip", trot)


def test_observation_statistics_beside_the_model_are_applied(run_dir, tmp_path, make):
    shutil.copy(run_dir / MODEL_NAME, tmp_path / MODEL_NAME)
    env = make()
    obs, _ = env.reset(seed=1)
    stats = VecNormalize(
        DummyVecEnv([lambda: gymnasium.make("Panther/Trot-v0", backend="srb")]), norm_reward=False
    )
    stats.obs_rms.mean = np.full(68, 0.3)
    stats.obs_rms.var = np.full(68, 4.0)
    stats.save(str(tmp_path / "vecnormalize.pkl"))
    model = PPO.load(tmp_path / MODEL_NAME, device="cpu")
    expected, _ = model.predict(stats.normalize_obs(obs), deterministic=True)
    raw, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(load_policy(tmp_path / MODEL_NAME, env)(obs), expected, rtol=0, atol=1e-6)
    assert not np.allclose(raw, expected)  # the statistics matter here
    stats.obs_rms.mean, stats.obs_rms.var = np.zeros(10), np.ones(10)
    stats.save(str(tmp_path / "vecnormalize.pkl"))
    with pytest.raises(PolicyFileError, match=r"shape \(10,\), the model needs \(68,\)"):
        load_policy(tmp_path / MODEL_NAME, env)
    stats.venv.close()
