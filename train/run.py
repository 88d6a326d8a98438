"""One training run of any algorithm of :data:`train.algorithms.ALGORITHMS`: :func:`train`.

What a run folder (``config.out_dir``) holds:

* ``config.json``: the resolved :class:`~train.config.TrainConfig` (every per-algorithm default
  filled in; with ``resume``, the resumed model's own hyperparameters); usable as ``--config``;
* ``run_info.json``: the git revision of this repository and whether the tree was dirty (null
  outside a git checkout), the Python and package versions, the command line, host and start time;
* ``model.zip`` (the final SB3 model, with its training metadata inside) and ``model.meta.json``
  (the same metadata, :mod:`train.policy_io`);
* ``vecnormalize.pkl``: the VecNormalize statistics (written even when nothing is normalised);
* ``replay_buffer.pkl`` (off-policy algorithms, SAC): the replay buffer, for ``--resume``;
* ``checkpoints/<algo>_<N>_steps.zip`` every ``checkpoint_every`` steps, with
  ``<algo>_vecnormalize_<N>_steps.pkl`` and, for SAC, ``<algo>_replay_buffer_<N>_steps.pkl``;
* ``eval.csv`` and ``eval.png``: the held-out evaluation curve (:mod:`train.heldout`), the final
  model's evaluation its last row;
* ``tb/``: TensorBoard event files (SB3's logger; skipped with one warning when tensorboard is
  not installed), ``progress.csv`` (the same scalars), ``monitor/<rank>.monitor.csv`` (one row per
  training episode: raw return ``r``, length ``l``, wall time ``t``);
* ``train_summary.json`` (see :func:`train`).

Resuming into the same folder keeps the earlier ``progress.csv``, ``config.json`` and
``run_info.json`` as ``<name>_until_<N>.<ext>`` and appends to the monitor files and ``eval.csv``.
"""

from __future__ import annotations

import json
import platform
import shlex
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, replace
from datetime import datetime
from functools import cache
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger, make_output_format

from policies.export import TRAINING_METADATA_ATTRIBUTE, VECNORMALIZE_NAME
from train.algorithms import ALGORITHMS
from train.callbacks import (
    REPLAY_BUFFER_NAME,
    Checkpoints,
    StderrProgressBar,
    TimingCallback,
    replay_buffer_path_for,
)
from train.config import TrainConfig
from train.environments import episode_stats, make_vec_env, training_metadata
from train.heldout import HeldOutEvaluation, training_seeds
from train.policy_io import write_metadata

MODEL_NAME = "model.zip"
SUMMARY_NAME = "train_summary.json"
CONFIG_NAME = "config.json"
RUN_INFO_NAME = "run_info.json"
TENSORBOARD_DIR = "tb"
LAST_EPISODES = 20
"""Number of most recent training episodes averaged in ``train_summary.json``."""
REPOSITORY = Path(__file__).resolve().parents[1]
"""The folder that holds the ``train`` package (a git checkout, or an installation's site-packages)."""
PACKAGES = (
    "numpy",
    "torch",
    "stable-baselines3",
    "gymnasium",
    "pybullet",
    "proxsuite",
    "tensorboard",
    "rfmpc",
)
"""The distributions whose versions ``run_info.json`` records (null where not installed)."""


