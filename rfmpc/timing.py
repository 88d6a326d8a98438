"""The timing contract of the control loop: physics (or servo) step, MPC tick, policy decision period.

All three live in one object whose ratios are checked at construction, so a loop never drifts
between rates (docs/conventions.md, "Timing contract"). Table II's rates: 100 Hz MPC in the paper's
simulations, 160-250 Hz on hardware; physics and joint control here run at 1 kHz.
"""

from __future__ import annotations

from dataclasses import dataclass

from rfmpc.errors import ConfigError

_RATIO_TOLERANCE = 1e-9


def _ratio(numerator: float, denominator: float, names: str) -> int:
    ratio = numerator / denominator
    rounded = round(ratio)
    if rounded < 1 or abs(ratio - rounded) > _RATIO_TOLERANCE * max(1.0, ratio):
        raise ConfigError(
            f"{names} must be a positive integer ratio, got {numerator} / {denominator} = {ratio}"
        )
    return rounded


@dataclass(frozen=True)
class LoopTiming:
    """Rates of one control loop [s].

    Attributes:
        physics_dt_s: physics / joint-servo step (swing and stance torques every step).
        mpc_dt_s: MPC period (1 / f_MPC of Table II); an integer multiple of the physics step.
        decision_dt_s: policy decision period; an integer multiple of the MPC period.
    """

    physics_dt_s: float = 0.001
    mpc_dt_s: float = 0.004
    decision_dt_s: float = 0.04

    def __post_init__(self) -> None:
        for name in ("physics_dt_s", "mpc_dt_s", "decision_dt_s"):
            value = getattr(self, name)
            if not value > 0.0 or value != value:
                raise ConfigError(f"LoopTiming.{name} must be positive, got {value!r}")
        _ratio(self.mpc_dt_s, self.physics_dt_s, "mpc_dt_s / physics_dt_s")
        _ratio(self.decision_dt_s, self.mpc_dt_s, "decision_dt_s / mpc_dt_s")

    @staticmethod
    def from_rates(
        mpc_rate_hz: float, physics_rate_hz: float = 1000.0, decisions_per_s: float = 25.0
    ) -> LoopTiming:
        """Timing from rates [Hz] (e.g. ``config.rate_hz`` of a Table II column)."""
        return LoopTiming(1.0 / physics_rate_hz, 1.0 / mpc_rate_hz, 1.0 / decisions_per_s)

    @property
    def physics_steps_per_mpc(self) -> int:
        """Physics steps between MPC updates."""
        return _ratio(self.mpc_dt_s, self.physics_dt_s, "mpc_dt_s / physics_dt_s")

    @property
    def mpc_ticks_per_decision(self) -> int:
        """MPC updates between policy decisions."""
        return _ratio(self.decision_dt_s, self.mpc_dt_s, "decision_dt_s / mpc_dt_s")

    @property
    def physics_steps_per_decision(self) -> int:
        """Physics steps between policy decisions."""
        return self.physics_steps_per_mpc * self.mpc_ticks_per_decision
