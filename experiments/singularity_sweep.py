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
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from envs.srb_sim import SRBSimulator
from experiments import report
from experiments.closed_loop import run
from rfmpc import so3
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
    """The issue's keys: worst final CoM deviation with alpha below / at or above 0.3 rad."""
    metrics = {}
    for name, results in rows.items():
        near = [r["com_dev_m"] for r in results if r["alpha_rad"] < NEAR_RAD]
        far = [r["com_dev_m"] for r in results if r["alpha_rad"] >= NEAR_RAD]
        metrics[name] = {
            "max_com_dev_near_m": max(near),
            "max_com_dev_far_m": max(far),
            "max_orientation_error_rad": max(r["orientation_error_rad"] for r in results),
            "qp_failures": sum(r["qp_failures"] for r in results),
        }
    return metrics


def plot(rows: dict[str, list[dict]], out: Path) -> Path:
    """Fig. 3(b): CoM deviation (log) against the distance to the singular pose and kappa^-1."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for name, results in rows.items():
        alpha = [r["alpha_rad"] for r in results]
        kappa = [r["kappa_inv"] for r in results]
        deviation = [max(r["com_dev_m"], 1e-9) if np.isfinite(r["com_dev_m"]) else 1e3 for r in results]
        label = LABELS[name]
        axes[0].semilogy(alpha, deviation, "o-", label=label, markersize=4)
        axes[1].semilogy(kappa, deviation, "o-", label=label, markersize=4)
    axes[0].axvline(NEAR_RAD, color="gray", linestyle=":", linewidth=1)
    axes[0].set_xlabel(r"$|\log(R_s^T R_d)^\vee|$ [rad]")
    axes[1].set_xlabel(r"$\kappa^{-1}(T_\Theta)$")
    axes[0].set_ylabel("CoM deviation after 0.5 s [m]")
    axes[0].legend()
    fig.suptitle("Pose control near the Euler singularity (paper Fig. 3)")
    return report.save(fig, out / "singularity_sweep.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments singularity-sweep --out DIR [--poses K --seconds S]``."""
    parser = report.study_parser("singularity-sweep", __doc__)
    parser.add_argument("--poses", type=int, default=21, help="poses from alpha = 0 to pi/2 - 1 (>= 2)")
    parser.add_argument("--seconds", type=float, default=0.5, help="simulated time per pose [s]")
    parser.add_argument("--start-tilt-rad", type=float, default=0.0, help="initial roll and yaw [rad]")
    parser.add_argument("--beyond", action="store_true", help="poses past the singular one (R_s Ry(+alpha))")
    args = parser.parse_args(argv)
    if args.poses < 2 or not args.seconds > 0:
        parser.error("--poses must be >= 2 and --seconds positive")
    start = time.perf_counter()
    alphas = np.linspace(0.0, MAX_ALPHA_RAD, args.poses)
    rows = {
        name: [run_pose(name, float(a), args.seconds, args.start_tilt_rad, args.beyond) for a in alphas]
        for name in CONTROLLERS
    }
    metrics = summarize(rows)
    metrics["poses"] = rows
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    report.write_metrics(args.out, metrics)
    plot(rows, args.out)
    report.print_summary(f"singularity-sweep ({args.out})", {k: metrics[k] for k in CONTROLLERS})
    return metrics