def planned_timesteps(total_timesteps: int, start_timesteps: int, rollout_steps: int) -> int:
    """Steps SB3 actually trains to reach ``total_timesteps`` from ``start_timesteps``: whole
    rollouts, so the remainder rounded up to a multiple of ``rollout_steps`` (0 if nothing remains)."""
    remaining = total_timesteps - start_timesteps
    return -(-remaining // rollout_steps) * rollout_steps if remaining > 0 else 0


def resumed_config(config: TrainConfig, model, venv=None) -> TrainConfig:
    """``config`` with the hyperparameters of the model it resumes (and the normalisation of the
    statistics it resumes, given the VecNormalize built on them)."""
    values = ALGORITHMS[config.algo].hyperparameters(model)
    if venv is not None:
        values |= {"normalize_obs": bool(venv.norm_obs), "normalize_reward": bool(venv.norm_reward)}
    return replace(config, **values)


# --- logging and provenance -----------------------------------------------------------------------
@cache
def tensorboard_available() -> bool:
    """Whether TensorBoard logs can be written (warns, once per process, when they cannot)."""
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError:
        warnings.warn(
            "tensorboard is not installed: no TensorBoard logs (tb/) are written "
            "(pip install tensorboard, or the train extra)",
            stacklevel=2,
        )
        return False
    return True


def make_logger(out: Path, verbose: int) -> Logger:
    """SB3's logger: ``progress.csv`` in ``out``, TensorBoard events in ``out/tb`` (if available),
    and the log table on stdout with ``verbose``."""
    formats = [make_output_format("csv", str(out))]
    if verbose:
        formats.append(make_output_format("stdout", str(out)))
    if tensorboard_available():
        formats.append(make_output_format("tensorboard", str(out / TENSORBOARD_DIR)))
    return Logger(str(out), formats)


def package_versions() -> dict[str, str | None]:
    """Python's and :data:`PACKAGES`' versions (null where not installed)."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def git_revision(root: Path = REPOSITORY) -> dict[str, Any] | None:
    """``{"revision": HEAD's hash, "dirty": tracked files changed}`` of the checkout whose top folder
    is ``root``; None when ``root`` is not one (an installed package) or git is missing."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=30, check=True
        ).stdout.strip()

    try:
        if Path(git("rev-parse", "--show-toplevel")).resolve() != root.resolve():
            return None  # e.g. a site-packages inside some other checkout
        return {"revision": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "-uno"))}
    except (OSError, subprocess.SubprocessError):
        return None


def run_info(command: list[str]) -> dict[str, Any]:
    """What ``run_info.json`` holds: git revision, versions, the command line, host, start time."""
    return {
        "git": git_revision(),
        "versions": package_versions(),
        "command": shlex.join(command),
        "host": platform.node(),
        "started": datetime.now().astimezone().isoformat(timespec="seconds"),
    }


