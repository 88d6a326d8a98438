"""Pose control near the Euler-angle singularity (paper III-A, Fig. 3): RF-MPC versus EA-MPC.

All four feet fixed at their nominal positions, the force constraints lifted to a +-50 N box per
component (the authors' ``p.Umax``), Table II "Sim. Pose" gains, MPC at 100 Hz. The robot starts
standing level and is commanded to R_d = Ry(pi/2 - alpha), from the Euler-singular pose
R_s = Ry(pi/2) (alpha = 0) to the pose rotated 1 rad about +y (alpha = pi/2 - 1): the paper's
"desired poses varied from the singular pose to the pose rotated 1 rad around the +y axis". Each
pose runs 0.5 s; the CoM deviation |p - p_d| at the end is recorded against the distance
|log(R_s^T R_d)^vee| = alpha and against kappa^-1(T_Theta(R_d)) (eqs. 40-43). Three controllers:
RF-MPC, EA-MPC with the full Euler-rate map, and EA-MPC with Di Carlo's yaw-only map (the MIT
convex MPC the paper compares with). The paper's claim: RF-MPC stays accurate at every pose,
EA-MPC degrades once alpha < ~0.3 rad. ``--start-tilt-rad`` starts from a rolled and yawed pose
instead of level; ``--beyond`` commands R_s Ry(+alpha) instead, poses past the singular one, whose
Z-Y-X angles flip to roll = yaw = pi, so the controllers must rotate through the singularity.
From the level start the motion is a pure pitch, for which the pitch row of T_Theta^-1 is (0, 1, 0)
at any pitch, so the two EA-MPC variants give the same runs (to rounding); the plot then draws
them as one line and says so (docs/paper-results.md discusses why EA-MPC does not degrade here).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from envs.srb_sim import SRBSimulator
from experiments import report
from experiments.closed_loop import run
from rfmpc import so3
from rfmpc.cli_args import finite_float
from rfmpc.config import SIM_POSE, ForceConstraint
from rfmpc.eampc import EAMPC
from rfmpc.euler import euler_rate_matrix, euler_zyx_from_rotation, inverse_condition_number
from rfmpc.gait import STAND, GaitSchedule
from rfmpc.locomotion import LocomotionController
from rfmpc.mpc import RFMPC
from rfmpc.reference_sources import PoseReference
from rfmpc.robot import PANTHER
from rfmpc.srb import BodyState

CONFIG = replace(SIM_POSE, force_constraint=ForceConstraint.BOX, force_box_N=50.0)
CONTROL_DT_S = 1.0 / CONFIG.rate_hz
SINGULAR_POSE = so3.rot_y(np.pi / 2)
NEAR_RAD = 0.3
MAX_ALPHA_RAD = np.pi / 2 - 1.0
MAX_POSES = 1000
MAX_POSE_S = 60.0
MAX_START_TILT_RAD = math.pi / 4
CONTROLLERS = {
    "rfmpc": lambda: RFMPC(CONFIG, PANTHER),
    "eampc": lambda: EAMPC(CONFIG, PANTHER),
    "eampc_yaw_only": lambda: EAMPC(CONFIG, PANTHER, euler_rates="yaw_only"),
}
LABELS = {
    "rfmpc": "RF-MPC",
    "eampc": "EA-MPC (full T_Theta^-1)",
    "eampc_yaw_only": "EA-MPC (yaw-only, Di Carlo)",
}
DIVERGED_PLOT_M = 1e3
"""Where a run whose state went non-finite is drawn on the log axis [m]."""


def never_fallen(_sim: SRBSimulator) -> bool:
    """With fixed feet and a force box the body can be anywhere; every run goes the full 0.5 s."""
    return False


def run_pose(
    controller_name: str, alpha: float, seconds: float, start_tilt_rad: float = 0.0, beyond: bool = False
) -> dict[str, float]:
    """One commanded pose; CoM deviation at the end and its maximum over the run [m]."""
    robot = PANTHER
    target_R = SINGULAR_POSE @ so3.rot_y(alpha if beyond else -alpha)
    start = BodyState.standing(robot, so3.exp(np.array([start_tilt_rad, 0.0, start_tilt_rad])))
    reference = PoseReference(start.p_com_world, target_R, robot)
    controller = LocomotionController(CONTROLLERS[controller_name](), GaitSchedule(STAND), reference, robot)
    sim = SRBSimulator(robot, start, robot.nominal_feet_world())
    rollout = run(controller, sim, seconds, CONTROL_DT_S, fall_check=never_fallen)
    final = sim.state
    deviation = np.linalg.norm(rollout.p - rollout.p_d, axis=1)
    final_deviation = float(np.linalg.norm(final.p_com_world - start.p_com_world))
    finite = np.isfinite(final_deviation)
    return {
        "alpha_rad": alpha,
        "kappa_inv": inverse_condition_number(euler_rate_matrix(euler_zyx_from_rotation(target_R))),
        "com_dev_m": final_deviation if finite else float("inf"),
        "max_com_dev_m": float(deviation.max()) if finite else float("inf"),
        "orientation_error_rad": float(np.linalg.norm(so3.log(target_R.T @ final.R_world_from_body)))
        if final.is_finite()
        else float("inf"),
        "qp_failures": int((~rollout.ok).sum()),
    }


def summarize(rows: dict[str, list[dict]]) -> dict:
    """Worst final CoM deviation with alpha below / at or above 0.3 rad (None where no pose falls on
    that side), worst final orientation error, QP failures and runs whose state went non-finite
    (their deviations are inf in the per-pose rows, null in metrics.json)."""
    metrics = {}
    for name, results in rows.items():
        near = [r["com_dev_m"] for r in results if r["alpha_rad"] < NEAR_RAD]
        far = [r["com_dev_m"] for r in results if r["alpha_rad"] >= NEAR_RAD]
        metrics[name] = {
            "max_com_dev_near_m": max(near) if near else None,
            "max_com_dev_far_m": max(far) if far else None,
            "max_orientation_error_rad": max(r["orientation_error_rad"] for r in results),
            "qp_failures": sum(r["qp_failures"] for r in results),
            "diverged_poses": sum(not np.isfinite(r["com_dev_m"]) for r in results),
        }
    return metrics


def identical(a: list[dict], b: list[dict]) -> bool:
    """Whether two controllers' sweeps gave the same deviations (to rounding)."""
    x = np.array([r["com_dev_m"] for r in a])
    y = np.array([r["com_dev_m"] for r in b])
    return bool(np.allclose(x, y, rtol=1e-9, atol=1e-15))


