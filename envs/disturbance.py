"""Disturbances for robustness evaluation: a timed push on the body."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfmpc.errors import ConfigError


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

    def __post_init__(self) -> None:
        force = np.asarray(self.force_world, dtype=float)
        if force.shape != (3,) or not np.isfinite(force).all():
            raise ConfigError(f"Push force must be three finite numbers [N], got {self.force_world!r}")
        if not (np.isfinite(self.start_s) and self.start_s >= 0.0 and self.duration_s > 0.0):
            raise ConfigError(
                f"Push needs start_s >= 0 and duration_s > 0, got {self.start_s}, {self.duration_s}"
            )

    def active(self, t_s):
        """Whether the push acts at ``t_s`` (a float, or an array of times: a bool array)."""
        t = np.asarray(t_s, dtype=float)
        return (self.start_s - 1e-9 <= t) & (t < self.start_s + self.duration_s - 1e-9)

    def force_at(self, t_s: float) -> np.ndarray | None:
        """(3,) force [N] acting at ``t_s``, or None outside the push."""
        return np.asarray(self.force_world, dtype=float) if self.active(t_s) else None
