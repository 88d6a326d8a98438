"""Walking trot from standstill (paper III-B, Fig. 4) on the nonlinear SRB plant.

Table II "Sim. TrotWalk" (T_st 0.3 s, T_sw 0.15 s, N = 6, T_pred 0.08 s, MPC at 100 Hz); the
reference ramps at 0.5 m/s^2 to the command (default 0.5 m/s forward) with eq. 46 forces; swing
feet land on the capture-point footholds of eq. 50 with the paper's gain k = 0.5 (0.15 m clip, as
in the authors' code). The authors' code has k = 0.8; with swing feet that land on their
footholds (rfmpc.swing) it overshoots (0.107 m/s, 0.024 rad), while k = 0.5 gives 0.059 m/s,
0.016 rad and k = 0.6 0.064 m/s, 0.012 rad (measured). The paper's claim: after the ramp the
velocity stays within +-0.1 m/s of the reference and the orientation within +-0.02 rad.

Commands are limited to what the gait and the foothold gains can step: at steady state eq. 50
places each foot k T_st v_d + sqrt(z0 / g) (omega x r_hip) from its hip, and that step must fit
the 0.15 m clip (per axis walking straight, in any direction while turning, since a turning body
meets the clip at every heading). That is |vx|, |vy| <= 1.0 m/s walking straight and |yaw rate|
<= 5.9 rad/s turning in place. Every command tried within it survived on this plant (from
0.8 m/s on, the orientation deviation exceeds the paper's bound); beyond it the deviations keep
growing and the robot falls from about 1.5 m/s forward, 1.3 m/s sideways and 8 rad/s in place
(measured). The yaw rate ramps at 1 rad/s^2; the metrics are taken once both ramps have reached
the command.
"""

from __future__ import annotations

import inspect
import math
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from envs.srb_sim import SRBSimulator
from experiments import report
from experiments.closed_loop import Rollout, run
from rfmpc.cli_args import finite_float
from rfmpc.config import SIM_TROT_WALK
from rfmpc.foothold import PAPER_FOOTHOLD_GAIN, capture_point_footholds
from rfmpc.gait import WALKING_TROT, GaitSchedule
from rfmpc.locomotion import LocomotionController
from rfmpc.mpc import RFMPC
from rfmpc.reference import PlanarCommand, VelocityRampReference
from rfmpc.reference_sources import RampReference
from rfmpc.robot import GRAVITY_MPS2, PANTHER
from rfmpc.srb import BodyState

CONTROL_DT_S = 1.0 / SIM_TROT_WALK.rate_hz
ACCEL_MPS2 = 0.5
YAW_ACCEL_RADPS2 = 1.0
SETTLE_S = 3.0
"""Default run length after the ramps [s] (4 s in all at the default 0.5 m/s)."""
VELOCITY_BOUND_MPS = 0.1
ORIENTATION_BOUND_RAD = 0.02
FOOTHOLD_CLIP_M = inspect.signature(capture_point_footholds).parameters["max_step_m"].default
"""The per-axis clip of the eq. 50 step (the default of :func:`rfmpc.foothold.capture_point_footholds`)."""


def _capture_s() -> float:
    return math.sqrt(PANTHER.nominal_height_m / GRAVITY_MPS2)


def foothold_step_m(command: PlanarCommand) -> float:
    """The largest steady-state eq. 50 step of any leg for ``command`` [m], as the clip meets it:
    per axis walking straight (the heading stays 0), as a length while turning (every heading)."""
    feedforward = PAPER_FOOTHOLD_GAIN * WALKING_TROT.stance_s * np.array([command.vx, command.vy])
    largest = 0.0
    for rx, ry, _ in PANTHER.shoulder_positions_body:
        step = feedforward + _capture_s() * command.yaw_rate * np.array([-ry, rx])
        size = np.linalg.norm(step) if command.yaw_rate != 0.0 else np.abs(step).max()
        largest = max(largest, float(size))
    return largest