def plot(rows: dict[str, list[dict]], out: Path, seconds: float, start_tilt_rad: float, beyond: bool) -> Path:
    """Fig. 3(b): CoM deviation (log) against the distance to the singular pose and kappa^-1."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), sharey=True)
    same = "eampc" in rows and "eampc_yaw_only" in rows and identical(rows["eampc"], rows["eampc_yaw_only"])
    diverged = False
    for name, results in rows.items():
        if same and name == "eampc_yaw_only":
            continue
        alpha = [r["alpha_rad"] for r in results]
        kappa = [r["kappa_inv"] for r in results]
        finite = [np.isfinite(r["com_dev_m"]) for r in results]
        diverged |= not all(finite)
        deviation = [max(r["com_dev_m"], 1e-9) if ok else DIVERGED_PLOT_M for r, ok in zip(results, finite)]
        label = LABELS[name]
        style = {"marker": "o", "markersize": 4, "linestyle": "-"}
        if same and name == "eampc":
            label = "EA-MPC (full T_Theta^-1 and yaw-only:\nidentical to rounding)"
        elif name == "eampc_yaw_only":
            style = {"marker": "s", "markersize": 3, "linestyle": "--"}
            label += " (dashed)"
        axes[0].semilogy(alpha, deviation, label=label, **style)
        axes[1].semilogy(kappa, deviation, label=label, **style)
    any_results = next(iter(rows.values()))
    kappa_near = float(
        np.interp(NEAR_RAD, [r["alpha_rad"] for r in any_results], [r["kappa_inv"] for r in any_results])
    )
    axes[0].axvline(NEAR_RAD, color="gray", linestyle=":", linewidth=1,
                    label=f"alpha = {NEAR_RAD:g} rad: paper's EA-MPC\ndegrades closer than this")  # fmt: skip
    axes[1].axvline(kappa_near, color="gray", linestyle=":", linewidth=1,
                    label=f"kappa^-1 = {kappa_near:.3g} (alpha = {NEAR_RAD:g} rad)")  # fmt: skip
    axes[1].axvline(
        0.1, color="k", linestyle=(0, (1, 3)), linewidth=1, label="kappa^-1 = 0.1 (near-singular)"
    )
    if diverged:
        for ax in axes:
            ax.axhline(DIVERGED_PLOT_M, color="red", linewidth=0.8, label="state went non-finite")
    axes[0].set_xlabel(r"$\alpha = |\log(R_s^T R_d)^\vee|$ [rad] (distance to the singular pose)")
    axes[1].set_xlabel(r"$\kappa^{-1}(T_\Theta(R_d))$")
    axes[0].set_ylabel(f"CoM deviation after {seconds:g} s [m]")
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    start = "level start" if start_tilt_rad == 0.0 else f"start rolled and yawed {start_tilt_rad:g} rad"
    direction = "R_d = R_s Ry(+alpha), past the singular pose" if beyond else "R_d = R_s Ry(-alpha)"
    fig.suptitle(
        f"singularity-sweep: pose control near the Euler singularity (paper Fig. 3)\n"
        f"{len(any_results)} poses, {seconds:g} s each, {start}, {direction}; Table II Sim. Pose, +-50 N box",
        fontsize=10,
    )
    return report.save(fig, out / "singularity_sweep.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments singularity-sweep --out DIR [--poses K --seconds S]``."""
    parser = report.study_parser("singularity-sweep", __doc__)
    parser.add_argument(
        "--poses", type=int, default=21, help=f"poses from alpha = 0 to pi/2 - 1 (2 to {MAX_POSES})"
    )
    parser.add_argument(
        "--seconds", type=finite_float, default=0.5,
        help=f"simulated time per pose [s] ({CONTROL_DT_S:g} to {MAX_POSE_S:g})",
    )  # fmt: skip
    parser.add_argument(
        "--start-tilt-rad", type=finite_float, default=0.0,
        help="initial roll and yaw [rad] (|tilt| <= pi/4)",
    )  # fmt: skip
    parser.add_argument("--beyond", action="store_true", help="poses past the singular one (R_s Ry(+alpha))")
    args = parser.parse_args(argv)
    report.check_range(parser, "--poses", args.poses, 2, MAX_POSES)
    report.check_range(
        parser, "--seconds", args.seconds, CONTROL_DT_S, MAX_POSE_S, unit="s",
        why=f"at least one {CONTROL_DT_S:g} s control period per pose",
    )  # fmt: skip
    report.check_range(
        parser, "--start-tilt-rad", args.start_tilt_rad, -MAX_START_TILT_RAD, MAX_START_TILT_RAD, unit="rad",
        why="a perturbation of the standing start; the feet stay at their nominal positions",
    )  # fmt: skip
    start = time.perf_counter()
    alphas = np.linspace(0.0, MAX_ALPHA_RAD, args.poses)
    runs = [(name, float(a)) for name in CONTROLLERS for a in alphas]
    rows: dict[str, list[dict]] = {name: [] for name in CONTROLLERS}
    for name, alpha in report.progress(runs, total=len(runs), desc="singularity-sweep"):
        rows[name].append(run_pose(name, alpha, args.seconds, args.start_tilt_rad, args.beyond))
    metrics = summarize(rows)
    metrics["eampc_yaw_only_identical_to_full"] = identical(rows["eampc"], rows["eampc_yaw_only"])
    metrics["poses"] = rows
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    plot(rows, args.out, args.seconds, args.start_tilt_rad, args.beyond)
    report.write_metrics(args.out, metrics)
    report.print_summary(
        f"singularity-sweep ({args.out})",
        {
            **{k: metrics[k] for k in CONTROLLERS},
            "eampc_yaw_only_identical_to_full": metrics["eampc_yaw_only_identical_to_full"],
        },
    )
    return metrics
