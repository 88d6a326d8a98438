"""The backflip's plan (paper III-F4): the sagittal SRB trajectory optimisation, plotted.

``python -m experiments backflip-plan --stage-mm 80 --out DIR [--reoptimize]`` loads the package's
plan for the stage height (cached for 50, 80, 100, 130 and 150 mm) or, with ``--reoptimize`` or for
another height, solves it with IPOPT (needs CasADi: ``.[trajopt]``). It writes ``backflip_plan.png``
(stick-figure snapshots over the ground and the stage, the CoM path, the pitch against the upright
pose with kappa^-1 of the Euler-angle map, and the pair forces, phases shaded), the plan as
``backflip_plan.json`` and ``metrics.json``: the problem's size (the paper's: 272 variables, 366
constraints), IPOPT's status, iterations and solve time, the phase ends, when the body passes
upright, the smallest kappa^-1, the apex, the peak forces and the landing state.
"""

from __future__ import annotations

import importlib.util
import math
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from experiments import report
from rfmpc.backflip import (
    BODY_HALF_HEIGHT_M,
    BODY_HALF_LENGTH_M,
    CACHED_STAGES_MM,
    PHASES,
    BackflipPlan,
    BackflipSpec,
    cached_plan,
    hip_positions,
    plan_residual,
)
from rfmpc.euler import euler_rate_matrix, euler_zyx_from_rotation, inverse_condition_number
from rfmpc.so3 import rot_y

STAGE_MM_RANGE = (0, 200)
"""Stage heights the study accepts [mm]."""
SNAPSHOTS = 9
PHASE_COLOURS = ("0.8", "0.92", "white")


def kappa_inverse(theta: np.ndarray) -> np.ndarray:
    """(n,) kappa^-1(T_Theta) (eq. 43) of the pitch-only rotations R_y(theta)."""
    return np.array(
        [inverse_condition_number(euler_rate_matrix(euler_zyx_from_rotation(rot_y(a)))) for a in theta]
    )


def plan_for(stage_mm: int, reoptimize: bool) -> tuple[BackflipPlan, str]:
    """The plan and where it came from ("cache" or "solved")."""
    if not reoptimize and stage_mm in CACHED_STAGES_MM:
        return cached_plan(stage_mm), "cache"
    from rfmpc.backflip_trajopt import solve_backflip

    return solve_backflip(BackflipSpec(stage_m=stage_mm / 1000.0)), "solved"


def plan_metrics(plan: BackflipPlan, source: str) -> dict:
    """What the plan is: its size and solve, its timing, the singular pose, forces and landing."""
    t = np.linspace(plan.t[0], plan.t[-1], 1001)
    states, _ = plan.sample(t)
    theta = states[:, 2]
    upright = np.flatnonzero(theta <= -0.5 * math.pi)
    kappa = kappa_inverse(theta)
    end = plan.states[-1]
    return {
        "stage_mm": round(1000 * plan.stage_m, 1),
        "source": source,
        "variables": plan.variables,
        "constraints": plan.constraints,
        "ipopt_status": plan.status,
        "ipopt_iterations": plan.iterations,
        "solve_time_s": round(plan.solve_time_s, 3),
        "collocation_residual": plan_residual(plan),
        "phase_end_s": [round(float(x), 4) for x in plan.phase_end_s],
        "upright_at_s": round(float(t[upright[0]]), 4) if upright.size else None,
        "min_kappa_inv": float(kappa.min()),
        "apex_height_m": round(float(states[:, 1].max()), 4),
        "peak_front_pair_fz_N": round(float(plan.forces[:, 1].max()), 2),
        "peak_hind_pair_fz_N": round(float(plan.forces[:, 3].max()), 2),
        "landing": {
            "height_m": round(float(end[1]), 4),
            "pitch_rad": round(float(end[2]), 4),
            "vz_mps": round(float(end[4]), 3),
            "pitch_rate_radps": round(float(end[5]), 3),
        },
    }


def _body_outline(p: np.ndarray, theta: float) -> np.ndarray:
    corners = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1], [1, 1]]) * [
        BODY_HALF_LENGTH_M,
        BODY_HALF_HEIGHT_M,
    ]
    c, s = math.cos(theta), math.sin(theta)
    return p + corners @ np.array([[c, -s], [s, c]])  # body (x, z) to {S}: x_w = c x + s z, z_w = -s x + c z


