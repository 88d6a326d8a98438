"""Stable-baselines3 PPO on the Panther environments (RF-MPC underneath, the policy acts as a residual).

::

    python -m train.ppo --env Panther/Trot-v0 --backend srb --timesteps 50000 --seed 0 --out runs/ppo-trot
        [--n-envs 1] [--checkpoint-every 10000] [--resume runs/ppo-trot/checkpoints/ppo_20000_steps.zip]
        [--vec-env dummy|subproc|ray] [--ray auto|local|ADDRESS]

The ``--n-envs`` copies run in this process (``dummy``, the default), in subprocesses
(``subproc``) or as Ray actors (``--ray``: :class:`train.ray_vec_env.RayVecEnv`, on a local Ray or
a multi-machine cluster).

Writes into ``--out``: ``model.zip`` (the final SB3 model), ``vecnormalize.pkl`` (the running
statistics of :class:`~stable_baselines3.common.vec_env.VecNormalize`; by default only the reward is
normalised, so ``model.zip`` alone acts on raw observations), ``checkpoints/ppo_<N>_steps.zip`` (SB3
:class:`~stable_baselines3.common.callbacks.CheckpointCallback`, with
``ppo_vecnormalize_<N>_steps.pkl``), ``monitor/<rank>.monitor.csv`` (one row per episode: raw return
``r``, length ``l`` in decisions, wall time ``t`` [s]), ``progress.csv`` (SB3's logger: rollout and
loss statistics per PPO iteration) and ``train_summary.json`` (see :func:`train`).

``--timesteps`` is the *total* number of environment steps (decisions, summed over the ``--n-envs``
copies); with ``--resume`` training continues from the checkpoint's step count up to that total, with
the checkpoint's hyperparameters, and appends to the monitor files. PPO trains whole rollouts of
``n_steps x n_envs`` steps: a budget below one rollout is refused, and one that is not a multiple
is rounded up to the next whole rollout, with a warning on stderr; ``train_summary.json`` records
both (``timesteps_requested``, ``timesteps``).

Every saved model (``model.zip`` and the checkpoints) carries what it was trained on (env id, task,
backend, action parameterisation, space shapes; :func:`train.policy_io.policy_metadata`) in the zip,
and ``model.meta.json`` beside ``model.zip`` holds the same; :func:`train.policy_io.load_policy`
uses it to refuse a policy on an environment it was not trained for (``--resume`` is checked the
same way).

**Command line.** Bad input (an unknown ``--env``, a ``--timesteps`` below one rollout, a negative
``--seed``, a missing or foreign ``--resume`` file, an ``--out`` that is a file, an option out of its
range) exits with status 2 and one line on stderr, before anything is created. A progress bar
(tqdm, on stderr) is shown only when stderr is a terminal.

**Why these PPO defaults** (:class:`PPOConfig`; measured on ``Panther/Trot-v0``, srb, 2-core CPU).

* *Residual around the baseline.* The zero action is the pure RF-MPC baseline, which already trots
  (return about 391-401 of at most 425, depending on the env version). SB3's orthogonal
  initialisation gives the action head a gain of 0.01, so the initial mean action is ~1e-3, and
  ``log_std_init`` sets the exploration. With the gait start-up working as intended (measured on a
  patched copy of the env that holds the gait timing during the start-up stance), zero-mean
  Gaussian actions cost per episode: std 1 (SB3's default log_std 0) about 60-130 of the return
  and some falls, std 0.37 (log_std -1) about 20, std 0.135 about 6. PPO at log_std 0 for 3072
  steps degraded the deterministic policy from 399.8 / 397.8 to 377.0 / 391.5 (seeds 0 / 1); at -1
  it stayed at 399.2 / 399.0. Hence the default -1. **But** on the environment as it is now, any
  nonzero gait-timing action in the first decisions collapses the trot's diagonal phase offsets
  (``GaitSchedule.retimed`` inside the lengthened start-up stance), so *every* policy with a
  continuous action, the untrained one included, falls within 0.5-1 s until it learns to
  compensate with the phase-shift actions; there larger exploration learns faster (deterministic
  return after 3072 steps: log_std 0: 330-352, never falls; -1: 38-237; -2: 38-39; seeds 0-2).
* *Small networks.* 64x64 tanh for the actor and, separately, the critic: 68 inputs, 17 outputs, a
  few thousand parameters; larger nets only cost time on a 2-core machine.
* *Rollouts of whole episodes.* An episode is 250 decisions (10 s); ``n_steps=1024`` per environment
  holds about four, ``batch_size=64`` gives 16 minibatches per epoch, 10 epochs. ``gamma=0.99`` (a
  horizon of about 100 decisions = 4 s, several gait cycles) and ``gae_lambda=0.95``.
* *Reward normalisation only.* Returns are O(100) (about 1.6 per step); :class:`VecNormalize` scales
  the reward by the running std of the discounted return (training-time only, not part of the
  policy), which keeps the value loss O(1) (raw rewards: 40-150 in the smoke run) next to the policy
  loss under SB3's single gradient-norm clip of 0.5. The actor's progress in the smoke run was
  similar either way (3 seeds). The observations are already O(1) by construction (see
  ``envs.panther_env``), so they are not normalised by default: ``model.zip`` is then self-contained
  (``train.evaluate`` can load it as is). ``normalize_obs=True`` is available; :mod:`policies.export`
  then bakes the statistics into the exported module.
* ``torch.set_num_threads(1)``: faster for these small MLPs on this project's 2-core machines.

**Reproducibility.** ``seed`` seeds Python, NumPy and torch (SB3's ``set_random_seed``), the action
space, and env copy ``i`` resets with ``seed + i``; the environments are bit-reproducible (quadprog),
so the same config gives the same model on the same machine and library versions.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3 import __version__ as sb3_version
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

import envs  # noqa: F401 - registers the Panther ids
from policies.export import (
    CHECKPOINT_PREFIX,
    TRAINING_METADATA_ATTRIBUTE,
    VECNORMALIZE_NAME,
    OneLineArgumentParser,
    PolicyFileError,
    check_creatable_parent,
    load_obs_statistics,
    resolve_model_path,
    vecnormalize_path_for,
)
from rfmpc.cli_args import MAX_SEED, float_in, int_at_least, seed_int
from rfmpc.errors import ConfigError
from train.policy_io import check_policy_matches, load_model, policy_metadata, read_metadata, write_metadata

DEFAULT_ENV_ID = "Panther/Trot-v0"
MODEL_NAME = "model.zip"
SUMMARY_NAME = "train_summary.json"
LAST_EPISODES = 20
"""Number of most recent episodes averaged in ``train_summary.json``."""
"""Seeds go to ``numpy.random.seed`` (and env copy ``i`` gets ``seed + i``): 0 .. 2**32 - 1."""
VEC_ENVS = ("dummy", "subproc", "ray")
LOG_STD_RANGE = (-10.0, 2.0)
"""Accepted ``log_std_init``: a standard deviation of 4.5e-5 .. 7.4 (the actions live in [-1, 1])."""


@dataclass(frozen=True)
class PPOConfig:
    """A training run: environment, output, and the PPO hyperparameters (see the module docstring).

    Attributes:
        env_id: a registered Gymnasium id (``import envs`` registers the Panther ids).
        backend: "srb" (fast single rigid body, for training) or "pybullet".
        total_timesteps: environment steps (decisions of 0.04 s) in total, summed over ``n_envs``.
        seed: seeds Python, NumPy, torch, the spaces and the environment resets.
        out_dir: where the model, checkpoints, monitor files and summary go.
        n_envs: environment copies stepped in lockstep.
        vec_env: where they run: ``"dummy"`` (this process), ``"subproc"`` (one process each,
            SB3's ``SubprocVecEnv``) or ``"ray"`` (one Ray actor each, :class:`train.ray_vec_env.RayVecEnv`).
        ray_address: the Ray cluster for ``vec_env="ray"``: ``"auto"``, ``"local"`` or an address.
        checkpoint_every: environment steps between checkpoints (summed over envs); 0 for none.
        resume: path of a saved model (``.zip``) to continue from (its hyperparameters are used).
        env_kwargs: extra keyword arguments of ``gymnasium.make`` (e.g. ``{"command": (0.3, 0, 0)}``).
        learning_rate .. target_kl: as in :class:`stable_baselines3.PPO` (``n_steps`` per env copy).
        log_std_init: initial log standard deviation of the Gaussian policy (state-independent).
        net_arch: hidden layer sizes of the actor and, separately, of the critic.
        ortho_init: SB3's orthogonal initialisation (action head gain 0.01: initial mean ~ 0).
        normalize_obs: normalise observations with running statistics (VecNormalize).
        normalize_reward: scale rewards by the running std of the discounted return (VecNormalize).
        verbose: 1 also writes SB3's log table to stdout.
    """

    env_id: str = DEFAULT_ENV_ID
    backend: str = "srb"
    total_timesteps: int = 50_000
    seed: int = 0
    out_dir: str = "runs/ppo"
    n_envs: int = 1
    vec_env: str = "dummy"
    ray_address: str = "auto"
    checkpoint_every: int = 10_000
    resume: str | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    learning_rate: float = 3e-4
    n_steps: int = 1024
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    log_std_init: float = -1.0
    net_arch: tuple[int, ...] = (64, 64)
    ortho_init: bool = True
    normalize_obs: bool = False
    normalize_reward: bool = True
    verbose: int = 0

    def __post_init__(self) -> None:
        if self.total_timesteps < 1 or self.n_envs < 1 or self.n_steps < 2 or self.batch_size < 2:
            raise ValueError(
                "total_timesteps and n_envs must be >= 1, n_steps and batch_size >= 2; got "
                f"{self.total_timesteps}, {self.n_envs}, {self.n_steps}, {self.batch_size}"
            )
        if self.checkpoint_every < 0:
            raise ValueError(f"checkpoint_every must be >= 0, got {self.checkpoint_every}")
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {self.vec_env!r}")
        if (self.n_steps * self.n_envs) % self.batch_size:
            raise ValueError(
                f"n_steps * n_envs = {self.n_steps * self.n_envs} must be a multiple of batch_size "
                f"{self.batch_size} (no truncated minibatches)"
            )
        if not 0 <= self.seed <= MAX_SEED - (self.n_envs - 1):
            raise ValueError(
                f"seed must be in [0, {MAX_SEED - (self.n_envs - 1)}] for {self.n_envs} envs, got {self.seed}"
            )
        if not (math.isfinite(self.learning_rate) and 0.0 < self.learning_rate <= 1.0):
            raise ValueError(f"learning_rate must be in (0, 1], got {self.learning_rate}")
        if not (
            math.isfinite(self.log_std_init) and LOG_STD_RANGE[0] <= self.log_std_init <= LOG_STD_RANGE[1]
        ):
            raise ValueError(f"log_std_init must be in {list(LOG_STD_RANGE)}, got {self.log_std_init}")
        if self.resume is None and self.total_timesteps < self.rollout_steps:
            raise ValueError(
                f"total_timesteps {self.total_timesteps} is less than one PPO rollout of n_steps * n_envs = "
                f"{self.rollout_steps} steps"
            )

    @property
    def rollout_steps(self) -> int:
        """Environment steps of one PPO rollout (``n_steps`` per copy, summed over ``n_envs``)."""
        return self.n_steps * self.n_envs


def planned_timesteps(total_timesteps: int, start_timesteps: int, rollout_steps: int) -> int:
    """Steps SB3's PPO actually trains to reach ``total_timesteps`` from ``start_timesteps``: whole
    rollouts, so the remainder rounded up to a multiple of ``rollout_steps`` (0 if nothing remains)."""
    remaining = total_timesteps - start_timesteps
    return math.ceil(remaining / rollout_steps) * rollout_steps if remaining > 0 else 0


# --- environments ---------------------------------------------------------------------------------
def make_env(
    env_id: str,
    backend: str,
    seed: int,
    monitor_dir: str | os.PathLike | None,
    rank: int = 0,
    append_monitor: bool = False,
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
        **env_kwargs: further arguments of ``gymnasium.make``.

    Returns:
        The Monitor-wrapped environment, already reset once with ``seed``.
    """
    import envs  # noqa: F401, F811 - the ids, also in a worker that unpickled this function by value

    env = gymnasium.make(env_id, backend=backend, **env_kwargs)
    filename = None
    if monitor_dir is not None:
        os.makedirs(monitor_dir, exist_ok=True)
        filename = os.path.join(os.fspath(monitor_dir), str(rank))
    env = Monitor(env, filename=filename, override_existing=not append_monitor)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    env.observation_space.seed(seed)
    return env


def make_vec_env(config: PPOConfig, monitor_dir: str | os.PathLike | None, append_monitor: bool = False):
    """``config.n_envs`` seeded :func:`make_env` copies in the ``config.vec_env`` vectorised env,
    wrapped in VecNormalize as ``config`` says (or with the statistics saved beside
    ``config.resume``, if any)."""
    env_id, backend, kwargs = config.env_id, config.backend, config.env_kwargs
    thunks = [
        partial(make_env, env_id, backend, config.seed + rank, monitor_dir, rank, append_monitor, **kwargs)
        for rank in range(config.n_envs)
    ]
    if config.vec_env == "subproc":
        venv = SubprocVecEnv(thunks, start_method="fork")
    elif config.vec_env == "ray":
        from train.ray_vec_env import RayVecEnv

        venv = RayVecEnv(thunks, config.ray_address)
    else:
        venv = DummyVecEnv(thunks)
    if config.resume is not None and vecnormalize_path_for(config.resume).exists():
        venv = VecNormalize.load(str(vecnormalize_path_for(config.resume)), venv)
        venv.training = True
    elif config.normalize_obs or config.normalize_reward:
        venv = VecNormalize(
            venv, norm_obs=config.normalize_obs, norm_reward=config.normalize_reward, gamma=config.gamma
        )
    return venv


# --- training -------------------------------------------------------------------------------------
class TimingCallback(BaseCallback):
    """Wall time [s] spent collecting rollouts (env steps + policy inference) and the steps collected."""

    def __init__(self) -> None:
        super().__init__()
        self.rollout_s = 0.0
        self.rollout_steps = 0
        self._start = 0.0
        self._steps_at_start = 0

    def _on_rollout_start(self) -> None:
        self._start, self._steps_at_start = time.perf_counter(), self.model.num_timesteps

    def _on_rollout_end(self) -> None:
        self.rollout_s += time.perf_counter() - self._start
        self.rollout_steps += self.model.num_timesteps - self._steps_at_start

    def _on_step(self) -> bool:
        return True


class StderrProgressBar(BaseCallback):
    """A tqdm progress bar of the environment steps on stderr (SB3's own bar draws with rich on
    stdout, where the run summary goes).

    Args:
        total: the steps this ``learn`` call will train (:func:`planned_timesteps`).
        stream: where to draw it (default ``sys.stderr``).
    """

    def __init__(self, total: int, stream=None) -> None:
        super().__init__()
        self.total, self.stream = int(total), stream
        self._bar = None

    def _on_training_start(self) -> None:
        try:
            from tqdm import tqdm
        except ImportError:  # tqdm comes with the sim extras; without it, no bar
            return
        stream = self.stream if self.stream is not None else sys.stderr
        self._bar = tqdm(total=self.total, file=stream, unit="step", desc="PPO", dynamic_ncols=True)

    def _on_step(self) -> bool:
        if self._bar is not None:
            self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def build_model(config: PPOConfig, venv):
    """A new SB3 PPO (MlpPolicy) on ``venv`` with ``config``'s hyperparameters (CPU)."""
    policy_kwargs = {
        "net_arch": {"pi": list(config.net_arch), "vf": list(config.net_arch)},
        "log_std_init": config.log_std_init,
        "ortho_init": config.ortho_init,
    }
    return PPO(
        "MlpPolicy",
        venv,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        vf_coef=config.vf_coef,
        max_grad_norm=config.max_grad_norm,
        target_kl=config.target_kl,
        policy_kwargs=policy_kwargs,
        seed=config.seed,
        device="cpu",
        verbose=0,
    )


def train(config: PPOConfig, progress_bar: bool = False, progress_stream=None):
    """Train (or resume) PPO as ``config`` says and write the run into ``config.out_dir``.

    ``model.zip`` and every checkpoint carry :func:`train.policy_io.policy_metadata` of the training
    env (in the zip); ``model.meta.json`` beside ``model.zip`` holds the same.

    ``train_summary.json`` holds: ``timesteps`` (the model's total, whole rollouts),
    ``timesteps_requested`` (``config.total_timesteps``), ``rollout_steps``, ``timesteps_this_run``,
    ``wall_time_s``, ``steps_per_s`` (this run's steps over its wall time, updates included),
    ``rollout_steps_per_s`` (env steps + policy inference only), ``update_time_s``, ``episodes``
    (finished in this run), ``mean_return_last`` / ``mean_length_last`` (raw return and length of
    this run's last :data:`LAST_EPISODES` episodes, from the Monitor), ``last_losses`` (the final PPO
    update's statistics), ``config``, ``ppo`` (the model's effective hyperparameters), ``policy`` (the
    metadata above) and ``versions``. Resuming keeps the earlier ``progress.csv`` as
    ``progress_until_<N>.csv`` and appends to the monitor files.

    Args:
        config: the run.
        progress_bar: draw a tqdm bar of the steps (the command line does when stderr is a terminal).
        progress_stream: where the bar goes (default ``sys.stderr``).

    Returns:
        The trained :class:`stable_baselines3.PPO` (its env is the training VecEnv).
    """
    torch.set_num_threads(1)
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    resuming = config.resume is not None
    venv = make_vec_env(config, out / "monitor", append_monitor=resuming)
    if resuming:
        model = PPO.load(config.resume, env=venv, device="cpu", seed=config.seed)
    else:
        model = build_model(config, venv)
    metadata = _training_metadata(config, venv)
    setattr(model, TRAINING_METADATA_ATTRIBUTE, metadata)  # saved in the zip, checkpoints included
    start_steps = model.num_timesteps
    rollout = model.n_steps * model.n_envs
    if resuming and (out / "progress.csv").exists():  # SB3's CSV logger would overwrite it
        (out / "progress.csv").replace(out / f"progress_until_{start_steps}.csv")
    model.set_logger(configure(str(out), ["csv", "stdout"] if config.verbose else ["csv"]))
    remaining = config.total_timesteps - start_steps
    timing = TimingCallback()
    callbacks = [timing]
    if config.checkpoint_every:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(config.checkpoint_every // config.n_envs, 1),
                save_path=str(out / "checkpoints"),
                name_prefix=CHECKPOINT_PREFIX,
                save_vecnormalize=True,
            )
        )
    if progress_bar and remaining > 0:
        callbacks.append(
            StderrProgressBar(
                planned_timesteps(config.total_timesteps, start_steps, rollout), progress_stream
            )
        )
    started = time.perf_counter()
    if remaining > 0:
        callback = CallbackList(callbacks)
        model.learn(total_timesteps=remaining, callback=callback, reset_num_timesteps=not resuming)
    wall_s = time.perf_counter() - started
    last_losses = {k: float(v) for k, v in model.logger.name_to_value.items() if k.startswith("train/")}
    model.logger.record("time/total_timesteps", model.num_timesteps)
    model.logger.dump(model.num_timesteps)  # the final update's losses (SB3 logs before each update)
    model.save(out / MODEL_NAME)
    write_metadata(out / MODEL_NAME, metadata)
    vecnormalize = model.get_vec_normalize_env()
    if vecnormalize is not None:
        vecnormalize.save(str(out / VECNORMALIZE_NAME))
    returns, lengths = _episode_stats(venv)
    steps_this_run = model.num_timesteps - start_steps
    summary = {
        "env_id": config.env_id,
        "backend": config.backend,
        "timesteps": int(model.num_timesteps),
        "timesteps_requested": int(config.total_timesteps),
        "rollout_steps": int(rollout),
        "timesteps_this_run": int(steps_this_run),
        "wall_time_s": wall_s,
        "steps_per_s": steps_this_run / wall_s if wall_s > 0 else None,
        "rollout_steps_per_s": timing.rollout_steps / timing.rollout_s if timing.rollout_s > 0 else None,
        "update_time_s": wall_s - timing.rollout_s,
        "episodes": len(returns),
        "mean_return_last": float(np.mean(returns[-LAST_EPISODES:])) if returns else None,
        "mean_length_last": float(np.mean(lengths[-LAST_EPISODES:])) if lengths else None,
        "last_episodes": min(len(returns), LAST_EPISODES),
        "last_losses": last_losses,
        "config": _jsonable(asdict(config)),
        "ppo": _effective_hyperparameters(model),
        "policy": metadata,
        "versions": _versions(),
    }
    (out / SUMMARY_NAME).write_text(json.dumps(summary, indent=2) + "\n")
    return model


