"""Bounding with the impulse-scaled Bezier reference (paper III-C, Fig. 5) on the nonlinear SRB plant.

Table II "Sim. Bound" (T_st 0.1 s, T_sw 0.16 s, N = 6, T_pred 0.01 s, gamma 0.9, MPC at 100 Hz);
height, pitch and the stance-pair wrench follow :class:`rfmpc.bound_reference.BoundingPlan` (a
Bezier stance-force profile scaled so that each stance's impulse carries the body through the
flight to the same touchdown state; docs/theory.md derives it), forward motion a 1 m/s^2 ramp to
the command (default 2.5 m/s). The run starts on the plan's orbit as the authors' code does (z0,
zdot0, theta0, theta_dot0). ``--code-params`` uses the authors' code's bound instead (T_sw 0.18 s,
N = 7, T_pred 0.02 s, its own weights). The paper's claim: the motion converges to a periodic orbit
and tracks 2.5 m/s.

The speed is limited to what Panther's legs can step: during a stance of T_st the hip moves
|v_x| T_st over its foot, which must fit the leg's horizontal span 2 sqrt((l1 + l2)^2 - z0^2)
(0.39 m at z0 = 0.2 m), so |v_x| <= 3.9 m/s for the 0.1 s stance. The SRB plant itself does not
limit the legs; there the Table II bound still converged at 4 m/s, no longer at 5 m/s and fell at
6 m/s (measured). Inside the limit a run can still fall or stop being periodic (the authors' code's
parameters do at 2.5 m/s and above); ``survived`` and ``periodicity_max_section_jump`` say so.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from envs.loops import Disturbance
from envs.srb_sim import SRBSimulator
from experiments import report
from experiments.closed_loop import Rollout, run
from rfmpc.bound_reference import BoundingPlan
from rfmpc.cli_args import finite_float
from rfmpc.config import CODE_BOUND, SIM_BOUND, Linearization, MPCConfig
from rfmpc.foothold import CODE_FOOTHOLD_GAIN
from rfmpc.gait import GaitParams, GaitSchedule
from rfmpc.locomotion import LocomotionController
from rfmpc.mpc import RFMPC
from rfmpc.reference import PlanarCommand
from rfmpc.reference_sources import BoundingReference
from rfmpc.robot import PANTHER
from rfmpc.so3 import rot_y
from rfmpc.srb import BodyState

ACCEL_MPS2 = 1.0
SWING_HEIGHT_M = 0.09  # the code's bound swing apex (~0.094 m)
PERIODIC_JUMP = 0.1
"""A bound counts as periodic when its largest cycle-to-cycle section change is below this."""


@dataclass(frozen=True)
class BoundSetup:
    """MPC parameters and gait timing of one bound."""

    config: MPCConfig
    stance_s: float
    swing_s: float


TABLE_II = BoundSetup(SIM_BOUND, 0.1, 0.16)
AUTHORS_CODE = BoundSetup(CODE_BOUND, 0.1, 0.18)


def leg_span_m(robot=PANTHER) -> float:
    """Horizontal span a foot can cover under its hip at the nominal height, 2 sqrt(l^2 - z0^2) [m]."""
    reach = robot.thigh_length_m + robot.shank_length_m
    return 2.0 * math.sqrt(reach**2 - robot.nominal_height_m**2)


def max_speed_mps(setup: BoundSetup) -> float:
    """The largest |v_x| whose stance sweep |v_x| T_st fits the leg span [m/s]."""
    return leg_span_m() / setup.stance_s


def speed_problem(vx: float, setup: BoundSetup) -> str | None:
    """Why the bound cannot run at ``vx``, or None."""
    limit = max_speed_mps(setup)
    if abs(vx) <= limit:
        return None
    return (
        f"--vx must be in [-{limit:.3g}, {limit:.3g}] m/s, got {vx:g}: a {setup.stance_s:g} s stance at "
        f"|vx| sweeps the hip {abs(vx) * setup.stance_s:.3g} m over its foot, beyond the "
        f"{leg_span_m():.3g} m horizontal span of Panther's legs at the nominal height"
    )


def ramp_end_s(vx: float) -> float:
    """When the forward reference reaches the command [s]."""
    return abs(vx) / ACCEL_MPS2


def simulate(
    setup: BoundSetup,
    vx: float,
    seconds: float,
    linearization: Linearization = Linearization.OPERATING_POINT,
    disturbance: Disturbance | None = None,
) -> tuple[Rollout, BoundingPlan]:
    """The closed-loop bound."""
    robot = PANTHER
    plan = BoundingPlan.from_timing(setup.stance_s, setup.swing_s, robot)
    gait = GaitSchedule(GaitParams("bound", setup.stance_s, setup.swing_s, (0.0, 0.0, 0.5, 0.5)))
    config = replace(setup.config, linearization=linearization)
    reference = BoundingReference(plan, robot, PlanarCommand(vx=vx), accel_mps2=ACCEL_MPS2)
    mpc = RFMPC(config, robot)
    controller = LocomotionController(mpc, gait, reference, robot, CODE_FOOTHOLD_GAIN, SWING_HEIGHT_M)
    start = BodyState(
        p_com_world=np.array([0.0, 0.0, plan.z0]),
        v_com_world=np.array([0.0, 0.0, plan.zdot0]),
        R_world_from_body=rot_y(plan.theta0),
        omega_body=np.array([0.0, plan.theta_dot0, 0.0]),
    )
    sim = SRBSimulator(robot, start, robot.nominal_feet_world())
    return run(controller, sim, seconds, 1.0 / config.rate_hz, disturbance), plan


def pitch_of(rollout: Rollout) -> tuple[np.ndarray, np.ndarray]:
    """(K,) pitch angle [rad] and body pitch rate [rad/s]."""
    pitch = np.arcsin(np.clip(-rollout.R[:, 2, 0], -1.0, 1.0))
    return pitch, rollout.omega[:, 1]


def metrics_of(rollout: Rollout, plan: BoundingPlan, seconds: float) -> dict:
    """Velocity error over the last second; periodicity of the cycle-to-cycle (Poincare) map
    (None where the last second holds fewer than two cycle starts, as in a run that fell early)."""
    last = rollout.t >= rollout.t[-1] - 1.0 + 1e-9
    error = np.abs(rollout.v[last, 0] - rollout.v_d[last, 0])
    pitch, rate = pitch_of(rollout)
    # Poincare section: the state at the start of each front stance (cycle time 0).
    period = plan.period_s
    starts = np.arange(0.0, rollout.t[-1] + 1e-9, period)
    ticks = [int(np.argmin(np.abs(rollout.t - s))) for s in starts if rollout.t[-1] - s < 1.0 + 1e-9]
    section = np.stack(
        [pitch[ticks], rate[ticks], rollout.p[ticks, 2], rollout.v[ticks, 2], rollout.v[ticks, 0]], 1
    )
    jump = float(np.linalg.norm(np.diff(section, axis=0), axis=1).max()) if len(ticks) > 1 else None
    return {
        "mean_vel_error_last_s_mps": float(error.mean()),
        "max_vel_error_last_s_mps": float(error.max()),
        "survived": bool(rollout.survived),
        "periodicity_max_section_jump": jump,
        "periodic": bool(rollout.survived and jump is not None and jump < PERIODIC_JUMP),
        "periodicity_note": "max norm of the change, cycle to cycle over the last second, of "
        "(pitch [rad], pitch rate [rad/s], z [m], z_dot [m/s], v_x [m/s]) at front touchdown",
        "mean_vx_last_s_mps": float(rollout.v[last, 0].mean()),
        "fell_at_s": rollout.fell_at_s,
        "simulated_s": float(rollout.end_s),
        "qp_failures": int((~rollout.ok).sum()),
        "mpc_update_p50_ms": float(np.median(rollout.solve_ms)),
    }


def plot(rollout: Rollout, plan: BoundingPlan, out: Path, title: str) -> Path:
    """Fig. 5: phase portrait of pitch, forward velocity, height and vertical GRFs."""
    pitch, rate = pitch_of(rollout)
    fig = plt.figure(figsize=(12, 8))
    grid = fig.add_gridspec(3, 2)
    portrait = fig.add_subplot(grid[:, 0])
    late = rollout.t >= rollout.t[-1] - 1.0
    portrait.plot(pitch[~late], rate[~late], color="0.75", linewidth=0.8, label="transient")
    portrait.plot(pitch[late], rate[late], color="C0", linewidth=1.2, label="last second")
    cycle = np.linspace(0.0, plan.period_s, 400)
    theta_d, rate_d = plan.pitch(cycle)
    portrait.plot(theta_d, rate_d, "k--", linewidth=1, label="reference orbit (BoundingPlan)")
    portrait.set_xlabel("pitch [rad]")
    portrait.set_ylabel("pitch rate [rad/s]")
    portrait.legend(fontsize=8)
    axes = [fig.add_subplot(grid[i, 1]) for i in range(3)]
    axes[0].plot(rollout.t, rollout.v[:, 0], label="v_x")
    axes[0].plot(rollout.t, rollout.v_d[:, 0], "--", label="v_x reference")
    axes[0].set_ylabel("velocity [m/s]")
    axes[1].plot(rollout.t, rollout.p[:, 2], label="z")
    axes[1].plot(rollout.t, rollout.p_d[:, 2], "--", label="z reference")
    axes[1].set_ylabel("height [m]")
    report.plot_vertical_forces(axes[2], rollout.t, rollout.forces)
    report.mark_fall(axes, rollout.fell_at_s)
    for ax in axes:
        ax.axvspan(rollout.t[-1] - 1.0, rollout.t[-1], color="C0", alpha=0.06, label="last second (metrics)")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[2].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    return report.save(fig, out / "bound.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments bound --out DIR [--vx V --seconds S --code-params]``."""
    parser = report.study_parser("bound", __doc__)
    parser.add_argument(
        "--vx", type=finite_float, default=2.5,
        help=f"forward velocity command [m/s] (|vx| <= {max_speed_mps(TABLE_II):.3g})",
    )  # fmt: skip
    parser.add_argument(
        "--seconds", type=finite_float, default=5.0,
        help=f"simulated time [s] (> 1, <= {report.MAX_RUN_S:g}; the metrics use the last second)",
    )  # fmt: skip
    parser.add_argument("--code-params", action="store_true", help="the authors' code's bound parameters")
    args = parser.parse_args(argv)
    setup = AUTHORS_CODE if args.code_params else TABLE_II
    problem = speed_problem(args.vx, setup)
    if problem is not None:
        parser.error(problem)
    report.check_range(
        parser, "--seconds", args.seconds, 1.0, report.MAX_RUN_S, low_open=True, unit="s",
        why="the metrics use the last second",
    )  # fmt: skip
    start = time.perf_counter()
    rollout, plan = simulate(setup, args.vx, args.seconds)
    metrics = metrics_of(rollout, plan, args.seconds)
    metrics["ramp_end_s"] = ramp_end_s(args.vx)
    metrics["parameters"] = "authors' code" if args.code_params else "Table II Sim. Bound"
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    verdict = "survived" if rollout.survived else f"fell at {rollout.fell_at_s:.2f} s"
    if rollout.survived:
        jump = metrics["periodicity_max_section_jump"]
        verdict += ", periodic" if metrics["periodic"] else f", not periodic (section jump {jump:.3g})"
    title = (
        f"bound: bounding, RF-MPC on the SRB model (paper Fig. 5), {metrics['parameters']} parameters\n"
        f"command vx {args.vx:g} m/s (ramp {ACCEL_MPS2:g} m/s^2), T_st {setup.stance_s:g} s, T_sw "
        f"{setup.swing_s:g} s; {rollout.end_s:.2f} s simulated, {verdict}"
    )
    plot(rollout, plan, args.out, title)
    report.write_metrics(args.out, metrics)
    report.print_summary(f"bound ({args.out})", metrics)
    return metrics