def command_limits() -> tuple[float, float]:
    """The largest |vx| (= |vy|) walking straight [m/s] and |yaw rate| in place [rad/s]."""
    speed = FOOTHOLD_CLIP_M / (PAPER_FOOTHOLD_GAIN * WALKING_TROT.stance_s)
    hip = float(np.linalg.norm(PANTHER.shoulder_positions_body[:, :2], axis=1).max())
    return speed, FOOTHOLD_CLIP_M / (_capture_s() * hip)


def reach_problem(command: PlanarCommand) -> str | None:
    """Why the walking trot cannot follow ``command``, or None."""
    step = foothold_step_m(command)
    if step <= FOOTHOLD_CLIP_M + 1e-12:
        return None
    speed, yaw_rate = command_limits()
    return (
        f"--vx {command.vx:g} --vy {command.vy:g} --yaw-rate {command.yaw_rate:g} is beyond the walking "
        f"trot: it needs an eq. 50 foothold step of {step:.3g} m, more than the {FOOTHOLD_CLIP_M:g} m clip "
        f"(T_st {WALKING_TROT.stance_s:g} s, k = {PAPER_FOOTHOLD_GAIN:g}); limits: |vx|, |vy| <= "
        f"{speed:.3g} m/s walking straight, |yaw-rate| <= {yaw_rate:.3g} rad/s in place, less when combined"
    )


def simulate(command: PlanarCommand, duration_s: float) -> Rollout:
    """The closed-loop trot."""
    robot = PANTHER
    ramp = VelocityRampReference(robot, command, accel_mps2=ACCEL_MPS2, yaw_accel_radps2=YAW_ACCEL_RADPS2)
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
    """When the reference reaches the command, velocity and yaw rate [s]."""
    return float(max(np.hypot(command.vx, command.vy) / ACCEL_MPS2, abs(command.yaw_rate) / YAW_ACCEL_RADPS2))


def metrics_of(rollout: Rollout, command: PlanarCommand) -> dict:
    """Deviations after the ramp (x-y velocity; all orientation components), and whether the run
    survived. A run that fell before the ramp ended has no such ticks: its deviations are then
    taken over the whole run, as ``deviation_window_s`` says."""
    ramp_end = ramp_end_s(command)
    after = rollout.t >= ramp_end
    if not after.any():
        after = np.ones_like(rollout.t, dtype=bool)
    velocity_error = np.abs(rollout.v[after, :2] - rollout.v_d[after, :2])
    orientation_error = np.abs(rollout.orientation_error()[after])
    max_vel, max_orient = float(velocity_error.max()), float(orientation_error.max())
    return {
        "max_vel_dev_mps": max_vel,
        "max_orient_dev_rad": max_orient,
        "survived": bool(rollout.survived),
        "within_paper_bounds": bool(
            rollout.survived and max_vel <= VELOCITY_BOUND_MPS and max_orient <= ORIENTATION_BOUND_RAD
        ),
        "mean_abs_vel_dev_mps": float(velocity_error.mean()),
        "deviation_window_s": [float(rollout.t[after][0]), float(rollout.end_s)],
        "ramp_end_s": ramp_end,
        "fell_at_s": rollout.fell_at_s,
        "simulated_s": float(rollout.end_s),
        "qp_failures": int((~rollout.ok).sum()),
        "mpc_update_p50_ms": float(np.median(rollout.solve_ms)),
    }