def _base(venv):
    """The vectorised env under a VecNormalize (or the env itself)."""
    return venv.unwrapped if hasattr(venv, "unwrapped") else venv


def _training_metadata(config: PPOConfig, venv) -> dict[str, Any]:
    """:func:`train.policy_io.policy_metadata` of the training env (copy 0 in this process, or a
    probe built alike when the copies run elsewhere)."""
    base = _base(venv)
    if isinstance(base, DummyVecEnv):
        return policy_metadata(base.envs[0], config.env_id)
    probe = gymnasium.make(
        config.env_id, backend=config.backend, disable_env_checker=True, **config.env_kwargs
    )
    try:
        return policy_metadata(probe, config.env_id)
    finally:
        probe.close()


def _episode_stats(venv) -> tuple[list[float], list[int]]:
    """Raw returns and lengths of this run's finished episodes, in time order over all copies (from
    each copy's Monitor, wherever it runs)."""
    base = _base(venv)
    columns = [
        base.env_method(name) for name in ("get_episode_times", "get_episode_rewards", "get_episode_lengths")
    ]
    episodes = [episode for copy in zip(*columns) for episode in zip(*copy)]
    episodes.sort(key=lambda e: e[0])
    return [float(e[1]) for e in episodes], [int(e[2]) for e in episodes]


