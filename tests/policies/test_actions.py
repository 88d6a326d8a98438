"""Action parameterisations: named classes, the zero action is the baseline, a 6-d gait-timing one."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils import env_checker

import envs  # noqa: F401 - registers the ids
from policies.actions import ACTIONS, GaitFootholdBodyAction, GaitTimingAction, action_parameterization
from rfmpc.errors import ConfigError
from rfmpc.gait import WALKING_TROT


def rollout(env, actions):
    obs, _ = env.reset(seed=0)
    trace = [obs]
    for action in actions:
        obs, _, terminated, _, _ = env.step(action)
        assert not terminated
        trace.append(obs)
    return np.array(trace)


def test_the_zero_action_of_either_parameterisation_is_the_same_baseline():
    full = gymnasium.make("Panther/Trot-v0", backend="srb")
    timing = gymnasium.make("Panther/Trot-v0", backend="srb", action="gait_timing")
    assert full.action_space.shape == (17,) and timing.action_space.shape == (6,)
    assert timing.observation_space.shape == (51 + 6,)
    a = rollout(full, [np.zeros(17, dtype=np.float32)] * 30)
    b = rollout(timing, [np.zeros(6, dtype=np.float32)] * 30)
    np.testing.assert_array_equal(a[:, :51], b[:, :51])  # the state part; the last action differs in size


def test_the_gait_timing_action_sets_stance_and_swing_durations_after_the_start_up():
    env = gymnasium.make("Panther/Trot-v0", backend="srb", action="gait_timing")
    env.reset(seed=0)
    slower = np.array([1.0, -1.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
    stack = env.unwrapped.stack
    for _ in range(25):  # 1 s: the start-up stance ends at 0.525 s
        _, _, terminated, _, _ = env.step(slower)
        assert not terminated
    assert stack.gait.params.stance_s == pytest.approx(1.3 * WALKING_TROT.stance_s)
    assert stack.gait.params.swing_s == pytest.approx(0.7 * WALKING_TROT.swing_s)
    assert not stack.controller.foothold_offsets_world.any()  # footholds untouched by this action


def test_the_full_action_reaches_every_input():
    env = gymnasium.make("Panther/Trot-v0", backend="srb")
    env.reset(seed=0)
    action = np.zeros(17, dtype=np.float32)
    action[6:14] = 1.0
    action[14:17] = (1.0, -1.0, 1.0)
    env.step(action)
    stack = env.unwrapped.stack
    np.testing.assert_allclose(stack.controller.foothold_offsets_world[:, :2], 0.05)
    assert stack.velocity_command.vx == pytest.approx(0.5 + 0.3)
    assert stack._reference.height_m == pytest.approx(-0.03) and stack._reference.pitch_rad == pytest.approx(
        0.15
    )


@pytest.mark.parametrize("backend", ["srb", "pybullet"])
def test_check_env_passes_with_the_gait_timing_action(backend):
    env = gymnasium.make("Panther/Trot-v0", backend=backend, action="gait_timing").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env_checker.check_env(env)
    env.close()


def test_an_unknown_or_malformed_parameterisation_is_refused():
    assert set(ACTIONS) == {
        "gait_footholds_body", "gait_timing", "gait_preset_footholds_body",
        "gait_preset_footholds_body_swing", "gait_preset_footholds_body_swing_wide", "residual",
        "flip_reference",
    }  # fmt: skip
    assert isinstance(action_parameterization("gait_timing"), GaitTimingAction)
    custom = GaitFootholdBodyAction()
    assert action_parameterization(custom) is custom
    with pytest.raises(ConfigError, match="one of"):
        action_parameterization("residual_everything")
    with pytest.raises(ConfigError, match="size"):
        action_parameterization(object())
    with pytest.raises(ValueError, match="one of"):
        gymnasium.make("Panther/Trot-v0", backend="srb", action="nope")


@pytest.mark.parametrize("backend", ["srb", "pybullet"])
def test_the_residual_action_is_the_baseline_at_zero_and_bounded_otherwise(backend):
    zero = gymnasium.make("Panther/Trot-v0", backend=backend, action="residual").unwrapped
    plain = gymnasium.make("Panther/Trot-v0", backend=backend).unwrapped
    try:
        assert zero.action_space.shape == (24,)
        for env in (zero, plain):
            env.reset(seed=4)
        for _ in range(8):
            a, *_ = zero.step(np.zeros(24, dtype=np.float32))
            b, *_ = plain.step(np.zeros(17, dtype=np.float32))
        np.testing.assert_array_equal(a[:51], b[:51])  # the same robot, bit for bit
        controller = zero.stack.controller
        zero.step(np.ones(24, dtype=np.float32))
        np.testing.assert_allclose(controller.force_residual_world, np.tile([10.0, 10.0, 15.0], (4, 1)))
        np.testing.assert_allclose(controller.swing_residual_world, 0.03)
        forces = controller.applied_forces(controller.last_command.mpc.forces_world)
        mu = controller.mpc.config.mu
        assert (forces[:, 2] >= 0.0).all() and (np.abs(forces[:, :2]) <= mu * forces[:, 2:3] + 1e-9).all()
    finally:
        zero.close()
        plain.close()


def _states(env, action, steps=40):
    obs, _ = env.reset(seed=3)
    trace = []
    for _ in range(steps):
        obs, _, terminated, _, _ = env.step(action)
        trace.append(obs[:51])
        if terminated:
            break
    return np.array(trace)


@pytest.mark.parametrize(("entry", "preset"), [(0.5, "running_trot"), (0.9, "bound")])
def test_a_gait_preset_chosen_at_the_first_decision_is_that_preset_exactly(entry, preset):
    choosing = gymnasium.make(
        "Panther/Trot-v0", backend="srb", action="gait_preset_footholds_body", command=(1.0, 0, 0)
    )
    made = gymnasium.make("Panther/Trot-v0", backend="srb", motion=preset, command=(1.0, 0, 0))
    action = np.zeros(18, dtype=np.float32)
    action[0] = entry
    chosen = _states(choosing, action)
    assert choosing.unwrapped.stack_config.gait.name == made.unwrapped.stack_config.gait.name
    np.testing.assert_array_equal(chosen, _states(made, np.zeros(17, dtype=np.float32)))
    own = _states(choosing, np.zeros(18, dtype=np.float32))  # the next episode: back to the env's gait
    default = gymnasium.make("Panther/Trot-v0", backend="srb", command=(1.0, 0, 0))
    np.testing.assert_array_equal(own, _states(default, np.zeros(17, dtype=np.float32)))


@pytest.mark.parametrize("backend", ["srb", "pybullet"])
def test_the_swing_action_is_the_preset_action_plus_a_swing_apex_each_leg_takes_at_lift_off(backend):
    swing = gymnasium.make("Panther/Trot-v0", backend=backend, action="gait_preset_footholds_body_swing")
    preset = gymnasium.make("Panther/Trot-v0", backend=backend, action="gait_preset_footholds_body")
    rng = np.random.default_rng(5)
    action = np.zeros(19, dtype=np.float32)
    action[1:18] = rng.uniform(-0.3, 0.3, 17)  # the own gait (entry 0), retimed, stepped, offset
    np.testing.assert_array_equal(_states(swing, action), _states(preset, action[:18]))
    controller = swing.unwrapped.stack.controller
    lower = action.copy()
    lower[18] = -0.75  # 6 cm - 0.75 * 4 cm = 3 cm
    in_flight = ~controller._was_stance
    swing.step(lower)
    assert controller.swing_height_m == pytest.approx(0.03)
    np.testing.assert_array_equal(controller._swing_heights[in_flight & ~controller._was_stance], 0.06)
    for _ in range(25):  # 1 s: every leg has lifted off again
        swing.step(lower)
    np.testing.assert_allclose(controller._swing_heights, 0.03)
    for env in (swing, preset):
        env.close()


def test_the_wide_swing_action_doubles_the_timing_range_and_leaves_the_rest_as_the_narrow_one():
    wide = gymnasium.make("Panther/Trot-v0", backend="srb", action="gait_preset_footholds_body_swing_wide")
    narrow = gymnasium.make("Panther/Trot-v0", backend="srb", action="gait_preset_footholds_body_swing")
    assert wide.action_space.shape == (19,)
    np.testing.assert_array_equal(
        _states(wide, np.zeros(19, np.float32)), _states(narrow, np.zeros(19, np.float32))
    )
    rng = np.random.default_rng(6)
    action = np.zeros(19, dtype=np.float32)
    action[3:19] = rng.uniform(-0.3, 0.3, 16)  # footholds, body offsets, apex; timing untouched
    action[1], action[2] = -0.5, 0.25
    halved = action.copy()
    halved[1:3] *= 2.0  # the narrow range needs twice the entry for the same durations
    np.testing.assert_allclose(_states(wide, action), _states(narrow, halved), atol=1e-6)
    action[1:3] = (-1.0, -1.0)
    wide.reset(seed=0)
    for _ in range(20):  # past the start-up stance
        wide.step(action)
    gait = wide.unwrapped.stack.config.gait
    controller_gait = wide.unwrapped.stack.controller.gait
    assert controller_gait.stance_duration_s == pytest.approx(0.4 * gait.stance_s)
    assert controller_gait.swing_duration_s == pytest.approx(0.4 * gait.swing_s)
    for env in (wide, narrow):
        env.close()


def test_the_gait_preset_entry_is_read_at_the_first_decision_only():
    env = gymnasium.make("Panther/Trot-v0", backend="srb", action="gait_preset_footholds_body")
    env.reset(seed=0)
    action = np.zeros(18, dtype=np.float32)
    env.step(action)
    action[0] = 1.0
    env.step(action)
    assert env.unwrapped.stack_config.gait.name == "walking_trot"


def test_a_gait_preset_action_is_refused_on_a_task_without_a_velocity_command():
    with pytest.raises(ValueError, match="velocity task"):
        gymnasium.make("Panther/Pose-v0", backend="srb", action="gait_preset_footholds_body")


@pytest.mark.parametrize("scale", [0.3, -0.3])
def test_a_retimed_bound_keeps_its_reference_cycle_on_the_new_timing(scale):
    env = gymnasium.make("Panther/Trot-v0", backend="srb", motion="bound", command=(1.0, 0.0, 0.0))
    env.reset(seed=0)
    action = np.zeros(17, dtype=np.float32)
    action[:2] = scale  # stance and swing 30 % longer or shorter
    for _ in range(250):  # 10 s
        _, _, terminated, _, info = env.step(action)
        assert not terminated, f"the retimed bound fell at {info['t']} s"
    stack = env.unwrapped.stack
    bound = stack._reference.base
    assert bound.plan.stance_s == pytest.approx(0.1 * (1 + 0.3 * scale))
    times = info["t"] + np.linspace(0.0, 0.5, 101)
    pair = bound.plan.stance_pair(times - bound.cycle_t0_s)
    stance = stack.gait.in_stance(times)
    np.testing.assert_array_equal(pair == 0, stance[:, 0])  # the plan loads the front pair in its stance
    np.testing.assert_array_equal(pair == 1, stance[:, 2])