def plot(plan: BackflipPlan, metrics: dict, out: Path) -> Path:
    """Snapshots, CoM path, pitch with kappa^-1, and forces."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    snap = axes[0, 0]
    stage_x = plan.front_foot[0] - 0.04
    snap.fill_between(
        [stage_x, stage_x + 0.4], 0.0, plan.stage_m, color="0.7", label=f"stage {metrics['stage_mm']:g} mm"
    )
    snap.axhline(0.0, color="k", lw=1.0, label="ground")
    times = np.linspace(plan.t[0], plan.t[-1], SNAPSHOTS)
    states, _ = plan.sample(times)
    colours = plt.cm.viridis(np.linspace(0.0, 1.0, SNAPSHOTS))
    for k, (time_s, state, colour) in enumerate(zip(times, states, colours)):
        outline = _body_outline(state[:2], state[2])
        snap.plot(
            outline[:, 0],
            outline[:, 1],
            color=colour,
            lw=1.5,
            label=f"t = {time_s:.2f} s" if k % 2 == 0 else None,
        )
        phase = int(plan.phase_at(time_s - 1e-9))
        front_hip, hind_hip = hip_positions(state[:2], state[2])
        for foot, hip, on in (
            (plan.front_foot, front_hip, phase == 0),
            (plan.hind_foot, hind_hip, phase <= 1),
        ):
            if on:
                snap.plot([hip[0], foot[0]], [hip[1], foot[1]], color=colour, lw=1.0)
    snap.set_aspect("equal")
    snap.set_xlabel("x [m]")
    snap.set_ylabel("z [m]")
    snap.set_title("snapshots (body box; lines: stance legs, hip to foot)")
    dense = np.linspace(plan.t[0], plan.t[-1], 500)
    states, forces = plan.sample(dense)
    axes[0, 1].plot(states[:, 0], states[:, 1], label="CoM path")
    axes[0, 1].plot(*plan.states[:, :2].T, ".", ms=4, label="collocation knots")
    axes[0, 1].set_xlabel("x [m]")
    axes[0, 1].set_ylabel("z [m]")
    axes[0, 1].set_title("CoM")
    pitch = axes[1, 0]
    pitch.plot(dense, states[:, 2], label="pitch theta [rad]")
    pitch.axhline(
        -0.5 * math.pi, color="tab:red", ls="--", lw=1.0, label="upright (theta = -pi/2, Euler-singular)"
    )
    pitch.axhline(-math.pi, color="k", ls=":", lw=1.0, label="upside down (theta = -pi)")
    kappa = pitch.twinx()
    kappa.semilogy(dense, np.maximum(kappa_inverse(states[:, 2]), 1e-4), color="tab:purple", lw=1.0)
    kappa.axhline(0.1, color="tab:purple", ls="--", lw=0.8)
    kappa.set_ylabel("kappa^-1(T_Theta)", color="tab:purple")
    pitch.plot([], [], color="tab:purple", lw=1.0, label="kappa^-1(T_Theta) (right axis)")
    pitch.plot([], [], color="tab:purple", ls="--", lw=0.8, label="kappa^-1 = 0.1")
    pitch.set_ylabel("theta [rad]")
    pitch.set_title("pitch and the Euler singularity")
    force = axes[1, 1]
    for column, label in (
        (1, "front pair f_z"),
        (0, "front pair f_x"),
        (3, "hind pair f_z"),
        (2, "hind pair f_x"),
    ):
        force.plot(dense, forces[:, column], label=label)
    force.set_ylabel("force [N]")
    force.set_title("pair forces ({S})")
    for ax in (pitch, force):
        start = 0.0
        for end, name, colour in zip(plan.phase_end_s, PHASES, PHASE_COLOURS):
            ax.axvspan(start, end, color=colour, zorder=0, label=name)
            start = end
        ax.set_xlabel("time [s]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    fig.suptitle(
        f"backflip plan, {metrics['stage_mm']:g} mm stage: {metrics['variables']} variables, "
        f"{metrics['constraints']} constraints, IPOPT {metrics['ipopt_status']} ({metrics['source']})"
    )
    return report.save(fig, out / "backflip_plan.png")


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments backflip-plan --stage-mm H --out DIR [--reoptimize]``."""
    parser = report.study_parser("backflip-plan", __doc__)
    parser.add_argument("--stage-mm", type=int, default=80, help="stage height under the front feet [mm]")
    parser.add_argument("--reoptimize", action="store_true", help="solve the TO again instead of the cache")
    args = parser.parse_args(argv)
    low, high = STAGE_MM_RANGE
    if not low <= args.stage_mm <= high:
        parser.error(f"--stage-mm must be in [{low}, {high}] mm, got {args.stage_mm}")
    needs_solver = args.reoptimize or args.stage_mm not in CACHED_STAGES_MM
    if needs_solver and importlib.util.find_spec("casadi") is None:
        why = (
            "--reoptimize"
            if args.reoptimize
            else f"a {args.stage_mm} mm stage (cached: {CACHED_STAGES_MM} mm)"
        )
        parser.error(f"{why} needs CasADi: pip install -c constraints.txt -e '.[trajopt]'")
    start = time.perf_counter()
    plan, source = plan_for(args.stage_mm, args.reoptimize)
    metrics = plan_metrics(plan, source)
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    args.out.mkdir(parents=True, exist_ok=True)
    plot(plan, metrics, args.out)
    plan.save(args.out / "backflip_plan.json")
    report.write_metrics(args.out, metrics)
    report.print_summary(f"backflip-plan ({args.out})", metrics)
    return metrics
