"""The backflip with a twist off a 45 degree slope (paper III-D, III-F2, Fig. 6).

The reference is the twist-jump trajectory optimisation of :mod:`rfmpc.trajopt` (IPOPT through
CasADi, always for the 45 degree slope), cached in ``experiments/data/twist_jump_45deg.json``
(``--reoptimize`` solves it again). Three runs from the initial configuration on a slope of
``--slope-deg`` (default 45; the paper's robustness test uses 53.6, which also perturbs the initial
orientation since the body starts parallel to the slope):

- open loop: the optimised forces applied as they are;
- RF-MPC with Table II "Acro. Mnvr" gains (N = 7, T_pred 0.01 s, 100 Hz);
- EA-MPC with the same gains and its full Euler-rate map.

Metrics per run (eq. 44): max |e_p| = |p - p_d| and max |e_R| = |log(R_d^T R)^vee| over the 0.5 s,
min kappa^-1(T_Theta) of the robot's orientation, and "landed": at the end of the flight the body
is within 0.1 m and 0.3 rad of the reference landing state and never touched the terrain.
``--reoptimize`` (or a cache that no longer matches :class:`rfmpc.trajopt.TwistJumpSpec`) needs
CasADi (the ``trajopt`` extra); the new solution is written to ``twist_jump_solution.json`` in
``--out`` with the metrics.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from envs.srb_sim import GroundPlane, SRBSimulator
from experiments import report
from experiments.closed_loop import run
from rfmpc import so3
from rfmpc.cli_args import finite_float
from rfmpc.config import ACRO_MANEUVER
from rfmpc.eampc import EAMPC
from rfmpc.euler import euler_rate_matrix, euler_zyx_from_rotation, inverse_condition_number
from rfmpc.locomotion import LocomotionController
from rfmpc.mpc import RFMPC
from rfmpc.robot import PANTHER
from rfmpc.trajopt import (
    ReferenceTrajectory,
    TwistJumpContacts,
    TwistJumpReference,
    TwistJumpSpec,
    initial_configuration,
    reference_trajectory,
    slope_point,
    solve_twist_jump,
    terrain_clearance,
)

CACHE = Path(__file__).with_name("data") / "twist_jump_45deg.json"
LANDED_POSITION_M = 0.1
LANDED_ORIENTATION_RAD = 0.3
CRASH_CLEARANCE_M = 0.03
MAX_SLOPE_DEG = 80.0
LABELS = {"open_loop": "open loop", "rfmpc": "RF-MPC", "eampc": "EA-MPC"}


def _spec_dict(spec: TwistJumpSpec) -> dict:
    return {k: float(v) for k, v in dataclasses.asdict(spec).items()}


def cache_is_current() -> bool:
    """Whether the cached solution was solved for the current :class:`TwistJumpSpec`."""
    return CACHE.exists() and json.loads(CACHE.read_text())["spec"] == _spec_dict(TwistJumpSpec())


def optimised_forces(reoptimize: bool) -> tuple[np.ndarray, dict, dict | None]:
    """(2, 4, 3) forces for the 45 degree jump, from the cache unless asked or stale; the solver's
    summary; and, for a solution solved now, its record to write next to the metrics."""
    spec = TwistJumpSpec()
    if not reoptimize and cache_is_current():
        cached = json.loads(CACHE.read_text())
        return np.asarray(cached["forces_world"]), {"source": "cache", **cached["solver"]}, None
    solution = solve_twist_jump(spec, PANTHER)
    record = {
        "spec": _spec_dict(spec),
        "forces_world": solution.forces_world.tolist(),
        "solver": {"success": solution.success, "status": solution.solver_status, "cost": solution.cost,
                   "solve_time_s": solution.solve_time_s},
    }  # fmt: skip
    return solution.forces_world, {"source": "solved now", **record["solver"]}, record


def kappa_inverse(rotations: np.ndarray) -> np.ndarray:
    """(K,) kappa^-1(T_Theta) of each rotation (eq. 43)."""
    return np.array(
        [inverse_condition_number(euler_rate_matrix(euler_zyx_from_rotation(r))) for r in rotations]
    )


def evaluate(t, p, rotations, reference: ReferenceTrajectory, spec: TwistJumpSpec, finished: bool) -> dict:
    """Eq. 44 errors against the reference, the singularity measure, and the landing verdict."""
    p_d, _, r_d, _ = reference.sample(t)
    e_p = np.linalg.norm(p - p_d, axis=1)
    e_r = np.linalg.norm(so3.log_many(np.transpose(r_d, (0, 2, 1)) @ rotations), axis=1)
    clearance = float(terrain_clearance(p, spec, PANTHER).min())
    landed = bool(
        finished and e_p[-1] <= LANDED_POSITION_M and e_r[-1] <= LANDED_ORIENTATION_RAD
        and clearance >= CRASH_CLEARANCE_M
    )  # fmt: skip
    return {
        "max_ep_m": float(e_p.max()),
        "max_eR_rad": float(e_r.max()),
        "min_kappa_inv": float(kappa_inverse(rotations).min()),
        "landed": landed,
        "final_ep_m": float(e_p[-1]),
        "final_eR_rad": float(e_r[-1]),
        "min_terrain_clearance_m": float(clearance),
    }, (e_p, e_r)


def run_controller(name: str, spec: TwistJumpSpec, reference: ReferenceTrajectory):
    """A closed-loop run from the initial configuration of ``spec``."""
    state, feet = initial_configuration(spec, PANTHER)
    mpc = RFMPC(ACRO_MANEUVER, PANTHER) if name == "rfmpc" else EAMPC(ACRO_MANEUVER, PANTHER)
    controller = LocomotionController(mpc, TwistJumpContacts(spec), TwistJumpReference(reference), PANTHER)
    sim = SRBSimulator(
        PANTHER, state, feet, ground=GroundPlane(slope_point(spec, PANTHER), spec.slope_normal)
    )

    def crashed(s: SRBSimulator) -> bool:
        return (
            not s.state.is_finite()
            or terrain_clearance(s.state.p_com_world, spec, PANTHER)[0] < CRASH_CLEARANCE_M
        )

    rollout = run(controller, sim, spec.duration_s, 1.0 / ACRO_MANEUVER.rate_hz, fall_check=crashed)
    finished = rollout.survived
    # the final state at the end of the flight, after the last control period
    t = np.append(rollout.t, sim.t)
    p = np.vstack([rollout.p, sim.state.p_com_world])
    rotations = np.concatenate([rollout.R, sim.state.R_world_from_body[None]])
    return t, p, rotations, finished, rollout


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments twist-jump --out DIR [--slope-deg D --reoptimize]``."""
    parser = report.study_parser("twist-jump", __doc__)
    parser.add_argument(
        "--slope-deg", type=finite_float, default=45.0,
        help=f"slope of the initial configuration [deg] (in [0, {MAX_SLOPE_DEG:g}))",
    )  # fmt: skip
    parser.add_argument("--reoptimize", action="store_true", help="solve the TO again instead of the cache")
    args = parser.parse_args(argv)
    if not 0.0 <= args.slope_deg < MAX_SLOPE_DEG:
        parser.error(f"--slope-deg must be in [0, {MAX_SLOPE_DEG:g}) deg, got {args.slope_deg:g}")
    if (args.reoptimize or not cache_is_current()) and importlib.util.find_spec("casadi") is None:
        reason = "--reoptimize" if args.reoptimize else f"the cache {CACHE.name} is stale, so solving the TO"
        parser.error(f"{reason} needs CasADi: pip install -c constraints.txt -e '.[trajopt]'")
    start = time.perf_counter()
    forces, solver_info, record = optimised_forces(args.reoptimize)
    reference = reference_trajectory(TwistJumpSpec(), forces, PANTHER)
    spec = dataclasses.replace(TwistJumpSpec(), slope_rad=np.deg2rad(args.slope_deg))
    open_loop = reference_trajectory(spec, forces, PANTHER)
    runs = {"open_loop": (open_loop.t, open_loop.p, open_loop.R, True)}
    for name in report.progress(("rfmpc", "eampc"), total=2, desc="twist-jump"):
        t, p, rotations, finished, _ = run_controller(name, spec, reference)
        runs[name] = (t, p, rotations, finished)
    metrics, errors = {}, {}
    for name, (t, p, rotations, finished) in runs.items():
        metrics[name], errors[name] = evaluate(t, p, rotations, reference, spec, finished)
    metrics["slope_deg"] = args.slope_deg
    metrics["reference"] = {"min_kappa_inv": float(kappa_inverse(reference.R).min()), **solver_info}
    metrics["wall_s"] = round(time.perf_counter() - start, 2)
    plot(runs, errors, metrics, reference, spec, args.out)
    if record is not None:
        (args.out / "twist_jump_solution.json").write_text(json.dumps(record, indent=2) + "\n")
    report.write_metrics(args.out, metrics)
    report.print_summary(f"twist-jump ({args.out})", {k: metrics[k] for k in ("open_loop", "rfmpc", "eampc")})
    return metrics


