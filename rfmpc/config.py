"""MPC configuration and the parameter sets of the paper's Table II.

Weights are given per state block in the order of the MPC state x = [p, p_dot, xi, omega]
(x, y, z each) and per leg force (x, y, z). A terminal weight of ``None`` means "same as stage".
Table II of the paper, its scrambled cells aligned so that the Sim. TrotWalk column equals the authors'
code (``fcns/get_params.m``); that code where it is the only source. docs/parameters.md tabulates every
set. Variants are made with ``dataclasses.replace``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from rfmpc.errors import ConfigError


class Linearization(StrEnum):
    """Where the dynamics are linearized (paper Sec. III-E)."""

    OPERATING_POINT = "operating_point"
    """Scheme 2, the paper's choice: one LTI model about the current state and force u_op."""
    REFERENCE = "reference"
    """Scheme 1: an LTV model about the reference state and force at every horizon step."""


class ForceConstraint(StrEnum):
    """Which force constraints the QP imposes on stance legs (eqs. 35-37)."""

    PYRAMID = "pyramid"
    """Friction pyramid |u_x|, |u_y| <= mu u_z and fz_min <= u_z <= fz_max_factor * u_d,z."""
    BOX = "box"
    """Per-component box |u_j| <= force_box_N ("force constraints lifted", Fig. 3 pose study)."""


