"""RF-MPC and EA-MPC tracking the backflip's plan on the SRB plant, through the singular pose.

``python -m experiments backflip-srb --stage-mm 80 --out DIR [--start-stage-mm H] [--mass-scale X]``
runs the cached plan of ``--stage-mm`` (:mod:`rfmpc.backflip`) on the nonlinear single-rigid-body
plant with both controllers and Table II's Exp. Backflip gains (N = 6, T_pred 0.02 s, gamma 0.8,
200 Hz, no pitch weight in the stage cost): the plan's forces as the MPC's feed-forward, the fixed
contact sequence (front pair on the stage, then the hind pair), from the start to the planned
touchdown (the landing itself needs the legs and an impedance controller: the multibody robot's
part). ``--start-stage-mm`` starts the robot from another stage height than the plan's (the paper's
perturbed trial: 130 mm with the 80 mm plan); ``--mass-scale`` scales the plant's mass and inertia
(the controllers keep the nominal model).

Writes ``backflip_srb.png`` (CoM height, pitch theta against log(R)^vee_y, kappa^-1(T_Theta) with its
0.1 line, the orientation error; phases shaded) and ``metrics.json`` per controller: ``survived``,
``min_kappa_inv``, ``max_eR_stance_rad``, ``max_ep_stance_m``, ``logR_y_monotonic``,
``pitch_monotonic``, ``touchdown_eR_rad`` and ``touchdown_ep_m`` (against the plan's touchdown
state), ``qp_failures``, ``mean_mpc_solve_ms``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from envs.srb_sim import SRBSimulator
from experiments import report
from experiments.closed_loop import Rollout, run
from rfmpc import so3
from rfmpc.backflip import (
    CACHED_STAGES_MM,
    PHASES,
    BackflipContacts,
    BackflipPlan,
    BackflipReference,
    body_state_at,
    cached_plan,
    feet_world,
    initial_pose,
)
from rfmpc.cli_args import finite_float
from rfmpc.config import EXP_BACKFLIP
from rfmpc.eampc import EAMPC
from rfmpc.euler import euler_rate_matrix, euler_zyx_from_rotation, inverse_condition_number
from rfmpc.locomotion import LocomotionController
from rfmpc.mpc import RFMPC
from rfmpc.robot import PANTHER, RobotParams
from rfmpc.srb import BodyState

CONTROLLERS = {"rfmpc": "RF-MPC", "eampc": "EA-MPC (full T_Theta^-1)"}
MASS_SCALE_RANGE = (0.5, 2.0)
PHASE_COLOURS = ("0.8", "0.92", "white")
MONOTONIC_SLACK_RAD = 1e-3
"""A signal counts as monotonic if it never turns back by more than this [rad]."""


def crashed(sim: SRBSimulator) -> bool:
    """The body is gone or its CoM is within 5 cm of the ground (upside down is the plan)."""
    return not sim.state.is_finite() or float(sim.state.p_com_world[2]) < 0.05


def start_state(plan: BackflipPlan, start_stage_m: float) -> tuple[BodyState, np.ndarray]:
    """The body at rest on a stage of ``start_stage_m`` and the four feet (the plan's own start
    when the heights agree)."""
    p, theta, front, hind = initial_pose(start_stage_m)
    state = dataclasses.replace(
        body_state_at(plan, 0.0), p_com_world=np.array([p[0], 0.0, p[1]]), R_world_from_body=so3.rot_y(theta)
    )
    feet = feet_world(plan)
    feet[:2, [0, 2]], feet[2:, [0, 2]] = front, hind
    return state, feet


def run_controller(
    name: str, plan: BackflipPlan, start_stage_m: float, plant: RobotParams
) -> tuple[Rollout, BodyState]:
    """One run from the start to the plan's touchdown: the per-tick log and the state at touchdown."""
    mpc = RFMPC(EXP_BACKFLIP, PANTHER) if name == "rfmpc" else EAMPC(EXP_BACKFLIP, PANTHER)
    controller = LocomotionController(mpc, BackflipContacts(plan), BackflipReference(plan), PANTHER)
    state, feet = start_state(plan, start_stage_m)
    sim = SRBSimulator(plant, state, feet, project_feet=False)
    rollout = run(controller, sim, float(plan.phase_end_s[2]), 1.0 / EXP_BACKFLIP.rate_hz, fall_check=crashed)
    return rollout, sim.state


def _monotonic_decreasing(values: np.ndarray) -> bool:
    return bool(np.all(values - np.minimum.accumulate(values) <= MONOTONIC_SLACK_RAD))


def kappa_inverse(rotations: np.ndarray) -> np.ndarray:
    """(K,) kappa^-1(T_Theta) (eq. 43) of each rotation."""
    return np.array(
        [inverse_condition_number(euler_rate_matrix(euler_zyx_from_rotation(r))) for r in rotations]
    )


