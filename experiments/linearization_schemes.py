"""Linearization about the reference (scheme 1) versus the operating point (scheme 2), paper III-E, Fig. 7.

Bounding at 1.0 m/s in +x (the Table II "Sim. Bound" setup of ``experiments.bound``) while a
lateral force in +y acts at the front-right shoulder, as two smooth sin^2 pulses: half the peak
over 0.5-1.1 s, the full peak (``--disturbance-N``, paper: up to 27 N) over 1.2-2.0 s. Same
reference, gains, gait and disturbance for both schemes; only the linearization differs. Plots
the lateral velocity and orientation (roll) deviations and the rotation prediction error Phi of
eq. 45. The paper's claim: scheme 2 recovers, scheme 1 fails. The push is limited to the robot's
weight M g (54 N) and the speed to the bound's (``experiments.bound``: |v_x| <= 3.9 m/s).
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from experiments import report
from experiments.bound import TABLE_II, max_speed_mps, simulate, speed_problem
from experiments.closed_loop import Rollout
from rfmpc import so3
from rfmpc.cli_args import finite_float
from rfmpc.config import Linearization
from rfmpc.robot import GRAVITY_MPS2, PANTHER
from rfmpc.srb import ExternalWrench

SCHEMES = {"scheme1": Linearization.REFERENCE, "scheme2": Linearization.OPERATING_POINT}
PULSES = ((0.5, 1.1, 0.5), (1.2, 2.0, 1.0))  # (start [s], end [s], fraction of the peak)
FR_SHOULDER_BODY = PANTHER.shoulder_positions_body[1]
LABELS = {"scheme1": "scheme 1 (about the reference)", "scheme2": "scheme 2 (about the operating point)"}
MAX_PUSH_N = PANTHER.mass_kg * GRAVITY_MPS2
CONTROL_DT_S = 1.0 / TABLE_II.config.rate_hz
MIN_SECONDS = (TABLE_II.config.horizon * round(TABLE_II.config.dt_pred_s / CONTROL_DT_S) + 1) * CONTROL_DT_S
"""Shortest run with one value of Phi: a prediction horizon plus a control period [s]."""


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
    """Survival, lateral velocity error, mean Phi (None where no tick has a value of Phi)."""
    return {
        "survived": bool(rollout.survived),
        "max_vy_error_mps": float(np.max(np.abs(rollout.v[:, 1] - rollout.v_d[:, 1]))),
        "mean_phi": float(np.mean(phi[np.isfinite(phi)])) if np.isfinite(phi).any() else None,
        "max_roll_error_rad": float(np.max(np.abs(rollout.orientation_error()[:, 0]))),
        "fell_at_s": rollout.fell_at_s,
        "simulated_s": float(rollout.end_s),
        "qp_failures": int((~rollout.ok).sum()),
    }


def plot(rollouts: dict[str, Rollout], phis: dict[str, np.ndarray], out: Path, title: str) -> Path:
    """Fig. 7 (b)-(e): disturbance, lateral velocity and orientation deviation, Phi."""
    fig, axes = plt.subplots(4, 1, figsize=(10.5, 9), sharex=True)
    longest = max(rollouts.values(), key=lambda r: len(r.t))
    axes[0].plot(
        longest.t, longest.external[:, 1], color="C9", label="F_y at the FR shoulder\n(two sin^2 pulses)"
    )
    axes[0].set_ylabel("disturbance F_y [N]")
    for i, (name, rollout) in enumerate(rollouts.items()):
        color = f"C{i}"
        axes[1].plot(rollout.t, rollout.v[:, 1] - rollout.v_d[:, 1], color=color, label=LABELS[name])
        axes[2].plot(rollout.t, rollout.orientation_error()[:, 0], color=color, label=LABELS[name])
        axes[3].plot(rollout.t, phis[name], color=color, label=LABELS[name])
        if rollout.fell_at_s is not None:
            for ax in axes[1:]:
                ax.axvline(
                    rollout.fell_at_s, color=color, linestyle="-.", linewidth=1,
                    label=f"{name.replace('scheme', 'scheme ')} fell at {rollout.fell_at_s:.2f} s",
                )  # fmt: skip
    axes[1].set_ylabel("v_y deviation [m/s]")
    axes[2].set_ylabel("log(R_d^T R)_x [rad]")
    axes[3].set_ylabel("Phi (eq. 45)")
    axes[3].set_xlabel("time [s]")
    axes[3].text(
        0.01, 0.95, "no Phi in the last prediction horizon of a run (the plant's future is not logged)",
        transform=axes[3].transAxes, fontsize=7, va="top", color="0.3",
    )  # fmt: skip
    for ax in axes:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(title, fontsize=10)
    return report.save(fig, out / "linearization_schemes.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments linearization-schemes --out DIR [--disturbance-N F --vx V --seconds S]``."""
    parser = report.study_parser("linearization-schemes", __doc__)
    parser.add_argument(
        "--disturbance-N", type=finite_float, default=27.0,
        help=f"peak lateral force [N] (0 to M g = {MAX_PUSH_N:.3g})",
    )  # fmt: skip
    parser.add_argument(
        "--vx", type=finite_float, default=1.0,
        help=f"bounding speed [m/s] (|vx| <= {max_speed_mps(TABLE_II):.3g})",
    )  # fmt: skip
    parser.add_argument(
        "--seconds", type=finite_float, default=3.0,
        help=f"simulated time [s] ({MIN_SECONDS:.2g} to {report.MAX_RUN_S:g}; the pushes act over 0.5-2.0 s)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    report.check_range(
        parser, "--disturbance-N", args.disturbance_N, 0.0, MAX_PUSH_N, unit="N",
        why="a peak magnitude in +y, up to the robot's weight",
    )  # fmt: skip
    problem = speed_problem(args.vx, TABLE_II)
    if problem is not None:
        parser.error(problem)
    report.check_range(
        parser, "--seconds", args.seconds, MIN_SECONDS, report.MAX_RUN_S, unit="s",
        why="Phi of eq. 45 needs a prediction horizon of logged states",
    )  # fmt: skip
    start = time.perf_counter()
    rollouts, phis, metrics = {}, {}, {}
    for name, linearization in report.progress(SCHEMES.items(), total=len(SCHEMES), desc="schemes"):
        rollout, _ = simulate(
            TABLE_II, args.vx, args.seconds, linearization, lateral_disturbance(args.disturbance_N)
        )
        rollouts[name] = rollout
        phis[name] = prediction_error(rollout, TABLE_II.config.dt_pred_s)
        metrics[name] = metrics_of(rollout, phis[name], args.seconds)
    metrics["disturbance_peak_N"] = args.disturbance_N
    metrics["vx_mps"] = args.vx
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    title = (
        "linearization-schemes: linearization under a lateral push while bounding (paper Fig. 7)\n"
        f"bound at {args.vx:g} m/s, Table II Sim. Bound; peak push {args.disturbance_N:g} N at the FR "
        f"shoulder; {args.seconds:g} s"
    )
    plot(rollouts, phis, args.out, title)
    report.write_metrics(args.out, metrics)
    report.print_summary(f"linearization-schemes ({args.out})", metrics)
    return metrics