def plot(rollout: Rollout, command: PlanarCommand, out: Path) -> Path:
    """Fig. 4: CoM velocity, orientation as log(R_d^T R)^vee, vertical GRFs, with the paper's bounds."""
    fig, axes = plt.subplots(3, 1, figsize=(10.5, 8.5), sharex=True)
    t = rollout.t
    ramp_end = ramp_end_s(command)
    after = t >= ramp_end
    for j, name in enumerate("xyz"):
        (line,) = axes[0].plot(t, rollout.v[:, j], label=f"v_{name}")
        axes[0].plot(t, rollout.v_d[:, j], "--", color=line.get_color(), linewidth=1)
        if j < 2 and after.any():
            reference = rollout.v_d[after, j]
            axes[0].fill_between(
                t[after], reference - VELOCITY_BOUND_MPS, reference + VELOCITY_BOUND_MPS,
                color=line.get_color(), alpha=0.12, linewidth=0,
            )  # fmt: skip
    axes[0].plot([], [], "k--", linewidth=1, label="reference (dashed,\nsame colour)")
    axes[0].fill_between(
        [], [], [], color="0.5", alpha=0.25, label="paper's claim: v_x, v_y\nwithin +-0.1 m/s of the\n"
        "reference after the ramp",
    )  # fmt: skip
    axes[0].set_ylabel("CoM velocity [m/s]")
    rotvec = rollout.orientation_error()
    for j, name in enumerate("xyz"):
        axes[1].plot(t, rotvec[:, j], label=f"log(R_d^T R)$^\\vee_{name}$")
    for sign in (1.0, -1.0):
        axes[1].axhline(
            sign * ORIENTATION_BOUND_RAD, color="gray", linestyle=":", linewidth=1,
            label="paper's claim: every\ncomponent within\n+-0.02 rad after the ramp" if sign > 0 else None,
        )  # fmt: skip
    axes[1].set_ylabel("orientation error [rad]")
    report.plot_vertical_forces(axes[2], t, rollout.forces)
    for ax in axes:
        ax.axvline(
            ramp_end, color="k", linestyle=(0, (1, 3)), linewidth=1, label=f"ramp ends ({ramp_end:.2f} s)"
        )
    report.mark_fall(axes, rollout.fell_at_s)
    for ax in axes:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[2].set_xlabel("time [s]")
    verdict = "survived" if rollout.survived else f"fell at {rollout.fell_at_s:.2f} s"
    fig.suptitle(
        f"trot: walking trot, RF-MPC on the SRB model (paper Fig. 4), Table II Sim. TrotWalk, k = "
        f"{PAPER_FOOTHOLD_GAIN:g}\ncommand vx {command.vx:g} m/s, vy {command.vy:g} m/s, yaw rate "
        f"{command.yaw_rate:g} rad/s; {rollout.end_s:.2f} s simulated, {verdict}",
        fontsize=10,
    )
    return report.save(fig, out / "trot.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments trot --out DIR [--vx --vy --yaw-rate --seconds]``."""
    parser = report.study_parser("trot", __doc__)
    speed, yaw_rate = command_limits()
    parser.add_argument(
        "--vx", type=finite_float, default=0.5,
        help=f"forward velocity command [m/s] (|vx| <= {speed:.3g} walking straight)",
    )  # fmt: skip
    parser.add_argument(
        "--vy", type=finite_float, default=0.0,
        help=f"lateral velocity command [m/s] (|vy| <= {speed:.3g} walking straight)",
    )  # fmt: skip
    parser.add_argument(
        "--yaw-rate", type=finite_float, default=0.0,
        help=f"yaw-rate command [rad/s] (|yaw-rate| <= {yaw_rate:.3g} in place)",
    )  # fmt: skip
    parser.add_argument(
        "--seconds", type=finite_float, default=None,
        help=f"simulated time [s]; must exceed the ramp to the command (default: the ramp + {SETTLE_S:g} s)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    command = PlanarCommand(args.vx, args.vy, args.yaw_rate)
    problem = reach_problem(command)
    if problem is not None:
        parser.error(problem)
    ramp_end = ramp_end_s(command)
    seconds = ramp_end + SETTLE_S if args.seconds is None else args.seconds
    report.check_range(
        parser, "--seconds", seconds, ramp_end + CONTROL_DT_S, report.MAX_RUN_S, unit="s",
        why=f"the metrics are taken after the ramp to the command, which ends at {ramp_end:g} s, "
        f"and need one {CONTROL_DT_S:g} s control period after it",
    )  # fmt: skip
    start = time.perf_counter()
    rollout = simulate(command, seconds)
    metrics = metrics_of(rollout, command)
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    plot(rollout, command, args.out)
    report.write_metrics(args.out, metrics)
    report.print_summary(f"trot ({args.out})", metrics)
    return metrics
