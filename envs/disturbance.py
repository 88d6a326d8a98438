"""Disturbances for robustness evaluation: timed pushes on the body."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from rfmpc.errors import ConfigError
from rfmpc.srb import ExternalWrench


@dataclass(frozen=True)
class Push:
    """A constant force on the body's centre of mass during [start_s, start_s + duration_s).

    Attributes:
        force_world: (3,) force in {S} [N] (for example (0, 20, 0) for a 20 N lateral push).
        start_s: episode time the push begins [s].
        duration_s: how long it lasts [s].
    """

    force_world: tuple[float, float, float]
    start_s: float
    duration_s: float
    _wrench: ExternalWrench = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        force = np.asarray(self.force_world, dtype=float)
        if force.shape != (3,) or not np.isfinite(force).all():
            raise ConfigError(f"Push force must be three finite numbers [N], got {self.force_world!r}")
        if not (np.isfinite(self.start_s) and self.start_s >= 0.0 and self.duration_s > 0.0):
            raise ConfigError(
                f"Push needs start_s >= 0 and duration_s > 0, got {self.start_s}, {self.duration_s}"
            )
        object.__setattr__(self, "_wrench", ExternalWrench(force, np.zeros(3)))

    def wrench_at(self, t_s: float) -> ExternalWrench | None:
        """The push as a wrench at the CoM at ``t_s`` [s] (one object for the whole push), or None
        outside it: a :data:`envs.loops.Disturbance`."""
        start = self.start_s - 1e-9
        return self._wrench if start <= t_s < start + self.duration_s else None


@dataclass(frozen=True)
class PushSequence:
    """Several pushes in one episode, none overlapping another (each a :class:`Push`)."""

    pushes: tuple[Push, ...]

    def __post_init__(self) -> None:
        if not all(isinstance(push, Push) for push in self.pushes):
            raise ConfigError(f"PushSequence takes Push objects, got {self.pushes!r}")
        pushes = tuple(sorted(self.pushes, key=lambda push: push.start_s))
        for first, second in itertools.pairwise(pushes):
            if second.start_s < first.start_s + first.duration_s:
                raise ConfigError(f"pushes overlap: {first} and {second}")
        object.__setattr__(self, "pushes", pushes)

    def wrench_at(self, t_s: float) -> ExternalWrench | None:
        """The push acting at ``t_s`` [s], or None (a :data:`envs.loops.Disturbance`)."""
        for push in self.pushes:
            wrench = push.wrench_at(t_s)
            if wrench is not None:
                return wrench
        return None
