"""Evaluation curves on held-out seeds: ``eval.csv`` and ``eval.png`` of a training run.

Every ``eval_every`` environment steps (and once more for the final model) :class:`HeldOutEvaluation`
runs ``eval_episodes`` deterministic episodes on an environment of its own, whose resets use seeds
that no training copy uses: episode ``k`` resets with ``(seed + 10**6 + k) mod 2**32``
(:func:`eval_seeds`), while training copy ``i`` first resets with ``seed + i`` (``n_envs`` is far
below 10**6) and then continues its own random stream. The same seeds serve every evaluation, so
the points of a curve differ only by the policy. Observations are normalised with the training
VecNormalize's current statistics when it normalises them.

``eval.csv`` gets one row per evaluation (:data:`EVAL_COLUMNS`): ``timesteps``, ``mean_return`` /
``std_return`` (population std over the episodes), ``mean_length`` (decisions), ``fall_fraction``
(the episodes that ended by termination, a fall, rather than by the time limit) and ``time_s`` (the
evaluation's wall time); ``eval.png`` (redrawn after each row from the whole file, so a resumed run
continues the curve) plots the mean return with a band of one std, and the fall fraction, against
the environment steps.
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium
import numpy as np

from rfmpc.cli_args import MAX_SEED
from train.callbacks import Periodic
from train.config import TrainConfig
from train.environments import build_env

EVAL_SEED_OFFSET = 10**6
"""Held-out episode ``k`` resets with ``seed + EVAL_SEED_OFFSET + k`` (mod 2**32)."""
EVAL_COLUMNS = ("timesteps", "mean_return", "std_return", "mean_length", "fall_fraction", "time_s")


def eval_seeds(seed: int, episodes: int) -> list[int]:
    """The reset seeds of the held-out episodes of a run seeded ``seed``."""
    return [(seed + EVAL_SEED_OFFSET + k) % (MAX_SEED + 1) for k in range(episodes)]


def training_seeds(seed: int, n_envs: int) -> list[int]:
    """The seeds the training copies first reset with."""
    return [seed + rank for rank in range(n_envs)]


class Episode(NamedTuple):
    """One finished episode: raw return, length in decisions, and whether it ended by a fall."""

    total: float
    length: int
    fell: bool


def run_episodes(
    env: gymnasium.Env, act: Callable[[np.ndarray], np.ndarray], seeds: list[int]
) -> list[Episode]:
    """One episode per reset seed, acting with ``act(obs) -> action`` until termination or truncation."""
    episodes = []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        total, steps, terminated, truncated = 0.0, 0, False, False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total, steps = total + float(reward), steps + 1
        episodes.append(Episode(total, steps, bool(terminated)))
    return episodes


def model_actor(model, venv=None) -> Callable[[np.ndarray], np.ndarray]:
    """``obs -> action``: the model's deterministic action, on observations normalised as ``venv``
    (a VecNormalize, or None) normalises them."""

    def act(obs: np.ndarray) -> np.ndarray:
        normalized = venv.normalize_obs(obs) if venv is not None else obs
        return model.predict(normalized, deterministic=True)[0]

    return act


def summarise(timesteps: int, episodes: list[Episode], seconds: float) -> dict[str, Any]:
    """The ``eval.csv`` row of one evaluation."""
    returns = np.array([e.total for e in episodes])
    return {
        "timesteps": int(timesteps),
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std()),
        "mean_length": float(np.mean([e.length for e in episodes])),
        "fall_fraction": float(np.mean([e.fell for e in episodes])),
        "time_s": float(seconds),
    }


def read_rows(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of an ``eval.csv`` (empty if there is none yet), ``timesteps`` as an int."""
    if not Path(path).exists():
        return []
    with open(path, newline="") as f:
        rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
    return [row | {"timesteps": int(row["timesteps"])} for row in rows]