def _weights(values: tuple[float, ...], length: int, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != (length,) or not np.isfinite(array).all() or (array < 0.0).any():
        raise ConfigError(f"MPCConfig.{name} must be {length} non-negative finite numbers, got {values!r}")
    return array


@dataclass(frozen=True)
class MPCConfig:
    """Parameters of one RF-MPC (or EA-MPC) problem, eqs. 27-39.

    Attributes:
        horizon: prediction steps N.
        dt_pred_s: prediction step T_pred [s] (may differ from the control period).
        decay: gamma, stage k weighted gamma^k, terminal gamma^(N-1) (eq. 39, code convention).
        q: (12,) stage state weights for [p, p_dot, xi, omega].
        q_terminal: (12,) terminal weights, ``None`` for q.
        r: (3,) force weights per leg (x, y, z), the same for all legs (eq. 34).
        mu: friction coefficient of the pyramid (code: 1.0).
        fz_max_factor: u_z <= factor * u_d,z on stance legs (code rule: 3).
        fz_min_N: u_z >= this on stance legs [N] (code: 0).
        force_constraint: pyramid (default) or the +-force_box_N box of the pose study.
        force_box_N: half-width of the per-component box [N] (code's p.Umax = 50).
        linearization: operating point (scheme 2, default) or reference (scheme 1).
        rate_hz: the MPC update rate the parameter set was tuned for (Table II f_MPC) [Hz].
    """

    horizon: int
    dt_pred_s: float
    decay: float
    q: tuple[float, ...]
    r: tuple[float, float, float]
    q_terminal: tuple[float, ...] | None = None
    mu: float = 1.0
    fz_max_factor: float = 3.0
    fz_min_N: float = 0.0
    force_constraint: ForceConstraint = ForceConstraint.PYRAMID
    force_box_N: float = 50.0
    linearization: Linearization = Linearization.OPERATING_POINT
    rate_hz: float = 100.0
    q_array: np.ndarray = field(init=False, repr=False, compare=False)
    q_terminal_array: np.ndarray = field(init=False, repr=False, compare=False)
    r_array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.horizon, int) or not 1 <= self.horizon <= 50:
            raise ConfigError(f"MPCConfig.horizon must be an integer in [1, 50], got {self.horizon!r}")
        for name in ("dt_pred_s", "rate_hz", "force_box_N", "fz_max_factor"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ConfigError(f"MPCConfig.{name} must be positive and finite, got {value!r}")
        if not 0.0 < self.decay <= 1.0:
            raise ConfigError(f"MPCConfig.decay must be in (0, 1], got {self.decay!r}")
        if not np.isfinite(self.mu) or self.mu < 0.0:
            raise ConfigError(f"MPCConfig.mu must be non-negative, got {self.mu!r}")
        if not np.isfinite(self.fz_min_N) or self.fz_min_N < 0.0:
            raise ConfigError(f"MPCConfig.fz_min_N must be non-negative, got {self.fz_min_N!r}")
        object.__setattr__(self, "force_constraint", ForceConstraint(self.force_constraint))
        object.__setattr__(self, "linearization", Linearization(self.linearization))
        q = _weights(self.q, 12, "q")
        qf = q if self.q_terminal is None else _weights(self.q_terminal, 12, "q_terminal")
        r = _weights(self.r, 3, "r")
        if (r <= 0.0).any():
            raise ConfigError(
                f"MPCConfig.r must be positive (it makes the QP strictly convex), got {self.r!r}"
            )
        object.__setattr__(self, "q_array", q)
        object.__setattr__(self, "q_terminal_array", qf)
        object.__setattr__(self, "r_array", r)

    @property
    def horizon_s(self) -> float:
        """Length of the prediction horizon N T_pred [s]."""
        return self.horizon * self.dt_pred_s


def _q(p, v, xi, w) -> tuple[float, ...]:
    return (*p, *v, *xi, *w)


SIM_POSE = MPCConfig(
    horizon=7, dt_pred_s=0.05, decay=1.0, rate_hz=100.0, r=(0.1, 0.1, 0.1),
    q=_q((3e5, 5e5, 2e5), (10, 8, 10), (5e2, 2e3, 1e3), (2, 4, 3)),
    q_terminal=_q((1e5, 1e5, 1e5), (30, 30, 30), (5e2, 3e3, 1e3), (2, 4, 3)),
)  # fmt: skip
"""Table II "Sim. Pose" (Fig. 3 singularity sweep)."""

SIM_TROT_WALK = MPCConfig(
    horizon=6, dt_pred_s=0.08, decay=1.0, rate_hz=100.0, r=(0.1, 0.2, 0.1),
    q=_q((1e5, 2e5, 3e5), (5e2, 1e3, 1e3), (1e3, 1e4, 8e2), (40, 40, 10)),
)  # fmt: skip
"""Table II "Sim. TrotWalk" (identical to the authors' code, gait 0; Fig. 4)."""

SIM_BOUND = MPCConfig(
    horizon=6, dt_pred_s=0.01, decay=0.9, rate_hz=100.0, r=(0.2, 0.2, 0.2),
    q=_q((8e4, 5e4, 3e6), (4e3, 5e2, 7e2), (8e3, 5e5, 8e3), (2e2, 1e2, 2e2)),
    q_terminal=_q((8e4, 5e4, 3e6), (5e2, 5e2, 5e2), (8e3, 5e4, 8e3), (2e2, 1e2, 2e2)),
)  # fmt: skip
"""Table II "Sim. Bound" (Fig. 5). The authors' code uses :data:`CODE_BOUND` instead."""

CODE_BOUND = MPCConfig(
    horizon=7, dt_pred_s=0.02, decay=1.0, rate_hz=100.0, r=(0.1, 0.1, 0.1),
    q=_q((5e4, 2e4, 1e6), (4e3, 5e2, 5e2), (1e4, 5e4, 1e3), (1e2, 5e2, 1e2)),
    q_terminal=_q((2e5, 5e4, 5e6), (8e3, 5e2, 5e2), (1e4, 5e4, 5e3), (1e2, 1e2, 1e2)),
)  # fmt: skip
"""The authors' code, gait 1 (bound), which matches neither bound column of Table II."""

ACRO_MANEUVER = MPCConfig(
    horizon=7, dt_pred_s=0.01, decay=0.9, rate_hz=100.0, r=(0.1, 0.1, 0.1),
    q=_q((5e6,) * 3, (5e3,) * 3, (1e6,) * 3, (5e3,) * 3),
)  # fmt: skip
"""Table II "Acro. Mnvr" (Fig. 6 twist jump)."""

EXP_POSE = MPCConfig(
    horizon=6, dt_pred_s=0.02, decay=1.0, rate_hz=250.0, r=(0.1, 0.1, 0.1),
    q=SIM_POSE.q, q_terminal=SIM_POSE.q_terminal,
)  # fmt: skip
"""Table II "Exp. Pose/Bal" (Figs. 11-12)."""

EXP_TROT_WALK = MPCConfig(
    horizon=6, dt_pred_s=0.08, decay=1.0, rate_hz=250.0, r=(0.1, 0.18, 0.08),
    q=_q((1e5, 1e5, 1.5e5), (1e3, 1e3, 150), (2e3, 2e3, 8e2), (60, 40, 10)),
    q_terminal=_q((1e5, 1.5e5, 2.2e5), (1.5e3, 1e3, 150), (2e3, 2e3, 8e2), (100, 45, 10)),
)  # fmt: skip
"""Table II "Exp. TrotWalk" (Fig. 13)."""

EXP_TROT_RUN = MPCConfig(
    horizon=6, dt_pred_s=0.05, decay=1.0, rate_hz=250.0, r=(0.1, 0.18, 0.08),
    q=_q((1e5, 1e5, 2e4), (1e3, 1e3, 100), (1e3, 2e3, 8e2), (60, 40, 10)),
    q_terminal=_q((1e5, 1.5e5, 2e4), (1.5e3, 1e3, 100), (2e3, 2e3, 8e2), (100, 45, 10)),
)  # fmt: skip
"""Table II "Exp. TrotRun" (Fig. 14)."""

EXP_BOUND = MPCConfig(
    horizon=7, dt_pred_s=0.01, decay=0.8, rate_hz=160.0, r=(0.1, 0.18, 0.2),
    q=_q((2e5, 4e5, 1.5e5), (50, 200, 30), (3e3, 4e3, 1e3), (3, 6, 5)),
    q_terminal=_q((1.2e5, 4e5, 2e5), (50, 150, 30), (1e3, 8e3, 3e3), (2, 2, 8)),
)  # fmt: skip
"""Table II "Exp. Bound" (Fig. 15)."""

EXP_BACKFLIP = MPCConfig(
    horizon=6, dt_pred_s=0.02, decay=0.8, rate_hz=200.0, r=(0.1, 0.12, 0.1),
    q=_q((1e5, 1e5, 1.5e5), (1e3, 1e3, 150), (4e3, 0.0, 8e2), (60, 0.0, 10)),
    q_terminal=_q((1e5, 2e5, 2.2e5), (1.5e3, 1e3, 150), (6e3, 10, 8e2), (100, 1, 10)),
)  # fmt: skip
"""Table II "Exp. Backflip" (Figs. 16-17): no pitch weight in the stage cost."""

EXP_BACKFLIP_PITCH = MPCConfig(
    horizon=6, dt_pred_s=0.02, decay=0.8, rate_hz=200.0, r=(0.1, 0.12, 0.1),
    q=_q((1e5, 1e5, 1.5e5), (1e3, 1e3, 150), (4e3, 4e3, 8e2), (60, 40, 10)),
    q_terminal=_q((1e5, 2e5, 2.2e5), (1.5e3, 1e3, 150), (6e3, 4e3, 8e2), (100, 40, 10)),
)  # fmt: skip
"""Exp. Backflip with the pitch weighted like the roll: Q_Ry = 4e3 and Q_wy = 40 in the stage and
terminal cost, the rest as Table II. The backflip preset's default on the jointed robot: with the
paper's zeros the MPC leaves the pitch to the plan's forces, and the multibody robot (legs 9 % of
its mass, the front legs folding over the back during the hind stance) strays from the plan by 0.35
rad (median of the stance's largest error) and lands 12 of 20 trials on PyBullet at 80 mm, against
0.10 rad and 20 of 20 with these weights (``python -m experiments backflip --gains ...``)."""
