"""The Gymnasium environments: API conformance, determinism, the zero-action baseline, bad input."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils import env_checker

import envs  # noqa: F401 - registers the ids
from envs.disturbance import Push, PushSequence
from rfmpc.errors import ActionError, ConfigError

IDS = ("Panther/Trot-v0", "Panther/Bound-v0", "Panther/Pose-v0", "Panther/Balance-v0")
BACKENDS = ("pybullet", "srb")


WRAPPED_NOTICE = "is different from the unwrapped version"
"""Gymnasium's own notice for any env passed to check_env with its wrappers (TimeLimit of the
registration, OrderEnforcing, PassiveEnvChecker): the one warning not turned into an error."""


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("unwrapped", [True, False], ids=["unwrapped", "as-made"])
def test_gymnasium_check_env_passes_on_the_default_env_without_warnings(env_id, backend, unwrapped):
    """All of gymnasium's ``check_env``, step determinism and render checks included, on the env as
    ``gymnasium.make`` gives it (no option set); warnings fail."""
    made = gymnasium.make(env_id, backend=backend, render_mode="rgb_array")
    env = made.unwrapped if unwrapped else made
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=f".*{WRAPPED_NOTICE}")
        env_checker.check_env(env, skip_render_check=False)
    made.close()


def test_the_wall_clock_solve_time_is_in_info_only_when_asked():
    env = gymnasium.make("Panther/Trot-v0", backend="srb")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(17, dtype=np.float32))
    assert "mpc_solve_ms" not in info and env.unwrapped.last_mpc_solve_ms > 0.0
    timed = gymnasium.make("Panther/Trot-v0", backend="srb", timing_in_info=True)
    timed.reset(seed=0)
    assert timed.step(np.zeros(17, dtype=np.float32))[4]["mpc_solve_ms"] > 0.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_gives_an_identical_rollout_and_reward_terms_sum(backend):
    def rollout(env, seed):
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(7)
        trace, rewards = [obs], []
        for _ in range(25):  # 1 s of trot under random actions
            obs, reward, _, _, info = env.step(rng.uniform(-0.5, 0.5, 17).astype(np.float32))
            assert reward == pytest.approx(sum(info["reward_terms"].values()))
            assert info["qp_status"] == ["solved"] and env.unwrapped.last_mpc_solve_ms > 0.0
            trace.append(obs)
            rewards.append(reward)
        return np.array(trace), rewards

    env = gymnasium.make("Panther/Trot-v0", backend=backend)
    first, first_rewards = rollout(env, 3)
    again, again_rewards = rollout(env, 3)  # same env, reset with the same seed
    other = gymnasium.make("Panther/Trot-v0", backend=backend)
    fresh, fresh_rewards = rollout(other, 3)  # a new env
    different, _ = rollout(other, 4)
    assert first.dtype == np.float32 and np.isfinite(first).all()
    assert np.array_equal(first, again) and first_rewards == again_rewards
    assert np.array_equal(first, fresh) and first_rewards == fresh_rewards
    assert not np.array_equal(first, different)
    env.close()
    other.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_zero_action_trots_forward_like_the_baseline(backend):
    env = gymnasium.make("Panther/Trot-v0", backend=backend)
    env.reset(seed=0)
    for _ in range(50):  # 2 s
        _, _, terminated, _, info = env.step(np.zeros(17, dtype=np.float32))
        assert not terminated
    body = env.unwrapped.controller_body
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
    body = env.unwrapped.controller_body
    assert body.p_com_world[0] > 2.5  # measured 3.5 m after 4 s (ramp at 1 m/s^2 to 1 m/s)
    env.close()


def test_a_bound_timing_with_a_stance_longer_than_its_swing_lengthens_the_swing():
    """Every in-range action is taken: a bound cannot have a negative flight, so the swing follows."""
    env = gymnasium.make("Panther/Bound-v0", backend="srb")
    env.reset(seed=0)
    action = np.zeros(17, dtype=np.float32)
    action[:2] = 1.0, -1.0  # longest stance, shortest swing
    for _ in range(60):  # past the start-up stance, so the retiming applies
        env.step(action)
    params = env.unwrapped.stack.gait.params
    assert params.stance_s > env.unwrapped.stack.config.gait.stance_s
    assert params.swing_s == params.stance_s
    env.close()


def test_bad_actions_raise_a_clear_error():
    env = gymnasium.make("Panther/Pose-v0", backend="srb")
    env.reset(seed=0)
    with pytest.raises(ActionError, match="shape"):
        env.step(np.zeros(5, dtype=np.float32))
    with pytest.raises(ActionError, match="finite"):
        env.step(np.full(17, np.nan, dtype=np.float32))
    env.close()


def test_rgb_array_frames_show_the_robot():
    env = gymnasium.make("Panther/Trot-v0", backend="srb", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # not a blank image
    env.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_lateral_push_moves_the_body_sideways_and_is_recovered(backend):
    from envs.disturbance import Push

    env = gymnasium.make("Panther/Trot-v0", backend=backend, push=Push((0.0, 20.0, 0.0), 0.4, 0.2))
    env.reset(seed=0)
    lateral = []
    for _ in range(75):  # 3 s
        _, _, terminated, _, _ = env.step(np.zeros(17, dtype=np.float32))
        assert not terminated
        lateral.append(env.unwrapped.controller_body.v_com_world[1])
    # measured peaks 0.34 (srb) and 0.39 m/s (pybullet) right after the push, about 0.03 at the end
    assert max(lateral[10:20]) > 0.2 and abs(lateral[-1]) < 0.1
    env.close()


def test_disturbance_options_are_checked_at_the_edge():
    from envs.disturbance import Push
    from rfmpc.errors import ConfigError

    with pytest.raises(ValueError, match="friction"):
        gymnasium.make("Panther/Trot-v0", backend="srb", friction=0.0)
    with pytest.raises(ValueError, match="mass_scale"):
        gymnasium.make("Panther/Trot-v0", backend="srb", mass_scale=-1.0)
    with pytest.raises(ConfigError, match="duration"):
        Push((0.0, 20.0, 0.0), 1.0, 0.0)
    with pytest.raises(ConfigError, match="three finite"):
        Push((0.0, np.nan, 0.0), 1.0, 0.2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_balance_keeps_the_body_level_on_the_rocking_platform(backend):
    env = gymnasium.make("Panther/Balance-v0", backend=backend)
    env.reset(seed=0)
    tilt = []
    for _ in range(75):  # 3 s, 1.5 rocking periods
        _, _, terminated, _, _ = env.step(np.zeros(17, dtype=np.float32))
        assert not terminated
        tilt.append(np.arccos(min(1.0, env.unwrapped.body.R_world_from_body[2, 2])))
    # board tilt 0.15 rad; measured body tilt over 10 s: 0.0004 (srb), 0.017 (pybullet on the
    # estimator, whose IMU attitude noise is 0.005 rad), 0.0025 rad (pybullet on ground truth)
    assert max(tilt) < 0.035
    if backend == "pybullet":
        assert (
            env.unwrapped.plant.platform.tilt_rad() > 0.1
            and env.unwrapped.plant.platform.feet_on_board().all()
        )
    env.close()


def test_pybullet_runs_on_the_estimator_and_the_observer_by_default_or_on_ground_truth():
    """The default stack (IMU + leg-kinematics filter, observer touchdowns) against ground truth."""
    from rfmpc.event_gait import EventBasedGait

    results = {}
    for options in ({}, {"state_source": "ground_truth", "contact_detection": "schedule"}):
        env = gymnasium.make("Panther/Trot-v0", **options)
        env.reset(seed=0)
        height_error, speed = [], []
        for _ in range(50):  # 2 s
            _, _, terminated, _, _ = env.step(np.zeros(17, dtype=np.float32))
            assert not terminated
            truth, seen = env.unwrapped.body, env.unwrapped.controller_body
            height_error.append(seen.p_com_world[2] - truth.p_com_world[2])
            speed.append(truth.v_com_world[0])
        results[env.unwrapped.state_source] = (np.abs(height_error).max(), np.mean(speed[25:]))
        gait = env.unwrapped.stack.controller.gait
        assert isinstance(gait, EventBasedGait) == (not options)
        if not options:
            kinds = [kind for _, _, kind in gait.touchdown_times]
            assert len(kinds) >= 12 and "timeout" not in kinds  # measured 14, all seen by the observer
        env.close()
    assert results["ground_truth"][0] == 0.0
    assert 0.0 < results["estimator"][0] < 0.01  # measured 0.6 mm over 10 s
    for _, mean_speed in results.values():
        assert abs(mean_speed - 0.5) < 0.1


def test_the_srb_backend_rejects_the_estimator():
    with pytest.raises(ValueError, match="srb backend"):
        gymnasium.make("Panther/Trot-v0", backend="srb", state_source="estimator")


def test_random_actions_do_not_knock_the_baseline_over():
    """RF-MPC stays the stabiliser under any action, the gait's start-up stance included (where a
    retiming used to merge the diagonal pairs and drop the robot)."""
    env = gymnasium.make("Panther/Trot-v0", backend="srb")
    for seed in range(2):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(100):  # 4 s; measured: every 10 s episode survives at std 1 (returns 331-336)
            action = np.clip(rng.normal(0.0, 1.0, 17), -1.0, 1.0).astype(np.float32)
            _, _, terminated, _, _ = env.step(action)
            assert not terminated
    env.close()


def test_reset_options_set_this_episode_and_unknown_ones_raise():
    from envs.disturbance import Push

    env = gymnasium.make("Panther/Trot-v0", backend="srb")
    zero = np.zeros(17, dtype=np.float32)
    push = Push((0.0, 30.0, 0.0), 0.1, 0.2)
    env.reset(seed=0, options={"command": (0.2, 0.0, 0.0), "push": push, "friction": 0.5})
    unwrapped = env.unwrapped
    assert unwrapped.stack.velocity_command.vx == 0.2 and unwrapped.plant.sim.friction == 0.5
    for _ in range(10):
        obs = env.step(zero)[0]
    assert obs[48] == pytest.approx(0.2)  # the command in the observation
    assert unwrapped.body.v_com_world[1] > 0.1  # the push acted
    env.reset(seed=0)  # back to the make-time values
    assert unwrapped.stack.velocity_command.vx == 0.5 and unwrapped.plant.sim.friction == 1.0
    assert unwrapped.push is None
    for bad, match in (
        ("fast", "dict"),
        ({"speed": 1.0}, "unknown reset options"),
        ({"command": (100.0, 0.0, 0.0)}, "beyond what the trot task supports"),
        ({"command": (0.0, 0.0, 50.0)}, "yaw rate"),
        ({"friction": -1.0}, "friction"),
        ({"push": (0.0, 20.0, 0.0)}, "Push"),
    ):
        with pytest.raises(ValueError, match=match):
            env.reset(seed=0, options=bad)


def test_commands_beyond_the_task_are_refused_at_make():
    with pytest.raises(ValueError, match="vx"):
        gymnasium.make("Panther/Trot-v0", backend="srb", command=(3.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="pitch"):
        gymnasium.make("Panther/Pose-v0", backend="srb", command=(0.0, 1.2, 0.0))


def test_friction_option_reaches_the_pybullet_ground():
    env = gymnasium.make("Panther/Trot-v0")
    env.reset(seed=0)
    env.reset(seed=0, options={"friction": 0.3})
    plant = env.unwrapped.plant.sim
    assert plant.client.getDynamicsInfo(plant.ground, -1)[1] == pytest.approx(0.3)
    env.close()


def test_another_gait_preset_and_ramp_on_a_velocity_task():
    env = gymnasium.make("Panther/Trot-v0", backend="srb", motion="bound", ramp_accel_mps2=1.0).unwrapped
    try:
        assert env.stack_config.gait.name == "bound" and env.stack_config.reference.accel_mps2 == 1.0
    finally:
        env.close()
    for kwargs, message in (
        ({"motion": "gallop"}, "motion must be one of"),
        ({"ramp_accel_mps2": 0.0}, "ramp"),
    ):
        with pytest.raises(ValueError, match=message):
            gymnasium.make("Panther/Trot-v0", backend="srb", **kwargs)
    with pytest.raises(ValueError, match="velocity tasks"):
        gymnasium.make("Panther/Pose-v0", backend="srb", motion="bound")


def test_a_push_sequence_acts_push_by_push():
    first, second = Push((10.0, 0.0, 0.0), 1.0, 0.2), Push((0.0, -5.0, 0.0), 2.0, 0.2)
    pushes = PushSequence((second, first))
    assert pushes.wrench_at(0.5) is None and pushes.wrench_at(2.1).force_world[1] == -5.0
    assert pushes.wrench_at(1.1).force_world[0] == 10.0 and pushes.wrench_at(1.5) is None
    with pytest.raises(ConfigError, match="overlap"):
        PushSequence((first, Push((1.0, 0.0, 0.0), 1.1, 0.2)))


def test_a_command_range_draws_a_command_at_every_reset():
    env = gymnasium.make(
        "Panther/Trot-v0", backend="srb", command_range=((0.2, 1.6), (0.0, 0.0), (-0.5, 0.5))
    )
    try:
        commands = []
        for seed in range(4):
            env.reset(seed=seed)
            commands.append(env.unwrapped.command.copy())
            assert env.unwrapped.stack.velocity_command.vx == pytest.approx(commands[-1][0])
        commands = np.array(commands)
        assert (commands[:, 0] >= 0.2).all() and (commands[:, 0] <= 1.6).all() and (commands[:, 1] == 0).all()
        assert len(np.unique(commands[:, 0])) == 4
        env.reset(seed=0)
        np.testing.assert_array_equal(env.unwrapped.command, commands[0])  # seeded
        env.reset(seed=9, options={"command": (0.4, 0.0, 0.0)})
        np.testing.assert_array_equal(env.unwrapped.command, [0.4, 0.0, 0.0])  # an explicit one wins
    finally:
        env.close()
    for bad in (((0.2, 9.0), (0, 0), (0, 0)), ((1.0, 0.2), (0, 0), (0, 0)), "fast"):
        with pytest.raises(ValueError):
            gymnasium.make("Panther/Trot-v0", backend="srb", command_range=bad)
