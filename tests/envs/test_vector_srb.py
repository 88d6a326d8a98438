"""The vectorised SRB env: robot i is a single SRB env seeded seed + i, next-step autoreset, batched
spaces and infos, registration, bad arguments."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils import env_checker
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

import envs  # noqa: F401 - registers the ids
from envs.disturbance import Push
from envs.vector_srb import SRBVectorEnv, batch_infos
from rfmpc.errors import ActionError

TROT = "Panther/Trot-v0"
FALL_PUSH = Push((0.0, 300.0, 0.0), 0.0, 0.3)
"""A lateral shove that topples the robot within a few decisions (at the third with zero actions)."""


def actions_for(num_envs: int, steps: int, size: int = 17, seed: int = 7) -> np.ndarray:
    """(steps, num_envs, size) float32 actions in [-0.5, 0.5]."""
    return np.random.default_rng(seed).uniform(-0.5, 0.5, (steps, num_envs, size)).astype(np.float32)


def single_rollout(seed, actions, reset_options=None, max_episode_steps=None):
    """One ``gymnasium.make`` SRB env reset with ``seed`` and fed ``actions`` (steps, size), reset
    as the vector env's next-step autoreset does: observations (steps + 1, obs size), rewards,
    terminations, truncations (steps,) of each step."""
    env = gymnasium.make(TROT, backend="srb", max_episode_steps=max_episode_steps)
    obs, _ = env.reset(seed=seed, options=reset_options)
    trace, rewards, terminations, truncations = [obs], [], [], []
    ended = False
    for action in actions:
        if ended:
            obs, _ = env.reset()
            reward, terminated, truncated = 0.0, False, False
        else:
            obs, reward, terminated, truncated, _ = env.step(action)
        ended = terminated or truncated
        trace.append(obs)
        rewards.append(reward)
        terminations.append(terminated)
        truncations.append(truncated)
    env.close()
    return np.array(trace), np.array(rewards), np.array(terminations), np.array(truncations)


def vector_rollout(vec, actions, seed):
    """The same of every robot of ``vec`` reset with ``seed``, fed ``actions`` (steps, num_envs,
    size): each output with robots on axis 1."""
    obs, _ = vec.reset(seed=seed)
    trace, rewards, terminations, truncations = [obs], [], [], []
    for batch in actions:
        obs, reward, terminated, truncated, _ = vec.step(batch)
        trace.append(obs)
        rewards.append(reward)
        terminations.append(terminated)
        truncations.append(truncated)
    return np.array(trace), np.array(rewards), np.array(terminations), np.array(truncations)


def test_robot_i_is_a_single_srb_env_reset_with_seed_plus_i_bit_for_bit():
    steps, seed = 40, 11  # 1.6 s of trot under random actions
    vec = SRBVectorEnv(TROT, 3)
    actions = actions_for(3, steps)
    trace, rewards, terminations, truncations = vector_rollout(vec, actions, seed)
    for i in range(3):
        single = single_rollout(seed + i, actions[:, i])
        assert np.array_equal(trace[:, i], single[0])
        assert np.array_equal(rewards[:, i], single[1])
        assert np.array_equal(terminations[:, i], single[2]) and np.array_equal(truncations[:, i], single[3])
    assert not terminations.any() and not truncations.any()
    assert not np.array_equal(trace[:, 0], trace[:, 1])  # the seeds differ: so do the robots
    vec.close()


def test_autoreset_comes_at_the_step_after_a_termination_or_a_truncation():
    """Robot 0 is toppled by a push (reset option of its episode only) and terminates; the others
    reach the 6-decision limit; each is reset at the step after, as a single env would be."""
    steps, seed, limit = 9, 20, 6
    vec = SRBVectorEnv(TROT, 3, max_episode_steps=limit)
    vec.reset(seed=seed)
    mask = np.array([True, False, False])
    obs, infos = vec.reset(seed=[seed, None, None], options={"reset_mask": mask, "push": FALL_PUSH})
    assert infos["_t"].tolist() == [True, False, False]
    actions = actions_for(3, steps)
    rows = [vec.step(batch) for batch in actions]
    trace = np.array([obs] + [row[0] for row in rows])
    rewards, terminations, truncations = (np.array([row[k] for row in rows]) for k in (1, 2, 3))
    references = [
        single_rollout(seed, actions[:, 0], {"push": FALL_PUSH}, limit),
        *(single_rollout(seed + i, actions[:, i], None, limit) for i in (1, 2)),
    ]
    for i, single in enumerate(references):
        assert np.array_equal(trace[:, i], single[0])
        assert np.array_equal(rewards[:, i], single[1])
        assert np.array_equal(terminations[:, i], single[2]) and np.array_equal(truncations[:, i], single[3])
    fell = int(np.flatnonzero(terminations[:, 0])[0])
    assert fell < limit - 1 and not truncations[: fell + 1, 0].any()
    after = rows[fell + 1]
    assert after[1][0] == 0.0 and not after[2][0] and not after[3][0]
    assert after[4]["t"][0] == 0.0 and not after[4]["_reward_terms"][0]  # the reset's info
    assert np.flatnonzero(truncations[:, 1]).tolist() == [limit - 1] and not terminations[:, 1:].any()
    assert rows[limit][4]["t"][1:].tolist() == [0.0, 0.0]
    vec.close()


def test_matches_gymnasiums_sync_vector_env_including_infos():
    kwargs = {"num_envs": 2, "max_episode_steps": 3}
    vec = gymnasium.make_vec(TROT, vectorization_mode="vector_entry_point", **kwargs)
    sync = gymnasium.make_vec(TROT, vectorization_mode="sync", backend="srb", **kwargs)
    assert env_checker.data_equivalence(vec.reset(seed=4), sync.reset(seed=4), exact=True)
    for batch in actions_for(2, 5):  # through one autoreset
        assert env_checker.data_equivalence(vec.step(batch), sync.step(batch), exact=True)
    vec.close()
    sync.close()


def test_batch_infos_follows_gymnasiums_vector_rules():
    infos = [{"t": 0.5, "n": 2, "status": ["solved"], "terms": {"a": 1.0}}, {}, {"t": 1.5, "v": np.ones(2)}]
    expected, reference = {}, VectorEnv()
    reference.num_envs = 3
    for i, info in enumerate(infos):
        expected = reference._add_info(expected, info, i)  # what SyncVectorEnv batches with
    assert env_checker.data_equivalence(batch_infos(infos, 3), expected, exact=True)


def test_spaces_dtypes_and_returned_arrays_are_batched_and_fresh():
    vec = SRBVectorEnv(TROT, 4, action="gait_timing")
    robot = vec.envs[0]
    assert vec.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert vec.single_observation_space == robot.observation_space
    assert vec.single_action_space == robot.action_space and robot.action_space.shape == (6,)
    assert vec.observation_space == batch_space(robot.observation_space, 4)
    assert vec.action_space == batch_space(robot.action_space, 4) and vec.action_space.shape == (4, 6)
    for space, kind in ((vec.single_observation_space, "observation"), (vec.single_action_space, "action")):
        env_checker.check_space_limit(space, kind)
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (4, 57) and obs.dtype == np.float32 and vec.observation_space.contains(obs)
    first = vec.step(np.zeros((4, 6), dtype=np.float32))
    kept = [np.copy(array) for array in first[:4]]
    second = vec.step(np.ones((4, 6), dtype=np.float32))
    for array, copy in zip(first[:4], kept):
        assert np.array_equal(array, copy)  # the next step did not write into what was returned
    obs, rewards, terminations, truncations, infos = second
    assert vec.observation_space.contains(obs) and not np.array_equal(obs, first[0])
    assert rewards.shape == (4,) and rewards.dtype == np.float64 and np.isfinite(rewards).all()
    assert (
        terminations.dtype == truncations.dtype == np.bool_
        and terminations.shape == truncations.shape == (4,)
    )
    assert infos["t"].shape == (4,) and infos["_t"].all() and infos["reward_terms"]["tracking"].shape == (4,)
    env_checker.check_env(robot)  # each robot is an env that passes gymnasium's checker
    vec.close()


def test_same_seed_same_batch_and_seed_lists_give_each_robot_its_own():
    first, second = SRBVectorEnv(TROT, 2), SRBVectorEnv(TROT, 2)
    action = np.zeros((2, 17), dtype=np.float32)
    assert np.array_equal(first.reset(seed=3)[0], second.reset(seed=3)[0])
    assert np.array_equal(first.step(action)[0], second.step(action)[0])
    listed = second.reset(seed=[4, 3])[0]
    assert np.array_equal(listed[0], first.reset(seed=3)[0][1])  # robot 1 of seed 3 had seed 4
    first.close()
    second.close()


@pytest.mark.parametrize("task_id", [*(f"Panther/{n}-v0" for n in ("Trot", "Bound", "Pose", "Balance")),
                                     "Panther/Backflip-v0"])  # fmt: skip
def test_make_vec_builds_it_for_every_panther_id_with_the_registrations_time_limit(task_id):
    vec = gymnasium.make_vec(task_id, num_envs=2)
    assert isinstance(vec, SRBVectorEnv) and vec.spec.id == task_id
    assert vec.max_episode_steps == gymnasium.spec(task_id).max_episode_steps
    assert all(robot.backend == "srb" for robot in vec.envs)
    obs, _ = vec.reset(seed=0)
    assert obs.shape == vec.observation_space.shape
    vec.close()


def test_make_time_arguments_reach_every_robot():
    vec = gymnasium.make_vec(TROT, num_envs=2, command=(0.3, 0.0, 0.0), max_episode_steps=None)
    assert vec.max_episode_steps is None
    assert all(np.array_equal(robot.command, [0.3, 0.0, 0.0]) for robot in vec.envs)
    vec.close()


def test_rgb_array_gives_one_frame_per_robot():
    vec = SRBVectorEnv(TROT, 2, render_mode="rgb_array")
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and all(frame.shape == (240, 320, 3) for frame in frames)
    vec.close()
    assert SRBVectorEnv(TROT, 1).render() is None


@pytest.mark.parametrize("num_envs", [0, -2, 1.5, True, "4"])
def test_a_bad_number_of_robots_is_refused(num_envs):
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        SRBVectorEnv(TROT, num_envs)


def test_other_bad_arguments_are_refused_with_a_clear_error():
    with pytest.raises(ValueError, match=r"'srb' backend only.*vectorization_mode='sync'"):
        SRBVectorEnv(TROT, 2, backend="pybullet")
    with pytest.raises(ValueError, match="'srb' backend only"):
        gymnasium.make_vec(TROT, num_envs=2, backend="pybullet")
    with pytest.raises(ValueError, match="max_episode_steps"):
        SRBVectorEnv(TROT, 2, max_episode_steps=0)
    vec = SRBVectorEnv(TROT, 2)
    with pytest.raises(ValueError, match="num_envs=2 entries"):
        vec.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": [True, False]})
    vec.reset(seed=0)
    with pytest.raises(ActionError, match=r"shape \(2, 17\)"):
        vec.step(np.zeros(17, dtype=np.float32))
    before = vec.envs[0].measurement.t_s
    with pytest.raises(ActionError, match=r"finite; rows \[1\]"):
        vec.step(np.stack([np.zeros(17), np.full(17, np.nan)]))
    assert vec.envs[0].measurement.t_s == before  # no robot stepped
    with pytest.raises(ActionError, match="numbers"):
        vec.step([["a"] * 17] * 2)
    vec.close()