def _effective_hyperparameters(model) -> dict[str, Any]:
    names = ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "ent_coef", "vf_coef")
    result: dict[str, Any] = {name: getattr(model, name) for name in names}
    result["max_grad_norm"] = model.max_grad_norm
    result["target_kl"] = model.target_kl
    result["learning_rate"] = model.lr_schedule(1.0)
    result["clip_range"] = model.clip_range(1.0)
    result["n_envs"] = model.n_envs
    result["net_arch"] = model.policy.net_arch
    result["log_std_now"] = model.policy.log_std.detach().cpu().numpy().round(4).tolist()
    return _jsonable(result)


def _versions() -> dict[str, str]:
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "stable_baselines3": sb3_version,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
    }


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, int | float | str | bool) or value is None:
        return value
    return repr(value)


# --- evaluation -----------------------------------------------------------------------------------
def rollout_returns(
    model,
    env_id: str,
    backend: str,
    seeds: list[int] | tuple[int, ...],
    deterministic: bool = True,
    vecnormalize_path: str | os.PathLike | None = None,
    **env_kwargs: Any,
) -> list[tuple[float, int]]:
    """Raw return and length (decisions) of one episode per seed; ``model=None`` is the zero action.

    Args:
        model: an SB3 model (``predict``), or None for the pure RF-MPC baseline.
        env_id, backend, env_kwargs: the environment, as for :func:`make_env`.
        seeds: the ``reset`` seed of each episode.
        deterministic: act with the policy's mean (clipped to [-1, 1]) rather than sampling.
        vecnormalize_path: statistics to normalise observations with, if the model was trained with
            ``normalize_obs``; ignored if they do not normalise observations.
    """
    normalizer = _load_obs_normalizer(vecnormalize_path)
    env = gymnasium.make(env_id, backend=backend, **env_kwargs)
    results = []
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            total, steps, done = 0.0, 0, False
            while not done:
                if model is None:
                    action = np.zeros(env.action_space.shape, dtype=np.float32)
                else:
                    action, _ = model.predict(normalizer(obs), deterministic=deterministic)
                obs, reward, terminated, truncated, _ = env.step(action)
                total, steps, done = total + float(reward), steps + 1, terminated or truncated
            results.append((total, steps))
    finally:
        env.close()
    return results


