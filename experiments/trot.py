"""Walking trot from standstill (paper III-B, Fig. 4) on the nonlinear SRB plant.

Table II "Sim. TrotWalk" (T_st 0.3 s, T_sw 0.15 s, N = 6, T_pred 0.08 s, MPC at 100 Hz); the
reference ramps at 0.5 m/s^2 to the command (default 0.5 m/s forward) with eq. 46 forces; swing
feet land on the capture-point footholds of eq. 50 with the paper's gain k = 0.5 (0.15 m clip, as
in the authors' code). The authors' code has k = 0.8, which helped while our swing feet landed
short of their targets; with swing curves that land on them (rfmpc.swing) k = 0.8 overshoots
(0.107 m/s, 0.024 rad), k = 0.5 gives 0.059 m/s, 0.016 rad and k = 0.6 0.064 m/s, 0.012 rad
(measured). The paper's claim: after the ramp
the velocity stays within +-0.1 m/s of the reference and the orientation within +-0.02 rad.
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from envs.srb_sim import SRBSimulator
from experiments import report
from experiments.closed_loop import Rollout, run
from rfmpc.config import SIM_TROT_WALK
from rfmpc.foothold import PAPER_FOOTHOLD_GAIN
from rfmpc.gait import WALKING_TROT, GaitSchedule
from rfmpc.locomotion import LocomotionController
from rfmpc.mpc import RFMPC
from rfmpc.reference import PlanarCommand, VelocityRampReference
from rfmpc.reference_sources import RampReference
from rfmpc.robot import PANTHER
from rfmpc.srb import BodyState

CONTROL_DT_S = 1.0 / SIM_TROT_WALK.rate_hz
ACCEL_MPS2 = 0.5


def simulate(command: PlanarCommand, duration_s: float) -> Rollout:
    """The closed-loop trot."""
    robot = PANTHER
    ramp = VelocityRampReference(robot, command, accel_mps2=ACCEL_MPS2)
    controller = LocomotionController(
        RFMPC(SIM_TROT_WALK, robot),
        GaitSchedule(WALKING_TROT),
        RampReference(ramp),
        robot,
        PAPER_FOOTHOLD_GAIN,
    )
    sim = SRBSimulator(robot, BodyState.standing(robot), robot.nominal_feet_world())
    return run(controller, sim, duration_s, CONTROL_DT_S)


def ramp_end_s(command: PlanarCommand) -> float:
    """When the velocity reference reaches the command [s]."""
    return float(np.hypot(command.vx, command.vy) / ACCEL_MPS2)


def metrics_of(rollout: Rollout, command: PlanarCommand) -> dict:
    """The issue's keys: deviations after the ramp (x-y velocity; all orientation components)."""
    after = rollout.t >= ramp_end_s(command)
    velocity_error = np.abs(rollout.v[after, :2] - rollout.v_d[after, :2])
    orientation_error = np.abs(rollout.orientation_error()[after])
    return {
        "max_vel_dev_mps": float(velocity_error.max()) if after.any() else float("nan"),
        "max_orient_dev_rad": float(orientation_error.max()) if after.any() else float("nan"),
        "survived": bool(rollout.survived),
        "mean_abs_vel_dev_mps": float(velocity_error.mean()) if after.any() else float("nan"),
        "ramp_end_s": ramp_end_s(command),
        "simulated_s": float(rollout.t[-1] + CONTROL_DT_S),
        "qp_failures": int((~rollout.ok).sum()),
        "mpc_update_p50_ms": float(np.median(rollout.solve_ms)),
    }


def plot(rollout: Rollout, out: Path) -> Path:
    """Fig. 4: CoM velocity, orientation as log(R)^vee, vertical GRFs."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    t = rollout.t
    for j, name in enumerate("xyz"):
        (line,) = axes[0].plot(t, rollout.v[:, j], label=f"v{name}")
        axes[0].plot(t, rollout.v_d[:, j], "--", color=line.get_color(), linewidth=1)
    axes[0].set_ylabel("CoM velocity [m/s]")
    axes[0].legend(loc="lower right", ncol=3, fontsize=8)
    rotvec = np.stack([np.asarray(r) for r in rollout.orientation_error()])
    for j, name in enumerate("xyz"):
        axes[1].plot(t, rotvec[:, j], label=f"log(R_d^T R)$^\\vee_{name}$")
    axes[1].axhline(0.02, color="gray", linewidth=0.5)
    axes[1].axhline(-0.02, color="gray", linewidth=0.5)
    axes[1].set_ylabel("orientation error [rad]")
    axes[1].legend(loc="lower right", ncol=3, fontsize=8)
    report.plot_vertical_forces(axes[2], t, rollout.forces)
    axes[2].set_xlabel("time [s]")
    fig.suptitle("Walking trot, RF-MPC on the SRB model (paper Fig. 4)")
    return report.save(fig, out / "trot.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments trot --out DIR [--vx --vy --yaw-rate --seconds]``."""
    parser = report.study_parser("trot", __doc__)
    parser.add_argument("--vx", type=float, default=0.5, help="forward velocity command [m/s]")
    parser.add_argument("--vy", type=float, default=0.0, help="lateral velocity command [m/s]")
    parser.add_argument("--yaw-rate", type=float, default=0.0, help="yaw-rate command [rad/s]")
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated time [s]")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error("--seconds must be positive")
    command = PlanarCommand(args.vx, args.vy, args.yaw_rate)
    start = time.perf_counter()
    rollout = simulate(command, args.seconds)
    metrics = metrics_of(rollout, command)
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    report.write_metrics(args.out, metrics)
    plot(rollout, args.out)
    report.print_summary(f"trot ({args.out})", metrics)
    return metrics