def plot(
    runs: dict, errors: dict, metrics: dict, reference: ReferenceTrajectory, spec: TwistJumpSpec, out: Path
) -> Path:
    """Fig. 6 (c)-(e): |e_R|, |e_p| and kappa^-1 against time, phases shaded; and the CoM paths."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5))
    for name, (t, p, rotations, _) in runs.items():
        e_p, e_r = errors[name]
        verdict = "landed" if metrics[name]["landed"] else "not landed"
        label = f"{LABELS[name]} ({verdict})"
        axes[0, 0].plot(t, e_r, label=label)
        axes[0, 1].plot(t, e_p, label=label)
        axes[1, 0].semilogy(t, np.maximum(kappa_inverse(rotations), 1e-4), label=label)
        axes[1, 1].plot(p[:, 0], p[:, 2], label=label)
    same = metrics["open_loop"]["max_ep_m"] < 1e-9
    label = "reference (45 deg TO)" + ("\n= the open loop's CoM path, drawn over it" if same else "")
    stopped = [run[1][-1] for run in runs.values() if not run[3]]
    for i, p_end in enumerate(stopped):
        axes[1, 1].plot(
            p_end[0], p_end[2], "rx", markersize=8,
            label=f"run stopped: CoM within {CRASH_CLEARANCE_M:g} m of the terrain" if i == 0 else None,
        )  # fmt: skip
    axes[1, 1].plot(reference.p[:, 0], reference.p[:, 2], "k--", linewidth=1, label=label)
    x = np.linspace(-0.6, 0.4, 200)
    point, normal = slope_point(spec, PANTHER), spec.slope_normal
    slope_z = point[2] - (x - point[0]) * normal[0] / normal[2]
    axes[1, 1].fill_between(
        x, np.maximum(slope_z, 0.0), -0.05, color="0.85",
        label=f"terrain: {np.rad2deg(spec.slope_rad):.3g} deg slope and floor",
    )  # fmt: skip
    lift_off = spec.four_leg_s + spec.hind_s
    for i, ax in enumerate(axes.flat[:3]):
        ax.axvspan(0.0, spec.four_leg_s, color="0.8", alpha=0.5, label="four-leg stance" if i == 0 else None)
        ax.axvspan(
            spec.four_leg_s, lift_off, color="0.9", alpha=0.5, label="hind-leg stance" if i == 0 else None
        )
        ax.set_xlabel("time [s] (flight after the shading)")
    axes[0, 0].set_ylabel("|e_R| [rad]")
    axes[0, 1].set_ylabel("|e_p| [m]")
    axes[1, 0].set_ylabel(r"$\kappa^{-1}(T_\Theta)$ of the body's orientation")
    axes[1, 0].axhline(0.1, color="gray", linestyle=":", label="kappa^-1 = 0.1 (near the Euler singularity)")
    axes[1, 1].set_xlabel("x [m]")
    axes[1, 1].set_ylabel("z [m]")
    axes[1, 1].set_aspect("equal")
    for ax in axes.flat:
        ax.legend(fontsize=7)
    source = metrics["reference"]["source"]
    slope = np.rad2deg(spec.slope_rad)
    fig.suptitle(
        f"twist-jump: backflip with a twist off a {slope:.3g} degree slope (paper Fig. 6)\n"
        f"reference: the 45 degree TO ({source}); RF-MPC and EA-MPC with Table II Acro. Mnvr; landed = "
        f"within {LANDED_POSITION_M:g} m and {LANDED_ORIENTATION_RAD:g} rad at the end, terrain untouched",
        fontsize=10,
    )
    return report.save(fig, out / "twist_jump.png")
