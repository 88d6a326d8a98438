"""Bounding with the impulse-scaled Bezier reference (paper III-C, Fig. 5) on the nonlinear SRB plant.

Table II "Sim. Bound" (T_st 0.1 s, T_sw 0.16 s, N = 6, T_pred 0.01 s, gamma 0.9, MPC at 100 Hz);
height, pitch and the stance-pair wrench follow :class:`rfmpc.bound_reference.BoundingPlan`
(notes section 4.3), forward motion a 1 m/s^2 ramp to the command (default 2.5 m/s). The run starts
on the plan's orbit as the authors' code does (z0, zdot0, theta0, theta_dot0). ``--code-params`` uses
the authors' code's bound instead (T_sw 0.18 s, N = 7, T_pred 0.02 s, its own weights).
The paper's claim: the motion converges to a periodic orbit and tracks 2.5 m/s.
"""

from __future__ import annotations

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


@dataclass(frozen=True)
class BoundSetup:
    """MPC parameters and gait timing of one bound."""

    config: MPCConfig
    stance_s: float
    swing_s: float


TABLE_II = BoundSetup(SIM_BOUND, 0.1, 0.16)
AUTHORS_CODE = BoundSetup(CODE_BOUND, 0.1, 0.18)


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
    """Velocity error over the last second; periodicity of the cycle-to-cycle (Poincare) map."""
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
    jumps = np.linalg.norm(np.diff(section, axis=0), axis=1) if len(ticks) > 1 else np.array([np.nan])
    return {
        "mean_vel_error_last_s_mps": float(error.mean()),
        "max_vel_error_last_s_mps": float(error.max()),
        "survived": bool(rollout.survived and rollout.t[-1] >= seconds - 0.011),
        "periodicity_max_section_jump": float(np.max(jumps)),
        "periodicity_note": "max norm of the change, cycle to cycle over the last second, of "
        "(pitch [rad], pitch rate [rad/s], z [m], z_dot [m/s], v_x [m/s]) at front touchdown",
        "mean_vx_last_s_mps": float(rollout.v[last, 0].mean()),
        "simulated_s": float(rollout.t[-1]),
        "qp_failures": int((~rollout.ok).sum()),
        "mpc_update_p50_ms": float(np.median(rollout.solve_ms)),
    }


def plot(rollout: Rollout, plan: BoundingPlan, out: Path) -> Path:
    """Fig. 5: phase portrait of pitch, forward velocity, height and vertical GRFs."""
    pitch, rate = pitch_of(rollout)
    fig = plt.figure(figsize=(11, 8))
    grid = fig.add_gridspec(3, 2)
    portrait = fig.add_subplot(grid[:, 0])
    late = rollout.t >= rollout.t[-1] - 1.0
    portrait.plot(pitch[~late], rate[~late], color="0.75", linewidth=0.8, label="transient")
    portrait.plot(pitch[late], rate[late], color="C0", linewidth=1.2, label="last second")
    cycle = np.linspace(0.0, plan.period_s, 400)
    theta_d, rate_d = plan.pitch(cycle)
    portrait.plot(theta_d, rate_d, "k--", linewidth=1, label="reference orbit")
    portrait.set_xlabel("pitch [rad]")
    portrait.set_ylabel("pitch rate [rad/s]")
    portrait.legend(fontsize=8)
    axes = [fig.add_subplot(grid[i, 1]) for i in range(3)]
    axes[0].plot(rollout.t, rollout.v[:, 0], label="v_x")
    axes[0].plot(rollout.t, rollout.v_d[:, 0], "--", label="desired")
    axes[0].set_ylabel("velocity [m/s]")
    axes[0].legend(fontsize=8)
    axes[1].plot(rollout.t, rollout.p[:, 2], label="z")
    axes[1].plot(rollout.t, rollout.p_d[:, 2], "--", label="desired")
    axes[1].set_ylabel("height [m]")
    report.plot_vertical_forces(axes[2], rollout.t, rollout.forces)
    axes[2].set_xlabel("time [s]")
    fig.suptitle("Bounding, RF-MPC on the SRB model (paper Fig. 5)")
    return report.save(fig, out / "bound.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments bound --out DIR [--vx V --seconds S --code-params]``."""
    parser = report.study_parser("bound", __doc__)
    parser.add_argument("--vx", type=float, default=2.5, help="forward velocity command [m/s]")
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated time [s]")
    parser.add_argument("--code-params", action="store_true", help="the authors' code's bound parameters")
    args = parser.parse_args(argv)
    if not args.seconds > 1.0:
        parser.error("--seconds must exceed 1 (metrics use the last second)")
    setup = AUTHORS_CODE if args.code_params else TABLE_II
    start = time.perf_counter()
    rollout, plan = simulate(setup, args.vx, args.seconds)
    metrics = metrics_of(rollout, plan, args.seconds)
    metrics["parameters"] = "authors' code" if args.code_params else "Table II Sim. Bound"
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    report.write_metrics(args.out, metrics)
    plot(rollout, plan, args.out)
    report.print_summary(f"bound ({args.out})", metrics)
    return metrics
