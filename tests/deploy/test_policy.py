"""deploy.policy: an exported policy runs behind the wire at its decision rate; files it cannot run
are refused clearly, and a bad action is never applied."""

from __future__ import annotations

import numpy as np
import pytest

from deploy.policy import OnnxPolicy, PolicyDriver, PolicyError
from policies.export import load_onnx_policy
from policies.observation import STATE_BOUNDS
from tests.deploy.test_runtime import Loop

PRETRAINED = "policies/pretrained/{}/model.onnx"


def test_the_residual_policy_loads_and_gives_the_exported_files_action():
    policy = OnnxPolicy(PRETRAINED.format("disturbances-residual"))
    assert policy.action.name == "residual" and policy.task == "trot"
    obs = np.random.default_rng(0).uniform(-1, 1, STATE_BOUNDS.size + 24).astype(np.float32)
    reference, _ = load_onnx_policy(PRETRAINED.format("disturbances-residual"))
    assert np.array_equal(policy(obs), reference(obs[None, :])[0])


def test_policies_that_cannot_run_behind_the_wire_are_refused_with_the_reason(tmp_path):
    with pytest.raises(PolicyError, match="gait preset"):
        OnnxPolicy(PRETRAINED.format("speed-sweep"))
    (tmp_path / "bad.onnx").write_bytes(b"not a model")
    with pytest.raises(PolicyError, match="cannot load"):
        OnnxPolicy(tmp_path / "bad.onnx")


class Constant:
    """A stand-in policy: always the same action for the residual parameterisation."""

    def __init__(self, value: float) -> None:
        self.action = OnnxPolicy(PRETRAINED.format("disturbances-residual")).action
        self.value = value

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        assert obs.shape == (STATE_BOUNDS.size + self.action.size,) and np.isfinite(obs).all()
        return np.full(self.action.size, self.value)


def test_a_non_finite_action_is_never_applied_and_the_run_is_the_baselines_bit_for_bit():
    """E1: every decision of a NaN policy is rejected and counted; the frames sent are the pure
    RF-MPC's."""
    baseline, nan = Loop(), Loop(policy=PolicyDriver(Constant(np.nan), (0.5, 0.0, 0.0)))
    baseline.run(1.6)
    nan.run(1.6)
    counters = nan.runtime.policy.counters
    assert counters["decisions"] == counters["rejected"] >= 14  # 0.6 s active, one each 0.04 s
    assert np.array_equal(np.array(baseline.robot.trace), np.array(nan.robot.trace))


def test_the_trained_residual_policy_trots_behind_the_wire_deciding_every_40_ms():
    loop = Loop(policy=PolicyDriver(OnnxPolicy(PRETRAINED.format("disturbances-residual")), (0.5, 0.0, 0.0)))
    loop.run(3.5)
    trace = np.array(loop.robot.trace)
    late = trace[trace[:, 0] > 2.5]
    counters = loop.runtime.policy.counters
    assert counters["rejected"] == 0 and abs(counters["decisions"] - 2.45 / 0.04) <= 2
    assert trace[:, 3].min() > 0.15 and abs(late[:, 4].mean() - 0.5) <= 0.1
    assert not loop.supervisor.faults