def evaluate(rollout: Rollout, final: BodyState, plan: BackflipPlan) -> dict:
    """The Fig. 17 measures of one run (stance: the two stance phases), and the state ``final`` at
    the planned touchdown against the plan's."""
    e_r = np.linalg.norm(rollout.orientation_error(), axis=1)
    e_p = np.linalg.norm(rollout.p - rollout.p_d, axis=1)
    stance = rollout.t < plan.phase_end_s[1]
    log_y = so3.log_many(rollout.R)[:, 1]
    pitch = np.array([euler_zyx_from_rotation(r)[1] for r in rollout.R])
    touchdown = body_state_at(plan, float(plan.phase_end_s[2]))
    final_R, final_p = final.R_world_from_body, final.p_com_world
    return {
        "survived": rollout.survived,
        "min_kappa_inv": float(kappa_inverse(rollout.R).min()),
        "max_eR_stance_rad": float(e_r[stance].max()),
        "max_ep_stance_m": float(e_p[stance].max()),
        "logR_y_monotonic": _monotonic_decreasing(log_y),
        "pitch_monotonic": _monotonic_decreasing(pitch),
        "touchdown_eR_rad": float(np.linalg.norm(so3.log(touchdown.R_world_from_body.T @ final_R))),
        "touchdown_ep_m": float(np.linalg.norm(final_p - touchdown.p_com_world)),
        "qp_failures": int((~rollout.ok).sum()),
        "mean_mpc_solve_ms": float(np.mean(rollout.solve_ms)),
    }


def plot(runs: dict[str, Rollout], plan: BackflipPlan, metrics: dict, out: Path) -> Path:
    """Fig. 17 (a), (c), (d) on the SRB plant, and the orientation error."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True)
    dense = np.linspace(0.0, plan.t[-1], 400)
    states, _ = plan.sample(dense)
    axes[0, 0].plot(dense, states[:, 1], "k--", lw=1.0, label="plan")
    axes[0, 1].plot(dense, states[:, 2], "k--", lw=1.0, label="plan theta")
    for name, rollout in runs.items():
        label = CONTROLLERS[name]
        (line,) = axes[0, 0].plot(rollout.t, rollout.p[:, 2], label=label)
        colour = line.get_color()
        pitch = np.array([euler_zyx_from_rotation(r)[1] for r in rollout.R])
        axes[0, 1].plot(
            rollout.t, so3.log_many(rollout.R)[:, 1], color=colour, label=f"{label}: log(R)^vee_y"
        )
        axes[0, 1].plot(rollout.t, pitch, ":", color=colour, label=f"{label}: Euler pitch theta")
        axes[1, 0].semilogy(rollout.t, np.maximum(kappa_inverse(rollout.R), 1e-4), color=colour, label=label)
        axes[1, 1].plot(
            rollout.t, np.linalg.norm(rollout.orientation_error(), axis=1), color=colour, label=label
        )
    axes[1, 0].axhline(0.1, color="tab:red", ls="--", lw=1.0, label="kappa^-1 = 0.1")
    axes[0, 0].set_ylabel("CoM height [m]")
    axes[0, 1].set_ylabel("[rad]")
    axes[1, 0].set_ylabel("kappa^-1(T_Theta)")
    axes[1, 1].set_ylabel("|log(R_d^T R)| [rad]")
    for ax in axes.ravel():
        start = 0.0
        for end, name, colour in zip(plan.phase_end_s, PHASES, PHASE_COLOURS):
            ax.axvspan(start, end, color=colour, zorder=0, label=name)
            start = end
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(
        f"backflip on the SRB plant: plan for {metrics['stage_mm']} mm, "
        f"start on {metrics['start_stage_mm']} mm, mass x{metrics['mass_scale']:g}"
    )
    return report.save(fig, out / "backflip_srb.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments backflip-srb --stage-mm H --out DIR [--start-stage-mm H2]
    [--mass-scale X]``."""
    parser = report.study_parser("backflip-srb", __doc__)
    parser.add_argument(
        "--stage-mm", type=int, default=80, help=f"the plan's stage [mm] (cached: {CACHED_STAGES_MM})"
    )
    parser.add_argument("--start-stage-mm", type=int, default=None, help="the stage the robot starts on [mm]")
    parser.add_argument(
        "--mass-scale", type=finite_float, default=1.0, help="factor on the plant's mass and inertia"
    )
    args = parser.parse_args(argv)
    if args.stage_mm not in CACHED_STAGES_MM:
        parser.error(f"--stage-mm must be one of the cached plans {CACHED_STAGES_MM}, got {args.stage_mm}")
    start_mm = args.stage_mm if args.start_stage_mm is None else args.start_stage_mm
    if not 0 <= start_mm <= 200:
        parser.error(f"--start-stage-mm must be in [0, 200] mm, got {start_mm}")
    low, high = MASS_SCALE_RANGE
    if not low <= args.mass_scale <= high:
        parser.error(f"--mass-scale must be in [{low:g}, {high:g}], got {args.mass_scale:g}")
    started = time.perf_counter()
    plan = cached_plan(args.stage_mm)
    plant = dataclasses.replace(
        PANTHER, mass_kg=PANTHER.mass_kg * args.mass_scale,
        inertia_body=tuple(args.mass_scale * i for i in PANTHER.inertia_body),
    )  # fmt: skip
    results = {name: run_controller(name, plan, start_mm / 1000.0, plant) for name in CONTROLLERS}
    metrics: dict = {name: evaluate(rollout, final, plan) for name, (rollout, final) in results.items()}
    runs = {name: rollout for name, (rollout, _) in results.items()}
    metrics.update(stage_mm=args.stage_mm, start_stage_mm=start_mm, mass_scale=args.mass_scale)
    metrics["wall_s"] = round(time.perf_counter() - started, 2)
    plot(runs, plan, metrics, args.out)
    report.write_metrics(args.out, metrics)
    report.print_summary(f"backflip-srb ({args.out})", {name: metrics[name] for name in CONTROLLERS})
    return metrics
