"""TorchScript export of a PPO actor: the module reproduces ``model.predict(obs, deterministic=True)``."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from policies.export import (
    DeterministicActor,
    export_policy,
    load_policy,
    main,
    vecnormalize_path_for,
)
from train.ppo import PPOConfig, build_model, make_vec_env

CONFIG = PPOConfig(env_id="Panther/Trot-v0", backend="srb", n_steps=64, batch_size=32, seed=3)


def _observations(venv, steps: int = 60) -> np.ndarray:
    """(steps + 1, 68) float32 observations of a trot under small random actions."""
    rng = np.random.default_rng(0)
    env = venv.unwrapped.envs[0] if hasattr(venv, "unwrapped") else venv.envs[0]
    obs, _ = env.reset(seed=11)
    trace = [obs]
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(rng.normal(0.0, 0.05, 17).astype(np.float32))
        trace.append(obs)
        if terminated or truncated:
            obs, _ = env.reset()
    return np.asarray(trace, dtype=np.float32)


def _perturbed_model(venv):
    """A PPO whose actor has O(1) weights, so that the actions span the interior and both bounds."""
    model = build_model(CONFIG, venv)
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for module in (model.policy.mlp_extractor.policy_net, model.policy.action_net):
            for parameter in module.parameters():
                parameter.add_(0.5 * torch.randn(parameter.shape, generator=generator))
    return model


@pytest.fixture(scope="module")
def venv():
    env = make_vec_env(CONFIG, monitor_dir=None)
    yield env
    env.close()


def _exported_actions(path, obs: np.ndarray) -> np.ndarray:
    module, _ = load_policy(path)
    with torch.no_grad():
        return module(torch.as_tensor(obs)).numpy()


def test_exported_module_matches_deterministic_predict(venv, tmp_path):
    model = _perturbed_model(venv)
    model.save(tmp_path / "model.zip")
    obs = _observations(venv)
    exported = export_policy(tmp_path / "model.zip", tmp_path / "policy.pt")
    assert isinstance(exported, torch.jit.ScriptModule)
    actions = _exported_actions(tmp_path / "policy.pt", obs)
    expected, _ = PPO.load(tmp_path / "model.zip", device="cpu").predict(obs, deterministic=True)
    assert actions.shape == (len(obs), 17) and actions.dtype == np.float32
    np.testing.assert_allclose(actions, expected, rtol=0.0, atol=1e-6)
    # the weights are large enough that clipping is exercised, and small enough for interior actions
    assert np.any(actions == 1.0) and np.any(actions == -1.0) and np.any(np.abs(actions) < 0.9)
    _, metadata = load_policy(tmp_path / "policy.pt")
    assert metadata["observation_size"] == 68 and metadata["action_size"] == 17
    assert metadata["normalizes_observations"] is False
    assert metadata["action_low"] == [-1.0] * 17 and metadata["action_high"] == [1.0] * 17


def test_exported_module_includes_observation_normalisation(venv, tmp_path):
    model = _perturbed_model(venv)
    model.save(tmp_path / "model.zip")
    obs = _observations(venv)
    normalizer = VecNormalize(venv, norm_obs=True, norm_reward=False)
    normalizer.obs_rms.mean = obs.mean(axis=0).astype(np.float64)
    normalizer.obs_rms.var = obs.var(axis=0).astype(np.float64)  # zero for the constant entries
    normalizer.save(str(vecnormalize_path_for(tmp_path / "model.zip")))
    assert main(["--model", str(tmp_path / "model.zip"), "--out", str(tmp_path / "sub" / "policy.pt")]) == 0
    actions = _exported_actions(tmp_path / "sub" / "policy.pt", obs)
    expected, _ = model.predict(normalizer.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(actions, expected, rtol=0.0, atol=1e-6)
    raw, _ = model.predict(obs, deterministic=True)
    assert np.max(np.abs(raw - expected)) > 0.1  # the normalisation matters for this check
    assert load_policy(tmp_path / "sub" / "policy.pt")[1]["normalizes_observations"] is True


def test_reward_only_statistics_are_not_applied_to_observations(venv, tmp_path):
    model = _perturbed_model(venv)
    model.save(tmp_path / "model.zip")
    VecNormalize(venv, norm_obs=False, norm_reward=True).save(str(tmp_path / "vecnormalize.pkl"))
    export_policy(tmp_path / "model.zip", tmp_path / "policy.pt")
    obs = _observations(venv, steps=10)
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(_exported_actions(tmp_path / "policy.pt", obs), expected, rtol=0.0, atol=1e-6)


def test_vecnormalize_path_beside_a_model_or_a_checkpoint(tmp_path):
    assert vecnormalize_path_for(tmp_path / "model.zip") == tmp_path / "vecnormalize.pkl"
    checkpoint = tmp_path / "checkpoints" / "ppo_2048_steps.zip"
    assert vecnormalize_path_for(checkpoint) == tmp_path / "checkpoints" / "ppo_vecnormalize_2048_steps.pkl"


def test_state_dependent_exploration_is_refused(venv):
    model = PPO("MlpPolicy", venv, use_sde=True, n_steps=64, batch_size=32, device="cpu")
    with pytest.raises(ValueError, match="gSDE"):
        DeterministicActor(model.policy)


def test_the_onnx_export_runs_in_onnxruntime_and_matches_predict(venv, tmp_path):
    pytest.importorskip("onnxruntime")
    from policies.export import load_onnx_policy

    model = _perturbed_model(venv)
    model.save(tmp_path / "model.zip")
    obs = _observations(venv)
    normalizer = VecNormalize(venv, norm_obs=True, norm_reward=False)
    normalizer.obs_rms.mean = obs.mean(axis=0).astype(np.float64)
    normalizer.obs_rms.var = obs.var(axis=0).astype(np.float64)
    normalizer.save(str(vecnormalize_path_for(tmp_path / "model.zip")))
    assert main(["--model", str(tmp_path / "model.zip"), "--out", str(tmp_path / "policy.onnx")]) == 0
    policy, metadata = load_onnx_policy(tmp_path / "policy.onnx")
    actions = policy(obs)
    expected, _ = model.predict(normalizer.normalize_obs(obs), deterministic=True)
    assert actions.shape == (len(obs), 17) and actions.dtype == np.float32
    np.testing.assert_allclose(actions, expected, rtol=0.0, atol=1e-5)
    assert np.any(np.abs(actions) < 0.9) and np.any(np.abs(actions) == 1.0)
    assert metadata["normalizes_observations"] is True and metadata["observation_size"] == 68
    np.testing.assert_allclose(policy(obs[:1]), expected[:1], rtol=0.0, atol=1e-5)  # any batch size