def jsonable(value: Any) -> Any:
    """``value`` with tuples as lists, NumPy scalars as Python ones and anything else as its repr."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, int | float | str | bool) or value is None:
        return value
    return repr(value)


def write_json(path: Path, value: Any) -> None:
    path.write_text(json.dumps(jsonable(value), indent=2) + "\n")


def _keep_previous(path: Path, steps: int) -> None:
    """Move ``path`` aside as ``<stem>_until_<steps><suffix>`` (resuming into the same folder)."""
    if path.exists():
        path.replace(path.with_name(f"{path.stem}_until_{steps}{path.suffix}"))


# --- the run --------------------------------------------------------------------------------------
def train(
    config: TrainConfig,
    progress_bar: bool = False,
    progress_stream=None,
    on_eval: Callable[[dict[str, Any]], None] | None = None,
    command: list[str] | None = None,
):
    """Train (or resume) ``config.algo`` as ``config`` says and write the run into ``config.out_dir``
    (the layout in the module docstring).

    ``train_summary.json`` holds: ``algo``, ``env_id``, ``backend``, ``timesteps`` (the model's
    total, whole rollouts), ``timesteps_requested`` (``config.total_timesteps``), ``rollout_steps``
    (:attr:`~train.config.TrainConfig.rollout_steps`), ``timesteps_this_run``, ``wall_time_s`` (the
    training of this run, held-out evaluations excluded), ``steps_per_s`` (this run's steps over
    it), ``rollout_steps_per_s`` (env steps + policy inference only), ``update_time_s``,
    ``eval_time_s`` (all held-out evaluations), ``run_time_s`` (the whole call), ``episodes``
    (training episodes finished in this run), ``mean_return_last`` / ``mean_length_last`` (raw
    return and length of this run's last :data:`LAST_EPISODES` of them, from the Monitor),
    ``last_losses`` (the last update's ``train/`` statistics), ``eval`` (``seeds``, the held-out
    reset seeds, ``training_seeds``, the training copies' first reset seeds, and ``final``, the
    final model's ``eval.csv`` row), ``config`` (as ``config.json``), ``policy`` (the training
    metadata) and ``versions``.

    Args:
        config: the run.
        progress_bar: draw a tqdm bar of the steps (the command line does when stderr is a terminal).
        progress_stream: where the bar goes (default ``sys.stderr``).
        on_eval: called with each ``eval.csv`` row as it is written (the sweep reports them to Tune).
        command: the command line ``run_info.json`` records (default ``sys.argv``).

    Returns:
        The trained model (its env is the training VecNormalize).
    """
    run_started = time.perf_counter()
    torch.set_num_threads(1)  # faster for these small MLPs on this project's 2-core machines
    algorithm = ALGORITHMS[config.algo]
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    resuming = config.resume is not None
    venv = make_vec_env(config, out / "monitor", append_monitor=resuming)
    if resuming:
        model = algorithm.load(config.resume, venv, config.seed)
        buffer = replay_buffer_path_for(config.resume)
        if algorithm.replay_buffer and buffer.exists():
            model.load_replay_buffer(buffer)
        config = resumed_config(config, model, venv)
        for name in ("progress.csv", CONFIG_NAME, RUN_INFO_NAME):  # SB3's CSV logger would overwrite
            _keep_previous(out / name, model.num_timesteps)
    else:
        model = algorithm.build(config, venv)
    info = run_info(command if command is not None else sys.argv)
    write_json(out / CONFIG_NAME, asdict(config))
    write_json(out / RUN_INFO_NAME, info)
    metadata = training_metadata(config, venv)
    setattr(model, TRAINING_METADATA_ATTRIBUTE, metadata)  # saved in the zip, checkpoints included
    start_steps = int(model.num_timesteps)
    model.set_logger(make_logger(out, config.verbose))
    timing, evaluation = TimingCallback(), HeldOutEvaluation(config, out, on_eval)
    callbacks: list[BaseCallback] = [evaluation]  # before the timing: rollouts are timed without it
    if config.checkpoint_every:
        callbacks.append(
            Checkpoints(config.checkpoint_every, out / "checkpoints", config.algo, algorithm.replay_buffer)
        )
    callbacks.append(timing)
    planned = planned_timesteps(config.total_timesteps, start_steps, config.rollout_steps)
    if progress_bar and planned:
        callbacks.append(StderrProgressBar(planned, progress_stream, desc=config.algo.upper()))
    started = time.perf_counter()
    try:
        if planned:
            learning = config.total_timesteps - start_steps
            model.learn(
                total_timesteps=learning, callback=CallbackList(callbacks), reset_num_timesteps=not resuming
            )
        learn_s, periodic_eval_s = time.perf_counter() - started, evaluation.seconds
        final = evaluation.last_row()
        if final is None or final["timesteps"] != model.num_timesteps:
            evaluation.init_callback(model)  # also when learn did not run
            final = evaluation.evaluate()
    finally:
        evaluation.close()
    last_losses = {k: float(v) for k, v in model.logger.name_to_value.items() if k.startswith("train/")}
    model.logger.record("time/total_timesteps", model.num_timesteps)
    model.logger.dump(model.num_timesteps)  # the last update's losses and the final evaluation
    model.logger.close()
    model.save(out / MODEL_NAME)
    write_metadata(out / MODEL_NAME, metadata)
    venv.save(str(out / VECNORMALIZE_NAME))
    if algorithm.replay_buffer:
        model.save_replay_buffer(out / REPLAY_BUFFER_NAME)
    returns, lengths = episode_stats(venv)
    steps_this_run = int(model.num_timesteps) - start_steps
    train_s, rollout_s = learn_s - periodic_eval_s, timing.rollout_s
    summary = {
        "algo": config.algo,
        "env_id": config.env_id,
        "backend": config.backend,
        "timesteps": int(model.num_timesteps),
        "timesteps_requested": int(config.total_timesteps),
        "rollout_steps": config.rollout_steps,
        "timesteps_this_run": steps_this_run,
        "wall_time_s": train_s,
        "steps_per_s": steps_this_run / train_s if train_s > 0 else None,
        "rollout_steps_per_s": timing.rollout_steps / rollout_s if rollout_s > 0 else None,
        "update_time_s": train_s - rollout_s,
        "eval_time_s": evaluation.seconds,
        "run_time_s": time.perf_counter() - run_started,
        "episodes": len(returns),
        "mean_return_last": float(np.mean(returns[-LAST_EPISODES:])) if returns else None,
        "mean_length_last": float(np.mean(lengths[-LAST_EPISODES:])) if lengths else None,
        "last_episodes": min(len(returns), LAST_EPISODES),
        "last_losses": last_losses,
        "eval": {
            "seeds": evaluation.seeds,
            "training_seeds": training_seeds(config.seed, config.n_envs),
            "final": final,
        },
        "config": asdict(config),
        "policy": metadata,
        "versions": info["versions"],
    }
    write_json(out / SUMMARY_NAME, summary)
    return model
