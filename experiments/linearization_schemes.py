"""Linearization about the reference (scheme 1) versus the operating point (scheme 2), paper III-E, Fig. 7.

Bounding at 1.0 m/s in +x (the Table II "Sim. Bound" setup of ``experiments.bound``) while a
lateral force in +y acts at the front-right shoulder, as two smooth sin^2 pulses: half the peak
over 0.5-1.1 s, the full peak (``--disturbance-N``, paper: up to 27 N) over 1.2-2.0 s. Same
reference, gains, gait and disturbance for both schemes; only the linearization differs. Plots
the lateral velocity and orientation (roll) deviations and the rotation prediction error Phi of
eq. 45. The paper's claim: scheme 2 recovers, scheme 1 fails.
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from experiments import report
from experiments.bound import TABLE_II, simulate
from experiments.closed_loop import Rollout
from rfmpc import so3
from rfmpc.config import Linearization
from rfmpc.robot import PANTHER
from rfmpc.srb import ExternalWrench

SCHEMES = {"scheme1": Linearization.REFERENCE, "scheme2": Linearization.OPERATING_POINT}
PULSES = ((0.5, 1.1, 0.5), (1.2, 2.0, 1.0))  # (start [s], end [s], fraction of the peak)
FR_SHOULDER_BODY = PANTHER.shoulder_positions_body[1]


def lateral_disturbance(peak_N: float):
    """The +y force at the FR shoulder as a function of time [N]."""

    def force(t: float) -> ExternalWrench | None:
        for start, end, fraction in PULSES:
            if start <= t < end:
                magnitude = fraction * peak_N * np.sin(np.pi * (t - start) / (end - start)) ** 2
                return ExternalWrench(np.array([0.0, magnitude, 0.0]), FR_SHOULDER_BODY)
        return None

    return force


def prediction_error(rollout: Rollout, dt_pred_s: float) -> np.ndarray:
    """Phi(t) of eq. 45 per tick: sum over k of ||proj(R_k) - R_k||_F + ||log(R(t + k dt)^T proj(R_k))||.

    Ticks whose prediction horizon runs past the end of the log get NaN.
    """
    ticks, horizon = rollout.predicted_R.shape[:2]
    control_dt = rollout.t[1] - rollout.t[0]
    stride = round(dt_pred_s / control_dt)
    phi = np.full(ticks, np.nan)
    for i in range(ticks - horizon * stride):
        if not rollout.ok[i]:
            continue
        total = 0.0
        for k in range(horizon):
            predicted = rollout.predicted_R[i, k]
            projected = so3.project_to_so3(predicted)
            actual = rollout.R[i + (k + 1) * stride]
            total += np.linalg.norm(projected - predicted) + np.linalg.norm(so3.log(actual.T @ projected))
        phi[i] = total
    return phi


def metrics_of(rollout: Rollout, phi: np.ndarray, seconds: float) -> dict:
    """Survival, lateral velocity error, mean Phi."""
    return {
        "survived": bool(rollout.survived and rollout.t[-1] >= seconds - 0.011),
        "max_vy_error_mps": float(np.max(np.abs(rollout.v[:, 1] - rollout.v_d[:, 1]))),
        "mean_phi": float(np.nanmean(phi)),
        "max_roll_error_rad": float(np.max(np.abs(rollout.orientation_error()[:, 0]))),
        "simulated_s": float(rollout.t[-1]),
        "qp_failures": int((~rollout.ok).sum()),
    }


def plot(rollouts: dict[str, Rollout], phis: dict[str, np.ndarray], out: Path) -> Path:
    """Fig. 7 (b)-(e): disturbance, lateral velocity and orientation deviation, Phi."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    any_rollout = next(iter(rollouts.values()))
    axes[0].plot(any_rollout.t, any_rollout.external[:, 1], color="C9")
    axes[0].set_ylabel("disturbance F_y [N]")
    for name, rollout in rollouts.items():
        label = {"scheme1": "scheme 1 (reference)", "scheme2": "scheme 2 (operating point)"}[name]
        axes[1].plot(rollout.t, rollout.v[:, 1] - rollout.v_d[:, 1], label=label)
        axes[2].plot(rollout.t, rollout.orientation_error()[:, 0], label=label)
        axes[3].plot(rollout.t, phis[name], label=label)
    axes[1].set_ylabel("v_y deviation [m/s]")
    axes[2].set_ylabel("log(R_d^T R)_x [rad]")
    axes[3].set_ylabel("Phi (eq. 45)")
    axes[3].set_xlabel("time [s]")
    axes[1].legend(fontsize=8)
    fig.suptitle("Linearization schemes under a lateral push while bounding (paper Fig. 7)")
    return report.save(fig, out / "linearization_schemes.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments linearization-schemes --out DIR [--disturbance-N F --seconds S]``."""
    parser = report.study_parser("linearization-schemes", __doc__)
    parser.add_argument("--disturbance-N", type=float, default=27.0, help="peak lateral force [N]")
    parser.add_argument("--vx", type=float, default=1.0, help="bounding speed [m/s]")
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated time [s]")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error("--seconds must be positive")
    start = time.perf_counter()
    rollouts, phis, metrics = {}, {}, {}
    for name, linearization in SCHEMES.items():
        rollout, _ = simulate(
            TABLE_II, args.vx, args.seconds, linearization, lateral_disturbance(args.disturbance_N)
        )
        rollouts[name] = rollout
        phis[name] = prediction_error(rollout, TABLE_II.config.dt_pred_s)
        metrics[name] = metrics_of(rollout, phis[name], args.seconds)
    metrics["disturbance_peak_N"] = args.disturbance_N
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    report.write_metrics(args.out, metrics)
    plot(rollouts, phis, args.out)
    report.print_summary(f"linearization-schemes ({args.out})", metrics)
    return metrics
