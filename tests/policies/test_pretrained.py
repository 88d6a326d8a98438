"""The shipped policies: each folder complete, its metadata that of the benchmark's environment, its
ONNX export acting as the zip, and ``pretrained:NAME`` resolved (or refused) by the commands."""

from __future__ import annotations

import json

import gymnasium
import numpy as np
import pytest

import envs  # noqa: F401 - registers the ids
from policies.export import load_onnx_policy
from policies.pretrained import ROOT, model_path, names, resolve_policy
from rfmpc.errors import ConfigError
from train.benchmark import BENCHMARKS
from train.policy_io import load_model, load_policy

SHIPPED = {
    "disturbances": "disturbances",
    "disturbances-residual": "disturbances",
    "speed-sweep": "speed-sweep",
}
"""Each shipped policy and the benchmark it was trained and measured on."""


def test_the_benchmark_policies_are_shipped():
    assert set(SHIPPED) <= set(names())


@pytest.mark.parametrize(("name", "task"), SHIPPED.items())
def test_a_shipped_policy_is_complete_and_its_onnx_acts_as_its_zip(name, task):
    folder = ROOT / name
    for file in ("model.zip", "model.meta.json", "model.onnx", "MODEL_CARD.md", "metrics.json"):
        assert (folder / file).is_file(), file
    meta = json.loads((folder / "model.meta.json").read_text())
    assert meta["env_id"] == BENCHMARKS[task].env_id
    env = gymnasium.make(meta["env_id"], backend="srb", action=meta["action"])
    act = load_policy(model_path(name), env)  # refuses a policy of other spaces
    onnx, onnx_meta = load_onnx_policy(folder / "model.onnx")
    assert onnx_meta["action_size"] == env.action_space.shape[0]
    model = load_model(model_path(name))
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        probe = (obs + rng.normal(0.0, 0.1, obs.shape)).astype(np.float32)
        expected, _ = model.predict(probe, deterministic=True)
        np.testing.assert_allclose(onnx(probe[None])[0], expected, atol=1e-5)
        np.testing.assert_allclose(act(probe), expected, atol=1e-6)
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["task"] == task and metrics["episodes"] == 100 and metrics["seed"] == 10000
    assert metrics["backend"] == "pybullet"


def test_pretrained_names_resolve_and_unknown_ones_are_refused():
    assert resolve_policy("baseline") == "baseline"
    assert resolve_policy("pretrained:speed-sweep") == str(ROOT / "speed-sweep" / "model.zip")
    for bad in ("pretrained:sprint", "pretrained:../speed-sweep"):
        with pytest.raises(ConfigError, match="no pretrained policy"):
            resolve_policy(bad)
