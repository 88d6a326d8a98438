"""Training on a benchmark's distribution: an environment whose every episode draws new conditions
from a task of :mod:`train.benchmark` (command, friction, mass scale, pushes, stage height).

A :class:`gymnasium.Wrapper` of the benchmark's own environment (``Panther/Trot-v0`` or
``Panther/Backflip-v0``), rebuilt at every reset because the mass scale and the pushes are
arguments of ``gymnasium.make``. Its spaces, ``spec`` and ``unwrapped`` are the wrapped
environment's, so a policy trained on it records and is checked against that environment's id and
action parameterisation, and ``train.benchmark`` evaluates it as is.

Seeds: reset with seed s draws episode k's conditions from ``default_rng([s, k])`` (k counting the
episodes since that seeded reset) and resets the wrapped environment with ``s * 1000 + k``, the
rule of ``train.benchmark``; training seeds must therefore differ from the benchmark seeds
(10000 for the published figures, and 10000 + 10**6 for the best-preset calibration) to keep the
evaluation held out.
"""

from __future__ import annotations

import math

import gymnasium

from train.benchmark import BENCHMARKS, draw_conditions, episode_seed, make_env

HELD_OUT_SEEDS = (10_000, 1_010_000)
"""Benchmark seeds of the published evaluation and its calibration, refused for training."""


class BenchmarkTrainingEnv(gymnasium.Wrapper):
    """Episodes of benchmark ``task`` on drawn conditions, for training.

    Args:
        task: a key of :data:`train.benchmark.BENCHMARKS`.
        backend: "srb" or "pybullet".
        action: the action parameterisation (velocity tasks; None: the environment's default).
        seed: the seed of the draws until a seeded reset sets another.

    Raises:
        ValueError: an unknown task, or a held-out seed.
    """

    def __init__(self, task: str, backend: str = "srb", action: str | None = None, seed: int = 0) -> None:
        if task not in BENCHMARKS:
            raise ValueError(f"task must be one of {sorted(BENCHMARKS)}, got {task!r}")
        self.task, self.backend, self.action_name = task, backend, action
        self._benchmark = BENCHMARKS[task]
        self._seed, self._episode = self._checked(seed), 0
        self.conditions = draw_conditions(self._benchmark, self._benchmark.ranges, self._seed, 0)
        """The conditions of the current episode."""
        env, self._options = self._make(self.conditions)
        super().__init__(env)

    def _checked(self, seed: int) -> int:
        if seed in HELD_OUT_SEEDS:
            raise ValueError(f"seed {seed} is a held-out benchmark seed {HELD_OUT_SEEDS}: train on others")
        return int(seed)

    def _make(self, conditions: dict):
        steps = math.ceil(self._benchmark.seconds / 0.04 - 1e-9)
        return make_env(
            self.task, conditions, self.backend, self.action_name if self._velocity else None,
            max_episode_steps=steps,
        )  # fmt: skip

    @property
    def _velocity(self) -> bool:
        return self._benchmark.env_id != "Panther/Backflip-v0"

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Draw the next episode's conditions, rebuild the environment on them and reset it
        (``options`` are refused: the conditions come from the draw)."""
        if options:
            raise ValueError(
                f"a benchmark training env draws its conditions; options {options!r} are refused"
            )
        if seed is not None:
            self._seed, self._episode = self._checked(seed), 0
        self.conditions = draw_conditions(self._benchmark, self._benchmark.ranges, self._seed, self._episode)
        self.env.close()
        self.env, self._options = self._make(self.conditions)
        reset_seed = episode_seed(self._seed, self._episode)
        self._episode += 1
        return self.env.reset(seed=reset_seed, options=self._options or None)
