"""SB3 callbacks of a training run: periodic work between updates (checkpoints, held-out
evaluations), rollout timing, and the progress bar.

:class:`Periodic` work falls due when the steps reach the next multiple of its period and runs at
the start of the next rollout or at the end of training, i.e. between two updates: PPO after its
whole rollout of ``n_steps x n_envs`` steps and the update on it, SAC after its ``train_freq``
steps, their transitions stored and the gradient steps on them taken. A checkpoint at N steps thus
holds the model after N steps and, for SAC, a replay buffer with all N transitions (SB3's own
``CheckpointCallback`` saves inside the step, before the N-th transition is stored).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback

from policies.export import checkpoint_companion_path, vecnormalize_path_for

REPLAY_BUFFER_NAME = "replay_buffer.pkl"


def replay_buffer_path_for(model_path: str | os.PathLike) -> Path:
    """The replay buffer saved with a model: ``replay_buffer.pkl`` beside ``model.zip``, or
    ``<algo>_replay_buffer_<N>_steps.pkl`` beside a checkpoint (may not exist)."""
    return checkpoint_companion_path(model_path, "replay_buffer", REPLAY_BUFFER_NAME)


class Periodic(BaseCallback):
    """Calls :meth:`run` every ``every`` environment steps, between updates (see the module
    docstring); ``every = 0`` never."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = int(every)
        self._next: int | None = None

    def run(self, steps: int) -> None:
        """The periodic work, at ``steps`` environment steps trained."""
        raise NotImplementedError

    def _on_training_start(self) -> None:
        steps = self.model.num_timesteps
        self._next = (steps // self.every + 1) * self.every if self.every else None

    def _on_rollout_start(self) -> None:
        self._run_if_due()

    def _on_training_end(self) -> None:
        self._run_if_due()

    def _on_step(self) -> bool:
        return True

    def _run_if_due(self) -> None:
        steps = self.model.num_timesteps
        if self._next is not None and steps >= self._next:
            self.run(steps)
            self._next = (steps // self.every + 1) * self.every


class Checkpoints(Periodic):
    """``<prefix>_<N>_steps.zip`` in ``folder`` every ``every`` steps, with the VecNormalize
    statistics (``<prefix>_vecnormalize_<N>_steps.pkl``) and, with ``replay_buffer``, the replay
    buffer (``<prefix>_replay_buffer_<N>_steps.pkl``): SB3's ``CheckpointCallback`` names."""

    def __init__(self, every: int, folder: str | os.PathLike, prefix: str, replay_buffer: bool) -> None:
        super().__init__(every)
        self.folder, self.prefix, self.replay_buffer = Path(folder), prefix, replay_buffer

    def run(self, steps: int) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"{self.prefix}_{steps}_steps.zip"
        self.model.save(path)
        self.model.get_vec_normalize_env().save(str(vecnormalize_path_for(path)))
        if self.replay_buffer:
            self.model.save_replay_buffer(replay_buffer_path_for(path))


class TimingCallback(BaseCallback):
    """Wall time [s] spent collecting rollouts (env steps, policy inference, and what the callbacks
    after it in the list do at the rollout's start and per step) and the steps collected."""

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
        total: the steps this ``learn`` call will train (:func:`train.run.planned_timesteps`).
        stream: where to draw it (default ``sys.stderr``).
        desc: the bar's label (the algorithm, e.g. "PPO").
    """

    def __init__(self, total: int, stream=None, desc: str = "") -> None:
        super().__init__()
        self.total, self.stream, self.desc = int(total), stream, desc
        self._bar = None

    def _on_training_start(self) -> None:
        try:
            from tqdm import tqdm
        except ImportError:  # tqdm comes with the sim extras; without it, no bar
            return
        stream = self.stream if self.stream is not None else sys.stderr
        self._bar = tqdm(total=self.total, file=stream, unit="step", desc=self.desc, dynamic_ncols=True)

    def _on_step(self) -> bool:
        if self._bar is not None:
            self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
