"""The compiled MPC tick of a periodic gait (:func:`rfmpc.tick_kernels.periodic_tick`) leaves the
controller as the unfused compiled tick does, bit for bit: SRB trot and bound rollouts with random
actions (retimed gaits, foothold offsets, body offsets), the footholds given to the MPC, and PyBullet
on the time-based schedule and on the observer's event-based plan; a non-finite tick gives the
MPC's documented fallback."""

from dataclasses import replace

import gymnasium
import numpy as np
import pytest

import envs  # noqa: F401 - registers the ids
from rfmpc import jit, tick_kernels
from rfmpc.gait import WALKING_TROT, GaitSchedule
from rfmpc.locomotion import LocomotionController
from rfmpc.mpc import RFMPC, QPStatus
from rfmpc.reference import PlanarCommand, VelocityRampReference
from rfmpc.reference_sources import RampReference
from rfmpc.robot import PANTHER
from rfmpc.srb import BodyState
from rfmpc.stack import preset

pytestmark = pytest.mark.skipif(not jit.compiled(), reason="the compiled kernels are switched off")


def rollout(fused: bool, task: str, backend: str, decisions: int, seed: int = 6, **kwargs) -> np.ndarray:
    """Observations and rewards of random actions, with the fused tick or without."""
    fused_property = RFMPC.fused
    if not fused:
        RFMPC.fused = property(lambda mpc: False)
    try:
        env = gymnasium.make(f"Panther/{task}-v0", backend=backend, **kwargs)
        observation, _ = env.reset(seed=seed)
        rng, rows = np.random.default_rng(seed), [np.append(observation, 0.0)]
        for _ in range(decisions):
            action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
            observation, reward, terminated, truncated, _ = env.step(action)
            rows.append(np.append(observation, reward))
            if terminated or truncated:
                observation, _ = env.reset(seed=seed + 1)
        env.close()
    finally:
        RFMPC.fused = fused_property
    return np.array(rows)


@pytest.mark.parametrize(
    "task, backend, decisions, kwargs",
    [
        ("Trot", "srb", 150, {}),
        ("Bound", "srb", 100, {}),
        ("Trot", "pybullet", 25, {"contact_detection": "schedule"}),
        ("Trot", "pybullet", 25, {}),  # the observer's event-based plan
    ],
)
def test_fused_tick_gives_the_bits_of_the_unfused_tick(task, backend, decisions, kwargs):
    signatures = len(tick_kernels.periodic_tick.signatures)
    fused = rollout(True, task, backend, decisions, **kwargs)
    assert len(tick_kernels.periodic_tick.signatures) >= max(signatures, 1)  # the fused tick ran
    assert np.array_equal(fused, rollout(False, task, backend, decisions, **kwargs))


def controller(footholds_in_mpc: bool) -> LocomotionController:
    config = preset("walking_trot")
    ramp = VelocityRampReference(PANTHER, PlanarCommand(0.4, 0.1, 0.0))
    mpc = RFMPC(config.mpc, PANTHER)
    return LocomotionController(mpc, GaitSchedule(WALKING_TROT), RampReference(ramp), PANTHER,
                                footholds_in_mpc=footholds_in_mpc)  # fmt: skip


def ticks(fused: bool, footholds_in_mpc: bool, bad_tick: int | None = None) -> list:
    """Forces, swing feet and statuses of 60 ticks on a drifting body, one tick's state made NaN."""
    fused_property = RFMPC.fused
    if not fused:
        RFMPC.fused = property(lambda mpc: False)
    try:
        c, rng, out = controller(footholds_in_mpc), np.random.default_rng(8), []
        feet = PANTHER.nominal_feet_world()
        for k in range(60):
            t = 0.01 * k
            p = np.array([0.4 * t, 0.1 * t, PANTHER.nominal_height_m]) + rng.normal(0.0, 0.003, 3)
            state = BodyState(p, np.array([0.4, 0.1, 0.0]) + rng.normal(0.0, 0.05, 3), np.eye(3),
                              rng.normal(0.0, 0.1, 3))  # fmt: skip
            if k == bad_tick:
                state = replace(state, v_com_world=np.array([np.nan, 0.0, 0.0]))
            command = c.update(t, state, feet + np.array([0.4 * t, 0.1 * t, 0.0]))
            out.append((command.mpc.forces_world, command.swing_feet_world, command.mpc.status, c._footholds))
    finally:
        RFMPC.fused = fused_property
    return out


@pytest.mark.parametrize("footholds_in_mpc", [False, True])
def test_fused_tick_with_and_without_footholds_in_the_mpc(footholds_in_mpc):
    fused, plain = ticks(True, footholds_in_mpc, bad_tick=30), ticks(False, footholds_in_mpc, bad_tick=30)
    for (f, s, status, h), (f0, s0, status0, h0) in zip(fused, plain):
        assert all(np.array_equal(a, b, equal_nan=True) for a, b in ((f, f0), (s, s0), (h, h0)))
        assert status == status0
    assert fused[30][2] is QPStatus.INVALID_INPUT and fused[31][2] is QPStatus.SOLVED
    assert np.isfinite(fused[30][0]).all()
