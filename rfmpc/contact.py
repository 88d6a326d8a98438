"""Contact detection by the knee's generalized-momentum observer, paper eq. 52 (Sec. IV-F).

r_k = K_I [ I_kn dq_k - sum_{i=1..k} (tau_i + r_{i-1}) dt ],  r_0 = 0,

per leg: the residual r follows the external (ground) torque at the knee through a first-order
filter of bandwidth K_I; contact is declared when it exceeds a threshold. Only proprioception is
used: the knee rates and the commanded knee torques. The momentum model is the knee alone (the
paper's simplification), so leg swing accelerations also excite r; callers accept a detection
only late in the swing (see :meth:`KneeMomentumObserver.touchdown`).

An observer built under ``jit.kernels("numpy")`` steps in numpy (the oracle); otherwise by the
compiled :func:`rfmpc.leg_kernels.knee_momentum_residual`.
"""

from __future__ import annotations

import numpy as np

from rfmpc import jit, leg_kernels
from rfmpc.errors import ConfigError

KNEE_JOINTS = np.array([2, 5, 8, 11])
"""Indices of the four knees in a (12,) joint vector."""


class KneeMomentumObserver:
    """The residual of eq. 52 for the four knees.

    Args:
        knee_inertia: (4,) or scalar I_kn, the knee joints' inertia [kg m^2] (shank about the knee
            axis plus the reflected rotor inertia on hardware).
        gain: K_I, the observer bandwidth [1/s].
        dt_s: update period [s].
    """

    def __init__(self, knee_inertia: float | np.ndarray, gain: float = 100.0, dt_s: float = 0.001) -> None:
        inertia = np.broadcast_to(np.asarray(knee_inertia, dtype=float), (4,)).copy()
        if not (np.isfinite(inertia).all() and (inertia > 0.0).all() and gain > 0.0 and dt_s > 0.0):
            raise ConfigError(
                f"KneeMomentumObserver needs positive inertia, gain and dt, got {knee_inertia}, {gain}"
            )
        self.inertia = inertia
        self.gain = float(gain)
        self.dt_s = float(dt_s)
        self._compiled = jit.compiled()
        self.reset()

    def reset(self, dq_knee: np.ndarray | None = None) -> None:
        """Start over; the initial momentum I dq_0 is the reference (so r_0 = 0)."""
        self._initial_momentum = np.zeros(4) if dq_knee is None else self.inertia * np.asarray(dq_knee, float)
        self._integral = np.zeros(4)
        self.residual = np.zeros(4)

    def update(self, dq_knee: np.ndarray, tau_knee: np.ndarray) -> np.ndarray:
        """One step of eq. 52 with the knee rates (4,) [rad/s] and commanded torques (4,) [N m]."""
        if self._compiled:
            self.residual = leg_kernels.knee_momentum_residual(
                np.asarray(dq_knee, dtype=float), np.asarray(tau_knee, dtype=float), self.inertia,
                self._initial_momentum, self._integral, self.residual, self.gain, self.dt_s,
            )  # fmt: skip
            return self.residual
        self._integral += (np.asarray(tau_knee, dtype=float) + self.residual) * self.dt_s
        momentum = self.inertia * np.asarray(dq_knee, dtype=float) - self._initial_momentum
        residual = self.gain * (momentum - self._integral)
        self.residual = np.where(np.isfinite(residual), residual, 0.0)
        return self.residual

    def touchdown(
        self, threshold_Nm: float, swing_progress: np.ndarray, earliest_progress: float = 0.5
    ) -> np.ndarray:
        """(4,) bool: |r| above ``threshold_Nm`` on legs past ``earliest_progress`` of their swing."""
        return (np.abs(self.residual) > threshold_Nm) & (np.asarray(swing_progress) >= earliest_progress)
