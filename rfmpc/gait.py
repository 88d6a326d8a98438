"""Time-based gait finite-state machine (paper Sec. IV-A, Fig. 9).

Every leg alternates between stance (dwell time T_st) and swing (dwell time T_sw); the gait period is
T = T_st + T_sw. The legs differ only by a phase offset. The semantics follow the authors' MATLAB
code (``YanranDing/RF-MPC``, ``fcns/fcn_FSM.m``; see docs/theory.md):

- All legs are in stance at the gait start time ``t0``.
- Leg i's periodic cycle starts at ``c_i = t0 + offsets[i] * T``. Before ``c_i`` the leg simply stays in
  stance, so its first stance is lengthened to ``[t0, c_i + T_st)``.
- From ``c_i`` on, with ``tau = (t - c_i) mod T``: stance for ``tau`` in ``[0, T_st)``, swing for ``tau``
  in ``[T_st, T)``. Intervals are closed on the left: at lift-off the leg is already in swing, at
  touchdown it is already in stance. Times before ``t0`` count as (pre-start) stance.
- Floating point: a time within ``TIME_EPS_S`` *before* a switching instant is treated as being at the
  instant, so e.g. ``t = 3 * 0.45`` (``1.3500000000000001``) and ``0.45 + 0.45 + 0.45``
  (``1.35``) both map to the beginning of a stance, whichever way the rounding went.

Leg order everywhere is FL, FR, HL, HR (indices 0..3). Times are in seconds.

A schedule built while the compiled kernels are in force (:mod:`rfmpc.jit`, the default) answers
the contact state at a 1-D array of times (the contact schedule over the MPC horizon, the stance of
a held interval's physics steps) with one compiled call, :func:`_stance_grid`; its numpy code is the
oracle and answers every other query.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from rfmpc import jit
from rfmpc.errors import ConfigError
from rfmpc.robot import LEG_NAMES, N_LEGS

TIME_EPS_S = 1e-9
"""Tolerance [s]: a time this close before a switching instant counts as at the instant."""


@dataclass(frozen=True)
class GaitParams:
    """Timing of a periodic gait.

    Attributes:
        name: a label for logs and presets.
        stance_s: stance duration T_st [s]; positive and finite (ignored, but non-negative and finite,
            when ``always_stance``).
        swing_s: swing duration T_sw [s]; same rules as ``stance_s``.
        offsets: (4,) per-leg phase offset, a fraction of the period in [0, 1), order FL, FR, HL, HR.
            Leg i's first lift-off is at ``t0 + offsets[i] * period_s + stance_s``.
        always_stance: the stand/pose gait: every leg is in stance forever.
    """

    name: str
    stance_s: float
    swing_s: float
    offsets: tuple[float, float, float, float]
    always_stance: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"GaitParams.name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.always_stance, (bool, np.bool_)):
            raise ConfigError(f"GaitParams.always_stance must be a bool, got {self.always_stance!r}")
        for field_name in ("stance_s", "swing_s"):
            value = getattr(self, field_name)
            try:
                value_f = float(value)
            except (TypeError, ValueError):
                raise ConfigError(f"GaitParams.{field_name} must be a number, got {value!r}") from None
            if not math.isfinite(value_f):
                raise ConfigError(f"GaitParams.{field_name} must be finite, got {value!r}")
            if self.always_stance:
                if value_f < 0.0:
                    raise ConfigError(f"GaitParams.{field_name} must be non-negative, got {value!r}")
            elif value_f <= 0.0:
                raise ConfigError(f"GaitParams.{field_name} must be positive, got {value!r}")
            object.__setattr__(self, field_name, value_f)
        try:
            offsets = tuple(float(o) for o in self.offsets)
        except (TypeError, ValueError):
            raise ConfigError(f"GaitParams.offsets must be {N_LEGS} numbers, got {self.offsets!r}") from None
        if len(offsets) != N_LEGS:
            raise ConfigError(f"GaitParams.offsets must have {N_LEGS} entries, got {self.offsets!r}")
        for leg, offset in zip(LEG_NAMES, offsets):
            if not math.isfinite(offset) or not 0.0 <= offset < 1.0:
                raise ConfigError(
                    f"GaitParams.offsets[{leg}] must be finite and in [0, 1), got {offset!r} "
                    f"(offsets={self.offsets!r})"
                )
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "always_stance", bool(self.always_stance))

    @property
    def period_s(self) -> float:
        """Gait period T = T_st + T_sw [s]."""
        return self.stance_s + self.swing_s

    @property
    def duty_factor(self) -> float:
        """Fraction of the period a leg spends in stance, T_st / T (1.0 for ``always_stance``)."""
        if self.always_stance:
            return 1.0
        return self.stance_s / self.period_s


def _offsets_from_starts(
    starts_s: tuple[float, float, float, float], period_s: float
) -> tuple[float, float, float, float]:
    """Convert per-leg cycle start delays [s] (the code's timer starts Ta - t) to period fractions."""
    a, b, c, d = (s / period_s for s in starts_s)
    return (a, b, c, d)


# Preset timings. [C] = authors' code, fcns/get_params.m (durations) and fcns/fcn_FSM.m (timer starts /
# offsets); [T2] = paper Table II. Tabulated in docs/parameters.md.

STAND = GaitParams("stand", stance_s=0.0, swing_s=0.0, offsets=(0.0, 0.0, 0.0, 0.0), always_stance=True)
"""Pose/balance: all four feet in stance forever ([C] gait -1; [T2] Sim/Exp Pose, T_st = N/A)."""

WALKING_TROT = GaitParams("walking_trot", stance_s=0.3, swing_s=0.15, offsets=(0.0, 0.5, 0.5, 0.0))
"""Walking trot, diagonal pairs {FL, HR} / {FR, HL} ([C] gait 0; [T2] Sim/Exp TrotWalk 0.3 / 0.15)."""

RUNNING_TROT = GaitParams("running_trot", stance_s=0.12, swing_s=0.2, offsets=(0.0, 0.5, 0.5, 0.0))
"""Running trot with 40 ms flight phases ([C] gait 4, 0.12 / 0.2; [T2] Exp TrotRun)."""

BOUND = GaitParams("bound", stance_s=0.1, swing_s=0.18, offsets=(0.0, 0.0, 0.5, 0.5))
"""Bound: front stance, flight, hind stance, flight; flights of (T_sw - T_st) / 2 = 40 ms.

[C] gait 1 uses 0.1 / 0.18 ([T2] lists 0.1 / 0.16 in simulation and 0.1 / 0.2 in the experiment).
"""

PACE = GaitParams("pace", stance_s=0.12, swing_s=0.12, offsets=(0.0, 0.5, 0.0, 0.5))
"""Pace, lateral pairs {FL, HL} / {FR, HR} ([C] gait 2, 0.12 / 0.12)."""

_GALLOP_STANCE_S = 0.08
_GALLOP_SWING_S = 0.2
GALLOP = GaitParams(
    "gallop",
    stance_s=_GALLOP_STANCE_S,
    swing_s=_GALLOP_SWING_S,
    # [C] gait 3: timer starts Ta = t + [0, 0.05, 0.05 + T_st, 0.1 + T_st] s.
    offsets=_offsets_from_starts(
        (0.0, 0.05, 0.05 + _GALLOP_STANCE_S, 0.1 + _GALLOP_STANCE_S), _GALLOP_STANCE_S + _GALLOP_SWING_S
    ),
)
"""Gallop, footfall order FL, FR, HL, HR with a 20 ms flight ([C] gait 3, 0.08 / 0.2)."""

_CRAWL_STANCE_S = 0.3
_CRAWL_SWING_S = 0.1
CRAWL = GaitParams(
    "crawl",
    stance_s=_CRAWL_STANCE_S,
    swing_s=_CRAWL_SWING_S,
    # [C] gait 5: timer starts Ta = t + (i - 1) * T_sw, i = 1..4.
    offsets=_offsets_from_starts(
        (0.0, _CRAWL_SWING_S, 2.0 * _CRAWL_SWING_S, 3.0 * _CRAWL_SWING_S), _CRAWL_STANCE_S + _CRAWL_SWING_S
    ),
)
"""Crawl: one leg at a time swings, order FL, FR, HL, HR ([C] gait 5, 0.3 / 0.1)."""

GAIT_PRESETS: dict[str, GaitParams] = {
    g.name: g for g in (STAND, WALKING_TROT, RUNNING_TROT, BOUND, PACE, GALLOP, CRAWL)
}
"""The presets by name: stand, walking_trot, running_trot, bound, pace, gallop, crawl."""


def gait_preset(name: str) -> GaitParams:
    """Return the preset gait called ``name`` (a key of ``GAIT_PRESETS``); ConfigError if unknown."""
    try:
        return GAIT_PRESETS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown gait preset {name!r}; valid names: {', '.join(GAIT_PRESETS)}") from None


@jit.njit
def _stance_grid(times: np.ndarray, starts: np.ndarray, period: float, stance_s: float):
    """(n, 4) bool stance at the (n,) ``times`` [s] of legs whose cycles start at ``starts`` (4,) [s],
    the arithmetic of :meth:`GaitSchedule._dwell` and :meth:`GaitSchedule.in_stance`; and whether
    every time is finite (else the result is meaningless)."""
    stance = np.empty((times.size, 4), dtype=np.bool_)
    finite = True
    for k in range(times.size):
        t = times[k]
        finite = finite and math.isfinite(t)
        for leg in range(4):
            stance[k, leg] = max(t - starts[leg] + TIME_EPS_S, 0.0) % period < stance_s
    return stance, finite


def _check_finite_time(t: ArrayLike, what: str) -> np.ndarray:
    arr = np.asarray(t, dtype=float)
    if not np.isfinite(arr).all():
        raise ConfigError(f"{what} must be finite, got {t!r}")
    return arr


class GaitSchedule:
    """The gait FSM of one gait started at ``t0_s``: per-leg contact state and phase at any time.

    All query methods take an absolute time ``t`` [s]: a scalar gives (4,) arrays (order FL, FR, HL,
    HR); an array of shape S gives arrays of shape S + (4,). Results depend on ``t`` alone (the latest
    float time is memoised for the servo loop, which asks several times per step).

    Args:
        params: the gait timing.
        t0_s: gait start time [s]; every leg is in stance at ``t0_s``.
    """

    def __init__(self, params: GaitParams, t0_s: float = 0.0) -> None:
        if not isinstance(params, GaitParams):
            raise ConfigError(f"params must be a GaitParams, got {params!r}")
        self._params = params
        self._t0 = float(_check_finite_time(t0_s, "t0_s"))
        self._stance = params.stance_s
        self._swing = params.swing_s
        self._period = params.period_s
        self._starts = self._t0 + np.asarray(params.offsets, dtype=float) * self._period
        self._first_liftoff = self._starts + self._stance
        # Duration of the (lengthened) first stance [t0, c_i + T_st); > 0 unless always_stance.
        self._first_stance = self._first_liftoff - self._t0
        self._start_list = self._starts.tolist()
        self.timing_array = np.array([*self._start_list, self._period, self._stance, self._swing])
        """(7,) the cycle starts c_i (4), the period, stance and swing durations [s], as compiled
        kernels take the schedule (:mod:`rfmpc.servo_kernels`); read-only."""
        self.timing_array.flags.writeable = False
        self._last_time, self._last_dwell = math.nan, None  # the latest float-time _dwell_floats
        self._grid_key, self._grid = None, None  # the latest contact_schedule's k dt_s
        self._compiled = jit.compiled()

    @property
    def params(self) -> GaitParams:
        """The gait timing."""
        return self._params

    @property
    def t0_s(self) -> float:
        """Gait start time [s]."""
        return self._t0

    @property
    def stance_duration_s(self) -> float:
        """T_st of the gait [s] (what the foothold heuristic of eq. 50 needs)."""
        return self._params.stance_s

    @property
    def swing_duration_s(self) -> float:
        """T_sw of the gait [s] (0 for ``always_stance``)."""
        return 0.0 if self._params.always_stance else self._params.swing_s

    @property
    def startup_end_s(self) -> float:
        """Time [s] by which every leg has lifted off once: the end of the lengthened first stances.

        Before it some legs have no cycle phase yet (they wait in their first stance), so the gait
        cannot be retimed then (:meth:`retimed`). ``t0_s`` for ``always_stance``.
        """
        if self._params.always_stance:
            return self._t0
        return float(self._first_liftoff.max())

    @property
    def cycle_start_s(self) -> np.ndarray:
        """(4,) absolute time [s] at which each leg's periodic cycle starts, t0 + offsets * T."""
        return self._starts.copy()

    def _dwell(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (t[..., None], local, m), each broadcast to S + (4,).

        ``local = t - c_i + eps`` (time since the cycle start, shifted by the boundary tolerance) and
        ``m = local mod T`` for ``local >= 0``, 0 before the cycle start; the leg is in stance iff
        ``m < T_st``, and ``m - eps`` is the true time into the current cycle.
        """
        if isinstance(t, float):
            local, m = self._dwell_floats(t)
            return np.float64(t), np.array(local), np.array(m)
        tt = _check_finite_time(t, "t")[..., None]
        local = tt - self._starts
        local += TIME_EPS_S
        m = np.maximum(local, 0.0)
        np.mod(m, self._period, out=m)
        return tt, local, m

    def _dwell_floats(self, t: float) -> tuple[list[float], list[float]]:
        """``local`` and ``m`` of :meth:`_dwell` at one float time, as lists of four Python floats
        (the same arithmetic), memoised: the control loops ask several times at one time."""
        if t == self._last_time:
            return self._last_dwell
        if not math.isfinite(t):
            raise ConfigError(f"t must be finite, got {t!r}")
        period = self._period
        local = [t - start + TIME_EPS_S for start in self._start_list]
        m = [max(x, 0.0) % period for x in local]
        self._last_time, self._last_dwell = t, (local, m)
        return local, m

    def in_stance(self, t: ArrayLike) -> np.ndarray:
        """Contact state at time ``t`` [s]: (4,) bool (S + (4,) for an array t), True = stance."""
        if self._params.always_stance:
            return np.ones((*np.shape(_check_finite_time(t, "t")), N_LEGS), dtype=bool)
        if isinstance(t, float):
            stance = self._stance
            return np.array([x < stance for x in self._dwell_floats(t)[1]])
        if self._compiled and isinstance(t, np.ndarray) and t.ndim == 1 and t.dtype == np.float64:
            stance, finite = _stance_grid(t, self._starts, self._period, self._stance)
            if not finite:
                raise ConfigError(f"t must be finite, got {t!r}")
            return stance
        _, _, m = self._dwell(t)
        return m < self._stance

    def phase(self, t: ArrayLike) -> np.ndarray:
        """Per-leg gait phase in [0, 1): ``((t - c_i) mod T) / T``, 0 at the start of each stance.

        Before a leg's cycle start ``c_i`` (the lengthened first stance, and t < t0) the phase is 0.
        Always 0 for ``always_stance``. Shape (4,) (S + (4,) for an array t).
        """
        if self._params.always_stance:
            return np.zeros((*np.shape(_check_finite_time(t, "t")), N_LEGS))
        if isinstance(t, float):
            period = self._period
            return np.array([max(x - TIME_EPS_S, 0.0) / period for x in self._dwell_floats(t)[1]])
        _, _, m = self._dwell(t)
        return np.maximum(m - TIME_EPS_S, 0.0) / self._period

    def swing_progress(self, t: ArrayLike) -> np.ndarray:
        """Fraction of the current swing completed, in [0, 1]: 0 at lift-off, -> 1 at touchdown.

        0 for legs in stance. Shape (4,) (S + (4,) for an array t).
        """
        if self._params.always_stance:
            return np.zeros((*np.shape(_check_finite_time(t, "t")), N_LEGS))
        stance, swing = self._stance, self._swing
        if isinstance(t, float):
            return np.array(
                [
                    0.0 if x < stance else min(max((x - TIME_EPS_S - stance) / swing, 0.0), 1.0)
                    for x in self._dwell_floats(t)[1]
                ]
            )
        _, _, m = self._dwell(t)
        progress = np.minimum(np.maximum((m - TIME_EPS_S - stance) / swing, 0.0), 1.0)
        return np.where(m < stance, 0.0, progress)

    def stance_progress(self, t: ArrayLike) -> np.ndarray:
        """Fraction of the current stance completed, in [0, 1]: 0 at touchdown, -> 1 at lift-off.

        The first stance of leg i is the lengthened interval [t0, c_i + T_st), so there the value is
        ``(t - t0) / (c_i + T_st - t0)`` (0 for t < t0). 0 for legs in swing and for ``always_stance``.
        Shape (4,) (S + (4,) for an array t).
        """
        if self._params.always_stance:
            return np.zeros((*np.shape(_check_finite_time(t, "t")), N_LEGS))
        tt, local, m = self._dwell(t)
        first = np.clip((tt - self._t0) / self._first_stance, 0.0, 1.0)
        later = np.clip((m - TIME_EPS_S) / self._stance, 0.0, 1.0)
        progress = np.where(local < self._stance, first, later)
        return np.where(m < self._stance, progress, 0.0)

    def time_to_liftoff(self, t: ArrayLike) -> np.ndarray:
        """Time [s] from ``t`` to the end of the current stance; 0 for swing legs, inf for always_stance.

        Shape (4,) (S + (4,) for an array t).
        """
        if self._params.always_stance:
            return np.full((*np.shape(_check_finite_time(t, "t")), N_LEGS), np.inf)
        _, local, m = self._dwell(t)
        # Time since the cycle start: negative during the lengthened first stance.
        dwell = np.where(local < 0.0, local, m) - TIME_EPS_S
        return np.where(m < self._stance, np.maximum(self._stance - dwell, 0.0), 0.0)

    def time_to_touchdown(self, t: ArrayLike) -> np.ndarray:
        """Time [s] from ``t`` to the end of the current swing; 0 for stance legs.

        Shape (4,) (S + (4,) for an array t).
        """
        if self._params.always_stance:
            return np.zeros((*np.shape(_check_finite_time(t, "t")), N_LEGS))
        _, _, m = self._dwell(t)
        return np.where(m < self._stance, 0.0, np.maximum(self._period - (m - TIME_EPS_S), 0.0))

    def retimed(self, params: GaitParams, t_s: float, phase_shift: np.ndarray | None = None) -> GaitSchedule:
        """A schedule with ``params``' stance and swing durations that continues this one at ``t_s``.

        Every leg keeps its progress through its current stance or swing (so no leg jumps between
        stance and swing at ``t_s``); from then on stances last ``params.stance_s`` and swings
        ``params.swing_s``. ``params.offsets`` is not used: the legs' relative phases come from
        where they are now, advanced by ``phase_shift`` (4,) fractions of the new period if given
        (a shift can move a leg into its other phase at once). The result, on this schedule's
        kernels (compiled or numpy), describes times from ``t_s`` on. Retiming a walking gait
        needs every leg past its lengthened first stance (``t_s >= startup_end_s``): before that
        the waiting legs have no phase to keep, and the retimed gait would lose the legs' offsets
        (ConfigError).
        """
        if params.always_stance:
            return self._like(params, t_s)
        if t_s < self.startup_end_s - TIME_EPS_S:
            raise ConfigError(
                f"cannot retime at t = {t_s} s: legs wait in their first stance until {self.startup_end_s} s"
            )
        stance = self.in_stance(t_s)
        progress = np.where(stance, self.stance_progress(t_s), self.swing_progress(t_s))
        starts = np.where(
            stance, t_s - progress * params.stance_s, t_s - params.stance_s - progress * params.swing_s
        )
        period = params.period_s
        # Start two periods back, so at t_s every leg is past its (lengthened) first stance.
        t0 = t_s - 2.0 * period
        offsets = np.mod((starts - t0) / period, 1.0)
        offsets = np.where(offsets >= 1.0 - 1e-12, 0.0, offsets)
        retimed = GaitParams(params.name, params.stance_s, params.swing_s, tuple(float(o) for o in offsets))
        return self._like(retimed, t0)

    def _like(self, params: GaitParams, t0_s: float) -> GaitSchedule:
        """A schedule of ``params`` from ``t0_s`` on this one's kernels (compiled or numpy)."""
        with jit.kernels("numba" if self._compiled else "numpy"):
            return GaitSchedule(params, t0_s)

    def contact_schedule(self, t: float, n_steps: int, dt_s: float) -> np.ndarray:
        """Contact schedule over a prediction horizon.

        Args:
            t: current time [s].
            n_steps: number of horizon samples N >= 1.
            dt_s: sample spacing [s] (the MPC's T_pred), positive.

        Returns:
            (n_steps, 4) bool, row k = ``in_stance(t + k * dt_s)``, k = 0..n_steps-1.
        """
        if isinstance(n_steps, (bool, np.bool_)) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
            raise ConfigError(f"n_steps must be a positive integer, got {n_steps!r}")
        if not math.isfinite(dt_s) or dt_s <= 0.0:
            raise ConfigError(f"dt_s must be positive and finite, got {dt_s!r}")
        if not math.isfinite(t):
            raise ConfigError(f"t must be finite, got {t!r}")
        if self._params.always_stance:
            return np.ones((n_steps, N_LEGS), dtype=bool)
        if self._grid_key != (n_steps, dt_s):
            self._grid_key, self._grid = (n_steps, dt_s), dt_s * np.arange(n_steps)
        if self._compiled:
            return _stance_grid(t + self._grid, self._starts, self._period, self._stance)[0]
        local = (t + self._grid)[:, None] - self._starts
        local += TIME_EPS_S
        np.maximum(local, 0.0, out=local)
        np.mod(local, self._period, out=local)
        return local < self._stance
