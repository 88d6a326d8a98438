"""Event-based gait FSM (paper Sec. IV-A, IV-F): touchdown from the knee momentum observer.

Lift-off stays on the time-based schedule. Touchdown is an event: a swing leg past
``earliest_progress`` of its scheduled swing lands as soon as the observer's residual exceeds the
threshold (early contact); a leg whose scheduled swing has ended keeps swinging, its foot target
``late_depth_m`` below the foothold, until the observer sees the ground or ``late_timeout_s`` has
passed, when the schedule takes over again (the time-based fallback). Implements the
:class:`rfmpc.locomotion.ContactPlan` protocol; call :meth:`observe` every servo step.
"""

from __future__ import annotations

import math

import numpy as np

from rfmpc.contact import KneeMomentumObserver
from rfmpc.errors import ConfigError
from rfmpc.gait import GaitSchedule


def _read_only(stance: list[bool]) -> np.ndarray:
    array = np.array(stance)
    array.flags.writeable = False
    return array


class EventBasedGait:
    """A :class:`GaitSchedule` whose touchdowns are detected, not assumed.

    Args:
        schedule: the time-based gait (lift-off times, predicted contacts over the horizon).
        observer: the knee momentum observer (eq. 52), updated by :meth:`observe`.
        threshold_Nm: residual magnitude that declares contact [N m].
        earliest_progress: fraction of the scheduled swing before which contact is not accepted.
        late_timeout_s: longest wait for a late touchdown before the schedule decides [s].
        late_depth_m: how far below the foothold a late foot is sent [m].
    """

    def __init__(
        self,
        schedule: GaitSchedule,
        observer: KneeMomentumObserver,
        threshold_Nm: float = 0.1,
        earliest_progress: float = 0.6,
        late_timeout_s: float = 0.03,
        late_depth_m: float = 0.01,
    ) -> None:
        if not (threshold_Nm > 0.0 and 0.0 <= earliest_progress <= 1.0 and late_timeout_s >= 0.0):
            raise ConfigError(
                f"EventBasedGait needs threshold > 0, progress in [0, 1], timeout >= 0; got {threshold_Nm}, "
                f"{earliest_progress}, {late_timeout_s}"
            )
        self.schedule = schedule
        self.observer = observer
        self.threshold_Nm = float(threshold_Nm)
        self.earliest_progress = float(earliest_progress)
        self.late_timeout_s = float(late_timeout_s)
        self.late_depth_m = float(late_depth_m)
        # per-leg state as Python lists: observe() runs every servo step, leg by leg
        self._stance = [True] * 4
        self._stance_array = _read_only(self._stance)
        self._scheduled_before = [True] * 4
        self._late_since = [math.nan] * 4
        # the schedule's stance and swing progress at the latest queried time, as lists: a servo
        # step asks for them several times (observe, swing_progress, late_legs)
        self._query: tuple[float | None, GaitSchedule | None] = (None, None)
        self._query_stance: list[bool] = []
        self._query_progress: list[float] | None = None
        self.touchdown_times: list[tuple[int, float, str]] = []
        """(leg, time, "early" | "on_time" | "late" | "timeout") of every touchdown, for evaluation."""

    @property
    def stance_duration_s(self) -> float:
        """T_st of the underlying gait [s]."""
        return self.schedule.stance_duration_s

    @property
    def swing_duration_s(self) -> float:
        """T_sw of the underlying gait [s]."""
        return self.schedule.swing_duration_s

    def _scheduled(self, t_s: float) -> list[bool]:
        """The schedule's (4,) stance at the time ``t_s`` [s], memoised for the latest time and schedule."""
        if t_s != self._query[0] or self.schedule is not self._query[1]:
            self._query_stance = self.schedule.in_stance(t_s).tolist()
            self._query, self._query_progress = (t_s, self.schedule), None
        return self._query_stance

    def _scheduled_progress(self, t_s: float) -> list[float]:
        """The schedule's (4,) swing progress at the time ``t_s`` [s], memoised as :meth:`_scheduled`."""
        self._scheduled(t_s)
        if self._query_progress is None:
            self._query_progress = self.schedule.swing_progress(t_s).tolist()
        return self._query_progress

    def observe(self, t_s: float, dq_knee: np.ndarray, tau_knee: np.ndarray) -> np.ndarray:
        """Advance the observer and the per-leg states with the knee rates and torques (4,); (4,)
        stance (as :meth:`in_stance`)."""
        threshold = self.threshold_Nm
        detected = [abs(r) > threshold for r in self.observer.update(dq_knee, tau_knee).tolist()]
        scheduled, before = self._scheduled(t_s), self._stance.copy()
        for leg in range(4):
            if self._stance[leg]:
                if self._scheduled_before[leg] and not scheduled[leg]:  # scheduled lift-off
                    self._stance[leg] = False
            elif scheduled[leg]:  # the scheduled swing is over: on time or late
                if math.isnan(self._late_since[leg]):
                    self._late_since[leg] = t_s
                waited = t_s - self._late_since[leg]
                if detected[leg] or waited >= self.late_timeout_s:
                    kind = ("on_time" if waited <= 1e-9 else "late") if detected[leg] else "timeout"
                    self._land(leg, t_s, kind)
            elif detected[leg] and self._scheduled_progress(t_s)[leg] >= self.earliest_progress:
                self._land(leg, t_s, "early")
        self._scheduled_before = scheduled
        if self._stance != before:
            self._stance_array = _read_only(self._stance)
        return self._stance_array

    def _land(self, leg: int, t_s: float, kind: str) -> None:
        self._stance[leg] = True
        self._late_since[leg] = math.nan
        self.touchdown_times.append((leg, t_s, kind))

    def in_stance(self, t_s: float) -> np.ndarray:
        """(4,) the legs in stance now (as of the last :meth:`observe`); read-only, the same array
        until a leg lifts off or lands."""
        return self._stance_array

    def swing_progress(self, t_s: float) -> np.ndarray:
        """(4,) scheduled swing progress on swing legs, 1 on late legs, 0 on stance legs."""
        if not isinstance(t_s, float):
            progress = np.where(self.schedule.in_stance(t_s), 1.0, self.schedule.swing_progress(t_s))
            return np.where(self._stance, 0.0, progress)
        scheduled = self._scheduled(t_s)
        if all(self._stance):
            return np.zeros(4)
        progress = self._scheduled_progress(t_s)
        return np.array(
            [
                0.0 if stance else 1.0 if late else s
                for stance, late, s in zip(self._stance, scheduled, progress)
            ]
        )

    def late_legs(self, t_s: float) -> np.ndarray:
        """(4,) bool swing legs whose scheduled swing has ended (their target goes below ground)."""
        if not isinstance(t_s, float):
            return ~np.array(self._stance) & self.schedule.in_stance(t_s)
        return np.array([not stance and late for stance, late in zip(self._stance, self._scheduled(t_s))])

    def contact_schedule(self, t_s: float, n_steps: int, dt_s: float) -> np.ndarray:
        """(n_steps, 4): the current event state now, the schedule afterwards."""
        schedule = self.schedule.contact_schedule(t_s, n_steps, dt_s)
        schedule[0] = self._stance
        return schedule