def append_row(path: str | os.PathLike, row: dict[str, Any]) -> None:
    """Append ``row`` to ``eval.csv`` (with the header when the file is new)."""
    new = not Path(path).exists()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=EVAL_COLUMNS)
        if new:
            writer.writeheader()
        writer.writerow(row)


def plot_curve(rows: list[dict[str, Any]], path: str | os.PathLike, title: str) -> None:
    """``eval.png``: mean return +- std and fall fraction against environment steps (matplotlib's
    Agg canvas, no pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    steps = np.array([r["timesteps"] for r in rows])
    mean = np.array([r["mean_return"] for r in rows])
    std = np.array([r["std_return"] for r in rows])
    figure = Figure(figsize=(7.0, 5.5), layout="constrained")
    FigureCanvasAgg(figure)
    top, bottom = figure.subplots(2, 1, sharex=True)
    top.fill_between(steps, mean - std, mean + std, alpha=0.25, label="+- 1 std over episodes")
    top.plot(steps, mean, "o-", label="mean return")
    top.set_ylabel("return")
    top.legend(loc="best")
    top.set_title(title, fontsize=10)
    bottom.plot(steps, [r["fall_fraction"] for r in rows], "o-", color="tab:red", label="fall fraction")
    bottom.set_ylim(-0.05, 1.05)
    bottom.set_ylabel("episodes that fell")
    bottom.set_xlabel("environment steps")
    bottom.legend(loc="best")
    figure.savefig(path, dpi=100)


class HeldOutEvaluation(Periodic):
    """Evaluate the policy on the held-out seeds every ``config.eval_every`` steps, between updates
    (:class:`train.callbacks.Periodic`), appending to ``eval.csv`` and redrawing ``eval.png`` in
    ``out_dir``; its row records the steps trained by then.

    Args:
        config: the run (env, seed, ``eval_every``, ``eval_episodes``).
        out_dir: where ``eval.csv`` and ``eval.png`` go.
        on_eval: called with each row (e.g. a Ray Tune report), or None.
    """

    def __init__(
        self,
        config: TrainConfig,
        out_dir: str | os.PathLike,
        on_eval: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        super().__init__(config.eval_every)
        self.config, self.on_eval = config, on_eval
        self.csv_path, self.png_path = Path(out_dir) / "eval.csv", Path(out_dir) / "eval.png"
        self.seeds = eval_seeds(config.seed, config.eval_episodes)
        self.seconds = 0.0
        self._env: gymnasium.Env | None = None

    def run(self, steps: int) -> None:
        self.evaluate()

    def evaluate(self) -> dict[str, Any]:
        """Run the held-out episodes now; record, plot and return the row."""
        started = time.perf_counter()
        if self._env is None:
            c = self.config
            self._env = build_env(c.env_id, c.backend, c.conditions, **c.env_kwargs)
        act = model_actor(self.model, self.model.get_vec_normalize_env())
        episodes = run_episodes(self._env, act, self.seeds)
        row = summarise(self.model.num_timesteps, episodes, time.perf_counter() - started)
        self.seconds += row["time_s"]
        append_row(self.csv_path, row)
        plot_curve(read_rows(self.csv_path), self.png_path, self._title())
        for key in ("mean_return", "std_return", "mean_length", "fall_fraction"):
            self.logger.record(f"eval/{key}", row[key])
        if self.on_eval is not None:
            self.on_eval(row)
        return row

    def last_row(self) -> dict[str, Any] | None:
        """The latest row of ``eval.csv``, or None."""
        rows = read_rows(self.csv_path)
        return rows[-1] if rows else None

    def close(self) -> None:
        """Close the evaluation environment."""
        if self._env is not None:
            self._env.close()
            self._env = None

    def _title(self) -> str:
        c = self.config
        return (
            f"{c.algo.upper()} on {c.env_id} ({c.backend}), seed {c.seed}\n"
            f"{c.eval_episodes} deterministic held-out episodes, reset seeds "
            f"{self.seeds[0]}..{self.seeds[-1]}"
        )
