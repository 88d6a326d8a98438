"""Pure RF-MPC pose control of the nonlinear SRB model (paper III-A / Fig. 11 style demo).

Four feet fixed at their nominal positions; the commanded pose steps through height, roll, pitch
and yaw changes and a combined pose, each held ``--hold`` seconds. RF-MPC runs at 100 Hz with the
Table II "Sim. Pose" parameters; the plant is the RK4 SRB model at 1 kHz. Writes ``metrics.json``
and ``pose_demo.png`` to ``--out``; the MPC update-time panel is clipped to the 1st-99th
percentile range so that a few slow updates (the first, or one the OS delayed) do not flatten it.
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from experiments import report
from rfmpc import so3
from rfmpc.cli_args import finite_float
from rfmpc.config import SIM_POSE
from rfmpc.mpc import RFMPC
from rfmpc.reference import pose_reference
from rfmpc.robot import LEG_NAMES, PANTHER
from rfmpc.srb import BodyState, rk4_step

CONTROL_DT_S = 0.01
PHYSICS_DT_S = 0.001
MAX_HOLD_S = 60.0

# (height offset [m], roll, pitch, yaw [rad]) of each commanded pose
POSES = (
    (0.0, 0.0, 0.0, 0.0),
    (0.04, 0.0, 0.0, 0.0),
    (-0.03, 0.0, 0.0, 0.0),
    (0.0, 0.3, 0.0, 0.0),
    (0.0, 0.0, 0.4, 0.0),
    (0.0, 0.0, 0.0, 0.5),
    (0.02, -0.2, 0.3, -0.4),
    (0.0, 0.0, 0.0, 0.0),
)


def run(hold_s: float) -> dict[str, np.ndarray]:
    """Simulate the pose sequence; returns time series (per control tick)."""
    robot, config = PANTHER, SIM_POSE
    mpc = RFMPC(config, robot)
    feet = robot.nominal_feet_world()
    contact = np.ones((config.horizon, 4), dtype=bool)
    state = BodyState.standing(robot)
    ticks_per_pose = round(hold_s / CONTROL_DT_S)
    log: dict[str, list] = {k: [] for k in ("t", "p", "p_d", "rotvec", "rotvec_d", "fz", "solve_ms", "ok")}
    for index, (dz, roll, pitch, yaw) in enumerate(POSES):
        target_R = so3.rot_z(yaw) @ so3.rot_y(pitch) @ so3.rot_x(roll)
        target_p = np.array([0.0, 0.0, robot.nominal_height_m + dz])
        reference = pose_reference(target_p, target_R, contact, robot)
        for tick in range(ticks_per_pose):
            result = mpc.update(state, feet, reference)
            log["t"].append((index * ticks_per_pose + tick) * CONTROL_DT_S)
            log["p"].append(state.p_com_world)
            log["p_d"].append(target_p)
            log["rotvec"].append(so3.log(state.R_world_from_body))
            log["rotvec_d"].append(so3.log(target_R))
            log["fz"].append(result.forces_world[:, 2])
            log["solve_ms"].append(1e3 * result.total_time_s)
            log["ok"].append(result.ok)
            for _ in range(round(CONTROL_DT_S / PHYSICS_DT_S)):
                state = rk4_step(state, result.forces_world, feet, robot, PHYSICS_DT_S)
    return {k: np.asarray(v) for k, v in log.items()}


def plot(series: dict[str, np.ndarray], path: Path, hold_s: float) -> None:
    """Orientation, CoM height, vertical GRFs and MPC update time against time."""
    t = series["t"]
    fig, axes = plt.subplots(4, 1, figsize=(10.5, 10), sharex=True)
    for j, name in enumerate("xyz"):
        (line,) = axes[0].plot(t, series["rotvec"][:, j], label=f"log(R)$^\\vee_{name}$")
        axes[0].plot(t, series["rotvec_d"][:, j], "--", color=line.get_color())
    axes[0].plot([], [], "k--", label="commanded (dashed,\nsame colour)")
    axes[0].set_ylabel("orientation [rad]")
    axes[1].plot(t, series["p"][:, 2], label="CoM z")
    axes[1].plot(t, series["p_d"][:, 2], "--", label="commanded")
    axes[1].set_ylabel("height [m]")
    for leg, name in enumerate(LEG_NAMES):
        axes[2].plot(t, series["fz"][:, leg], label=name)
    axes[2].set_ylabel("vertical GRF [N]")
    axes[3].plot(t, series["solve_ms"], ".", markersize=2, label="one MPC update")
    report.robust_ylim(axes[3], series["solve_ms"])
    axes[3].set_ylabel("MPC update [ms]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle(
        f"pose-demo: RF-MPC pose control on the SRB model, Table II Sim. Pose, MPC every "
        f"{CONTROL_DT_S * 1e3:g} ms\n{len(POSES)} commanded poses (height, roll, pitch, yaw, combined), "
        f"{hold_s:g} s each, feet fixed",
        fontsize=10,
    )
    report.save(fig, path)


def summarize(series: dict[str, np.ndarray], hold_s: float) -> dict[str, float]:
    """Tracking error at the end of each hold (settled), solve statistics."""
    ticks = round(hold_s / CONTROL_DT_S)
    ends = np.arange(ticks - 1, len(series["t"]), ticks)
    orientation_error = [
        np.linalg.norm(so3.log(so3.exp(series["rotvec_d"][i]).T @ so3.exp(series["rotvec"][i]))) for i in ends
    ]
    return {
        "poses": len(POSES),
        "hold_s": hold_s,
        "max_settled_orientation_error_rad": float(max(orientation_error)),
        "max_settled_height_error_m": float(np.abs(series["p"][ends, 2] - series["p_d"][ends, 2]).max()),
        "qp_failures": int((~series["ok"]).sum()),
        "mpc_update_p50_ms": float(np.percentile(series["solve_ms"], 50)),
        "mpc_update_p99_ms": float(np.percentile(series["solve_ms"], 99)),
    }


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments pose-demo --out DIR [--hold S]``."""
    parser = report.study_parser("pose-demo", __doc__)
    parser.add_argument(
        "--hold", type=finite_float, default=1.0,
        help=f"seconds per commanded pose ({CONTROL_DT_S:g} to {MAX_HOLD_S:g})",
    )  # fmt: skip
    args = parser.parse_args(argv)
    report.check_range(
        parser, "--hold", args.hold, CONTROL_DT_S, MAX_HOLD_S, unit="s",
        why=f"at least one {CONTROL_DT_S:g} s control period per pose",
    )  # fmt: skip
    hold_s = round(args.hold / CONTROL_DT_S) * CONTROL_DT_S
    start = time.perf_counter()
    series = run(hold_s)
    metrics = summarize(series, hold_s)
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    plot(series, args.out / "pose_demo.png", hold_s)
    path = report.write_metrics(args.out, metrics)
    report.print_summary(f"pose-demo ({args.out})", metrics)
    print(f"wrote {path} and {args.out / 'pose_demo.png'}")
    return metrics
