"""The training environments: seeded, Monitor-wrapped copies in a vectorised env under VecNormalize.

The ``n_envs`` copies of a :class:`train.config.TrainConfig` run in this process (``dummy``), in
subprocesses (``subproc``) or as Ray actors (``ray``: :class:`train.ray_vec_env.RayVecEnv`, on a
local Ray or a multi-machine cluster). Copy ``i`` first resets with ``seed + i`` and then continues
its own random stream; the held-out evaluation (:mod:`train.heldout`) uses other seeds.
"""

from __future__ import annotations

import os
from functools import partial
from typing import Any

import gymnasium
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

import envs  # noqa: F401 - registers the Panther ids
from policies.export import vecnormalize_path_for
from train.config import TrainConfig
from train.policy_io import policy_metadata


def panther_env_ids() -> list[str]:
    """The registered ``Panther/*`` Gymnasium ids, sorted."""
    return sorted(i for i in gymnasium.registry if i.startswith("Panther/"))


def build_env(env_id: str, backend: str, conditions: str | None = None, **env_kwargs: Any) -> gymnasium.Env:
    """The bare environment of a run: ``gymnasium.make(env_id, backend=..., **env_kwargs)``, or with
    ``conditions`` (a ``train.benchmark`` task) episodes on that benchmark's draws
    (:class:`train.benchmark_env.BenchmarkTrainingEnv`, whose seeded resets set the draws)."""
    if conditions is not None:
        from train.benchmark_env import BenchmarkTrainingEnv

        return BenchmarkTrainingEnv(conditions, backend, env_kwargs.get("action"))
    return gymnasium.make(env_id, backend=backend, **env_kwargs)


def make_env(
    env_id: str,
    backend: str,
    seed: int,
    monitor_dir: str | os.PathLike | None,
    rank: int = 0,
    append_monitor: bool = False,
    *,
    conditions: str | None = None,
    **env_kwargs: Any,
) -> gymnasium.Env:
    """One seeded environment, wrapped in SB3's ``Monitor`` (episode return and length per row).

    Args:
        env_id: registered id, e.g. "Panther/Trot-v0".
        backend: "srb" or "pybullet".
        seed: seeds the first ``reset`` and the action and observation spaces.
        monitor_dir: the monitor file is ``<monitor_dir>/<rank>.monitor.csv``; None keeps the episode
            statistics in memory only.
        rank: index of this copy in a vectorised env (names the monitor file).
        append_monitor: append to an existing monitor file (resuming) instead of overwriting it.
        conditions: train on this benchmark task's draws (:func:`build_env`).
        **env_kwargs: further arguments of ``gymnasium.make``.

    Returns:
        The Monitor-wrapped environment, already reset once with ``seed``.
    """
    import envs  # noqa: F401, F811 - the ids, also in a worker that unpickled this function by value

    env = build_env(env_id, backend, conditions, **env_kwargs)
    filename = None
    if monitor_dir is not None:
        os.makedirs(monitor_dir, exist_ok=True)
        filename = os.path.join(os.fspath(monitor_dir), str(rank))
    env = Monitor(env, filename=filename, override_existing=not append_monitor)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    env.observation_space.seed(seed)
    return env


def make_vec_env(
    config: TrainConfig, monitor_dir: str | os.PathLike | None, append_monitor: bool = False
) -> VecNormalize:
    """``config.n_envs`` seeded :func:`make_env` copies in the ``config.vec_env`` vectorised env,
    under a VecNormalize that normalises as ``config`` says (possibly nothing: then it only passes
    through, and ``vecnormalize.pkl`` is still written), or with the statistics saved beside
    ``config.resume``, if any."""
    env_id, backend, kwargs = config.env_id, config.backend, config.env_kwargs
    thunks = [
        partial(
            make_env,
            env_id,
            backend,
            config.seed + rank,
            monitor_dir,
            rank,
            append_monitor,
            conditions=config.conditions,
            **kwargs,
        )
        for rank in range(config.n_envs)
    ]
    if config.vec_env == "subproc":
        venv: VecEnv = SubprocVecEnv(thunks, start_method="fork")
    elif config.vec_env == "ray":
        from train.ray_vec_env import RayVecEnv

        venv = RayVecEnv(thunks, config.ray_address)
    else:
        venv = DummyVecEnv(thunks)
    statistics = vecnormalize_path_for(config.resume) if config.resume is not None else None
    if statistics is not None and statistics.exists():
        normalized = VecNormalize.load(str(statistics), venv)
        normalized.training = True
        return normalized
    return VecNormalize(
        venv, norm_obs=config.normalize_obs, norm_reward=config.normalize_reward, gamma=config.gamma
    )


def training_metadata(config: TrainConfig, venv: VecNormalize) -> dict[str, Any]:
    """:func:`train.policy_io.policy_metadata` of the training env (copy 0 in this process, or a
    probe built alike when the copies run elsewhere), with the algorithm's name."""
    base = venv.venv
    if isinstance(base, DummyVecEnv):
        metadata = policy_metadata(base.envs[0], config.env_id)
    else:
        probe = build_env(
            config.env_id, config.backend, config.conditions, disable_env_checker=True, **config.env_kwargs
        )
        try:
            metadata = policy_metadata(probe, config.env_id)
        finally:
            probe.close()
    return metadata | {"algorithm": config.algo}


def episode_stats(venv: VecNormalize) -> tuple[list[float], list[int]]:
    """Raw returns and lengths of this run's finished training episodes, in time order over all
    copies (from each copy's Monitor, wherever it runs)."""
    names = ("get_episode_times", "get_episode_rewards", "get_episode_lengths")
    columns = [venv.venv.env_method(name) for name in names]
    episodes = [episode for copy in zip(*columns) for episode in zip(*copy)]
    episodes.sort(key=lambda e: e[0])
    return [float(e[1]) for e in episodes], [int(e[2]) for e in episodes]