def _load_obs_normalizer(path):
    stats = load_obs_statistics(path)
    if stats is None:
        return lambda obs: obs
    mean, var, clip_obs, epsilon = stats
    return lambda obs: np.clip((obs - mean) / np.sqrt(var + epsilon), -clip_obs, clip_obs).astype(np.float32)


# --- command line ---------------------------------------------------------------------------------
def panther_env_ids() -> list[str]:
    """The registered ``Panther/*`` Gymnasium ids, sorted."""
    return sorted(i for i in gymnasium.registry if i.startswith("Panther/"))


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface (see the module docstring); its errors are one line, exit 2."""
    p = OneLineArgumentParser(prog="python -m train.ppo", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default=DEFAULT_ENV_ID, help="a registered Panther/* Gymnasium id")
    p.add_argument("--backend", default="srb", choices=("srb", "pybullet"))
    p.add_argument(
        "--timesteps",
        type=int_at_least(1),
        required=True,
        help="total environment steps (decisions), at least one rollout (--n-steps x --n-envs)",
    )
    p.add_argument("--seed", type=seed_int, default=0, help=f"0 .. {MAX_SEED}")
    p.add_argument("--out", required=True, help="output directory (under runs/); created")
    p.add_argument("--n-envs", type=int_at_least(1), default=1, help="environment copies")
    p.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        default=None,
        help="where the copies run: this process (dummy, default), subprocesses, Ray actors",
    )
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run the copies as Ray actors on the cluster at ADDRESS (auto, local, host:port)",
    )
    p.add_argument(
        "--checkpoint-every", type=int_at_least(0), default=10_000, help="env steps per checkpoint; 0: none"
    )
    p.add_argument("--resume", default=None, help="a saved model .zip to continue training")
    p.add_argument(
        "--log-std-init",
        type=float_in(*LOG_STD_RANGE),
        default=PPOConfig.log_std_init,
        help=f"initial log std of the Gaussian policy, in {list(LOG_STD_RANGE)}",
    )
    p.add_argument(
        "--n-steps",
        type=int_at_least(2),
        default=PPOConfig.n_steps,
        help="rollout length per env copy (>= 2)",
    )
    p.add_argument(
        "--batch-size",
        type=int_at_least(2),
        default=PPOConfig.batch_size,
        help="minibatch size (>= 2), a divisor of --n-steps x --n-envs",
    )
    p.add_argument(
        "--learning-rate",
        type=float_in(0.0, 1.0, low_open=True),
        default=PPOConfig.learning_rate,
        help="in (0, 1]",
    )
    p.add_argument("--normalize-obs", action="store_true", help="also normalise observations (VecNormalize)")
    p.add_argument("--no-normalize-reward", action="store_true", help="train on raw rewards")
    p.add_argument("--verbose", type=int, default=1, choices=(0, 1))
    return p


def config_from_args(args: argparse.Namespace) -> PPOConfig:
    """The :class:`PPOConfig` of parsed command-line arguments."""
    return replace(
        PPOConfig(),
        env_id=args.env,
        backend=args.backend,
        total_timesteps=args.timesteps,
        seed=args.seed,
        out_dir=args.out,
        n_envs=args.n_envs,
        vec_env="ray" if args.ray is not None else (args.vec_env or "dummy"),
        ray_address=args.ray or "auto",
        checkpoint_every=args.checkpoint_every,
        resume=args.resume,
        log_std_init=args.log_std_init,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        learning_rate=args.learning_rate,
        normalize_obs=args.normalize_obs,
        normalize_reward=not args.no_normalize_reward,
        verbose=args.verbose,
    )


def check_args(args: argparse.Namespace) -> tuple[PPOConfig, str | None]:
    """Check the parsed arguments against each other, the registry and the file system, creating
    nothing. Returns the config (``resume`` resolved to the zip's path) and a warning line, or None.

    Raises:
        ConfigError: one-line message naming the options at fault.
    """
    ids = panther_env_ids()
    if args.env not in ids:
        raise ConfigError(f"--env must be one of {', '.join(ids)}, got {args.env!r}")
    if args.ray is not None and args.vec_env not in (None, "ray"):
        raise ConfigError(
            f"--ray runs the copies as Ray actors: it does not go with --vec-env {args.vec_env}"
        )
    if args.seed > MAX_SEED - (args.n_envs - 1):
        raise ConfigError(
            f"--seed {args.seed} + --n-envs {args.n_envs} - 1 exceeds {MAX_SEED} (env copy i uses seed + i)"
        )
    check_output_dir(args.out)
    try:
        probe = gymnasium.make(args.env, backend=args.backend, disable_env_checker=True)  # no simulator yet
    except (ValueError, TypeError) as error:
        raise ConfigError(f"--env {args.env} --backend {args.backend}: {error}") from None
    try:
        if args.resume is None:
            start, n_steps, rollout_source = 0, args.n_steps, f"--n-steps {args.n_steps}"
            resume = None
        else:
            try:
                model = load_model(args.resume)
            except PolicyFileError as error:
                raise PolicyFileError(f"--resume {error}") from None
            resume = os.fspath(resolve_model_path(args.resume))
            check_policy_matches(model, read_metadata(model, resume), probe, f"--resume {args.resume}")
            start, n_steps, batch_size = int(model.num_timesteps), int(model.n_steps), int(model.batch_size)
            rollout_source = f"n_steps {n_steps} of --resume"
    finally:
        probe.close()
    rollout = n_steps * args.n_envs
    if args.resume is None and rollout % args.batch_size:
        raise ConfigError(
            f"--batch-size {args.batch_size} must divide --n-steps x --n-envs = "
            f"{args.n_steps} x {args.n_envs} = {rollout}"
        )
    if args.resume is not None and rollout % batch_size:
        raise ConfigError(
            f"the batch size {batch_size} of --resume must divide its n_steps x --n-envs = "
            f"{n_steps} x {args.n_envs} = {rollout}"
        )
    remaining = args.timesteps - start
    if args.resume is not None and remaining < 1:
        raise ConfigError(
            f"--timesteps {args.timesteps} is not above the {start} steps "
            f"--resume {args.resume} has already trained"
        )
    budget = f"--timesteps {args.timesteps}" + (f" (minus the {start} steps of --resume)" if start else "")
    if remaining < rollout:
        advice = "raise --timesteps" if args.resume is not None else "lower --n-steps or raise --timesteps"
        raise ConfigError(
            f"{budget} is less than one PPO rollout of {rollout} steps "
            f"({rollout_source} x --n-envs {args.n_envs}); {advice}"
        )
    warning = None
    planned = planned_timesteps(args.timesteps, start, rollout)
    if planned != remaining:
        warning = (
            f"{budget} is not a multiple of the {rollout}-step rollout ({rollout_source} x --n-envs "
            f"{args.n_envs}): {planned} steps will be trained"
            + (f" (to {start + planned} in total)" if start else "")
        )
    config = replace(config_from_args(args), resume=resume)
    return config, warning


def check_output_dir(path: str) -> Path:
    """``--out`` as a directory to create or reuse: not empty, not a file, under a writable folder.

    Raises:
        ConfigError: with a one-line message.
    """
    if not path.strip():
        raise ConfigError("--out must not be empty")
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {path} is an existing file, not a directory")
    if out.is_dir():
        if not os.access(out, os.W_OK | os.X_OK):
            raise ConfigError(f"--out {path} is not writable")
        return out
    check_creatable_parent(out, "--out")
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m train.ppo``; returns the exit status (bad input: SystemExit 2)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        config, warning = check_args(args)
    except ValueError as error:  # ConfigError, PolicyFileError, PolicyMismatchError, PPOConfig's own
        parser.error(str(error))
    if warning is not None:
        print(f"{parser.prog}: warning: {warning}", file=sys.stderr)
    train(config, progress_bar=sys.stderr.isatty())
    summary = json.loads((Path(config.out_dir) / SUMMARY_NAME).read_text())
    keys = ("timesteps", "wall_time_s", "steps_per_s", "rollout_steps_per_s", "episodes", "mean_return_last")
    print(json.dumps({k: summary[k] for k in keys}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
