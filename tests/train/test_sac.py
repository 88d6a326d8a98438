"""SAC beyond the run folder: its actor starts at the RF-MPC baseline, its ONNX and TorchScript
exports match ``model.predict(obs, deterministic=True)``, and ``train.policy_io`` /
``train.evaluate`` load it with the same checks as a PPO policy."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import VecNormalize

from policies.export import TRAINING_METADATA_ATTRIBUTE, export_policy, load_policy, vecnormalize_path_for
from policies.export import main as export_main
from tests.policies.test_export import _observations
from train.algorithms import build_sac
from train.config import TrainConfig
from train.environments import make_vec_env, panther_env_ids
from train.evaluate import evaluate
from train.policy_io import PolicyMismatchError, policy_metadata
from train.policy_io import load_policy as load_checked_policy

torch.set_num_threads(1)

CONFIG = TrainConfig(algo="sac", buffer_size=1000, learning_starts=10, batch_size=32, seed=4)


@pytest.fixture(scope="module")
def venv():
    env = make_vec_env(CONFIG, monitor_dir=None)
    yield env
    env.close()


def _perturbed(model: SAC) -> SAC:
    """The model with O(1) actor weights, so that the actions span the interior and saturate."""
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for parameter in model.actor.parameters():
            parameter.add_(0.5 * torch.randn(parameter.shape, generator=generator))
    return model


def test_the_actor_starts_at_the_baseline_with_the_configured_exploration(venv):
    model = build_sac(CONFIG, venv)
    obs = torch.as_tensor(_observations(venv, 20))
    mean, log_std, _ = model.actor.get_action_dist_params(obs)
    assert float(mean.detach().abs().max()) < 0.02  # tanh(mean) ~ 0: the pure RF-MPC baseline
    np.testing.assert_array_equal(log_std.detach().numpy(), np.full((len(obs), 17), -1.0, dtype=np.float32))
    actions, _ = model.predict(obs.numpy(), deterministic=True)
    assert np.abs(actions).max() < 0.02
    sampled = np.stack([model.predict(obs.numpy()[:1], deterministic=False)[0][0] for _ in range(200)])
    assert 0.25 < sampled.std() < 0.45  # about tanh of N(0, 0.37)


@pytest.mark.parametrize("use_sde", [False, True])
def test_onnx_export_of_sac_matches_deterministic_predict(use_sde, venv, tmp_path):
    pytest.importorskip("onnxruntime")
    from policies.export import load_onnx_policy

    config = TrainConfig(algo="sac", buffer_size=1000, batch_size=32, seed=4, use_sde=use_sde)
    model = _perturbed(build_sac(config, venv))
    model.save(tmp_path / "model.zip")
    obs = _observations(venv)
    normalizer = VecNormalize(venv.venv, norm_obs=True, norm_reward=False)  # the trot's statistics
    normalizer.obs_rms.mean, normalizer.obs_rms.var = (
        obs.mean(axis=0).astype(float),
        obs.var(axis=0).astype(float),
    )
    normalizer.save(str(vecnormalize_path_for(tmp_path / "model.zip")))
    assert export_main(["--model", str(tmp_path / "model.zip"), "--out", str(tmp_path / "policy.onnx")]) == 0
    policy, metadata = load_onnx_policy(tmp_path / "policy.onnx")
    actions = policy(obs)
    expected, _ = SAC.load(tmp_path / "model.zip", device="cpu").predict(
        normalizer.normalize_obs(obs), deterministic=True
    )
    assert actions.shape == (len(obs), 17) and actions.dtype == np.float32
    np.testing.assert_allclose(actions, expected, rtol=0.0, atol=1e-5)
    assert np.any(np.abs(actions) < 0.5) and np.any(np.abs(actions) > 0.95)  # interior and near the bounds
    assert metadata["normalizes_observations"] is True and "tanh" in metadata["output"]
    np.testing.assert_allclose(policy(obs[:1]), expected[:1], rtol=0.0, atol=1e-5)  # any batch size


def test_torchscript_export_of_sac_matches_deterministic_predict(venv, tmp_path):
    model = _perturbed(build_sac(CONFIG, venv))
    model.save(tmp_path / "model.zip")
    export_policy(tmp_path / "model.zip", tmp_path / "policy.pt")
    module, metadata = load_policy(tmp_path / "policy.pt")
    obs = _observations(venv)
    with torch.no_grad():
        actions = module(torch.as_tensor(obs)).numpy()
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(actions, expected, rtol=0.0, atol=1e-5)
    assert metadata["normalizes_observations"] is False and metadata["action_size"] == 17


def test_policy_io_and_evaluate_load_sac_and_refuse_other_envs(venv, tmp_path):
    model = _perturbed(build_sac(CONFIG, venv))
    trot = gymnasium.make("Panther/Trot-v0", backend="srb")
    setattr(model, TRAINING_METADATA_ATTRIBUTE, policy_metadata(trot) | {"algorithm": "sac"})
    model.save(tmp_path / "model.zip")
    policy = load_checked_policy(tmp_path / "model.zip", trot)
    obs = _observations(venv, 5)
    np.testing.assert_array_equal(policy(obs), model.predict(obs, deterministic=True)[0])
    trot.close()
    assert "Panther/Pose-v0" in panther_env_ids()
    pose = gymnasium.make("Panther/Pose-v0", backend="srb")
    with pytest.raises(PolicyMismatchError, match="was trained on Panther/Trot-v0, not Panther/Pose-v0"):
        load_checked_policy(tmp_path / "model.zip", pose)
    pose.close()
    argv = ["--env", "Panther/Trot-v0", "--backend", "srb", "--seconds", "0.2", "--policy"]
    metrics = evaluate([*argv, str(tmp_path / "model.zip"), "--out", str(tmp_path / "eval")])
    assert metrics["policy"] == str(tmp_path / "model.zip") and metrics["steps"] == 5
