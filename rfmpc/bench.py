"""Speed of the full RF-MPC update (linearize + build + solve) along a walking trot.

``python -m rfmpc.bench [--json] [--ticks K]`` first simulates a walking trot of the SRB model
(Table II Sim. TrotWalk, 0.5 m/s, MPC at 100 Hz, RK4 plant at 1 kHz) to collect K distinct
operating points with two-foot stance and four-foot overlaps. It then replays them, for N = 6 and
N = 10, through

- :class:`rfmpc.mpc.RFMPC` in each of :data:`VARIANTS`: numpy or compiled kernels (:mod:`rfmpc.jit`),
  with proxsuite, quadprog, daqp or the package's dual active-set method, timing each stage
  (linearize, build, solve) and the whole update, every point through every variant in turn (on a
  shared host whose speed drifts, the variants' ratios then hold while their absolute times move);
- naive: the authors' pipeline, a sparse QP rebuilt from scratch (:mod:`rfmpc.qp_sparse`) and
  solved cold by Clarabel through ``qpsolvers.solve_qp`` (interior point, like their qpSWIFT),

and checks that all give the same first-step forces. The kernels are compiled (or loaded from
numba's cache) before anything is timed. Clarabel at its
default tolerances (1e-8 relative gap) is 3e-3 N away from the exact optimum here, because the force
cost R = 0.1 makes the objective flat in some directions; the naive pipeline therefore runs with its
tolerances at 1e-11 (:data:`CLARABEL_AGREEMENT_OPTIONS`), which is what agreement within 1e-3 N takes,
and its default-tolerance timing and deviation are reported beside it.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import dataclass, replace

import numpy as np
import qpsolvers

from rfmpc import jit, qp_kernels
from rfmpc.config import SIM_TROT_WALK, MPCConfig
from rfmpc.foothold import CODE_FOOTHOLD_GAIN
from rfmpc.gait import WALKING_TROT, GaitSchedule
from rfmpc.locomotion import LocomotionController
from rfmpc.mpc import RFMPC
from rfmpc.progress import Progress
from rfmpc.qp_sparse import first_step_forces, sparse_qp_at_operating_point
from rfmpc.reference import HorizonReference, PlanarCommand, VelocityRampReference
from rfmpc.reference_sources import RampReference
from rfmpc.robot import PANTHER
from rfmpc.solvers import make_solver
from rfmpc.srb import BodyState, rk4_step

CONTROL_DT_S = 0.01
PHYSICS_DT_S = 0.001
CLARABEL_AGREEMENT_OPTIONS = {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11}


@dataclass(frozen=True)
class OperatingPoint:
    """Everything one MPC update consumes."""

    state: BodyState
    p_feet_world: np.ndarray
    reference: HorizonReference
    u_op: np.ndarray


def trot_operating_points(config: MPCConfig, ticks: int) -> list[OperatingPoint]:
    """Closed-loop walking trot of the SRB model; the MPC inputs of ``ticks`` consecutive ticks.

    The :class:`rfmpc.locomotion.LocomotionController` of the paper studies (authors' foothold gain
    0.8) on the RKMK4 body with kinematic feet: stance feet stay put, swing feet follow the plan.
    """
    robot = PANTHER
    gait = GaitSchedule(WALKING_TROT, t0_s=0.0)
    ramp = VelocityRampReference(robot, PlanarCommand(vx=0.5), accel_mps2=0.5)
    controller = LocomotionController(
        RFMPC(config, robot), gait, RampReference(ramp), robot, CODE_FOOTHOLD_GAIN
    )
    state = BodyState.standing(robot)
    feet = robot.nominal_feet_world()
    substeps = round(CONTROL_DT_S / PHYSICS_DT_S)
    points = []
    for tick in range(ticks):
        t = tick * CONTROL_DT_S
        u_op = controller.mpc.u_op
        command = controller.update(t, state, feet)
        points.append(OperatingPoint(state, feet.copy(), command.reference, u_op))
        for sub in range(substeps):
            stance = gait.in_stance(t + sub * PHYSICS_DT_S)
            feet[~stance] = command.swing_feet_world[~stance]
            feet[stance, 2] = 0.0
            forces = np.where(stance[:, None], command.mpc.forces_world, 0.0)
            state = rk4_step(state, forces, feet, robot, PHYSICS_DT_S)
    return points


def naive_update(config: MPCConfig, point: OperatingPoint, **clarabel_options: float) -> np.ndarray:
    """The authors' pipeline for one tick: linearize, build the sparse QP, solve cold with Clarabel."""
    problem = sparse_qp_at_operating_point(
        config, PANTHER, point.state, point.p_feet_world, point.reference, point.u_op
    )
    solution = qpsolvers.solve_qp(
        problem.P,
        problem.q,
        problem.G,
        problem.h,
        problem.A,
        problem.b,
        solver="clarabel",
        **clarabel_options,
    )
    if solution is None:
        return np.full((4, 3), np.nan)
    return first_step_forces(solution, point.u_op.reshape(-1))


def _percentiles_us(samples_s: list[float]) -> tuple[float, float]:
    values = np.asarray(samples_s) * 1e6
    return float(np.percentile(values, 50)), float(np.percentile(values, 99))


def _timed(update, points: list[OperatingPoint]) -> tuple[list[float], np.ndarray]:
    """Wall time [s] of ``update(point)`` per point, and the (K, 4, 3) forces it returned."""
    times, forces = [], []
    for point in points:
        start = time.perf_counter()
        forces.append(update(point))
        times.append(time.perf_counter() - start)
    return times, np.asarray(forces)


@dataclass(frozen=True)
class Variant:
    """One implementation of the update: kernels ("numpy" or "numba") and QP solver."""

    name: str
    kernels: str
    solver: str
    solver_options: tuple[tuple[str, bool], ...] = ()

    def mpc(self, config: MPCConfig) -> RFMPC:
        """A fresh :class:`RFMPC` of this variant."""
        with jit.kernels(self.kernels):
            return RFMPC(config, PANTHER, solver=make_solver(self.solver, **dict(self.solver_options)))


VARIANTS = (
    Variant("numpy+proxsuite", "numpy", "proxsuite"),
    Variant("numpy+quadprog", "numpy", "quadprog"),
    Variant("numba+proxsuite", "numba", "proxsuite"),
    Variant("numba+quadprog", "numba", "quadprog"),
    Variant("numba+daqp", "numba", "daqp", (("warm_start", False),)),
    Variant("numba+daqp-warm", "numba", "daqp", (("warm_start", True),)),
    Variant("numba+dual-active-set", "numba", "dual-active-set"),
)
"""The implementations timed side by side: numpy kernels (the oracle) and compiled ones, each with
proxsuite (persistent, warm-started), quadprog (cold), daqp (cold, or warm-started from the last
active set) and the package's own compiled dual active-set method."""
DEFAULT_VARIANT = "numba+dual-active-set"
"""What :class:`rfmpc.mpc.RFMPC` and the environments use by default."""


def _linearize_time(mpc: RFMPC, point: OperatingPoint) -> float:
    """Wall time [s] of eq. 26's model alone about ``point``, in the variant's kernels."""
    model, state = mpc._model, point.state
    args = (state.R_world_from_body, state.omega_body, state.p_com_world, point.u_op, point.p_feet_world)
    start = time.perf_counter()
    if mpc._compiled:
        qp_kernels.affine_model(*args, model.mass, model.inertia, model.dt_inertia_inv, model.dt,
                                model.gravity_dt, model.A, model.B, model.d)  # fmt: skip
    else:
        model.update(*args)
    return time.perf_counter() - start


def time_variants(variants: tuple[Variant, ...], config: MPCConfig, points: list[OperatingPoint]) -> dict:
    """Per-stage and total wall times of each of ``variants`` over ``points``, interleaved.

    Every point is run through every variant before the next point, so that a host whose speed
    drifts during the run slows all variants alike. Two passes, fresh solvers: the first times the
    stages one by one (linearize; build = linearize + condense + constraints; solve), the second the
    whole :meth:`RFMPC.update` (input checks and result included), which for the default variant is
    one fused compiled call and so takes less than build + solve. Both replay the recorded u_op (set
    outside the timing), so every tick solves the recorded problem. Returns a row per variant name.
    """
    names = [variant.name for variant in variants]
    staged = {variant.name: variant.mpc(config) for variant in variants}
    whole = {variant.name: variant.mpc(config) for variant in variants}
    samples = {name: {key: [] for key in ("linearize", "build", "solve", "iterations")} for name in names}
    for point in points:
        for name, mpc in staged.items():
            row = samples[name]
            mpc.reset(point.u_op)
            row["linearize"].append(_linearize_time(mpc, point))
            start = time.perf_counter()
            qp, _ = mpc._build(point.state, point.p_feet_world, point.reference)
            row["build"].append(time.perf_counter() - start)
            output = mpc.solver.solve(qp)
            row["solve"].append(output.solve_time_s)
            row["iterations"].append(output.iterations)
    totals = {name: [] for name in names}
    forces = {name: [] for name in names}
    for point in points:
        for name, mpc in whole.items():
            mpc.reset(point.u_op)
            start = time.perf_counter()
            result = mpc.update(point.state, point.p_feet_world, point.reference)
            totals[name].append(time.perf_counter() - start)
            forces[name].append(result.forces_world if result.ok else np.full((4, 3), np.nan))
    rows = {}
    for name in names:
        row = samples[name]
        total_p50, total_p99 = _percentiles_us(totals[name])
        rows[name] = {
            "linearize_p50_us": round(_percentiles_us(row["linearize"])[0], 1),
            "build_p50_us": round(_percentiles_us(row["build"])[0], 1),
            "solve_p50_us": round(_percentiles_us(row["solve"])[0], 1),
            "total_p50_us": round(total_p50, 1),
            "total_p99_us": round(total_p99, 1),
            "mean_iterations": round(float(np.mean(row["iterations"])), 2),
            "forces": np.asarray(forces[name]),
        }
    return rows


def benchmark_horizon(horizon: int, ticks: int, progress: Progress | None = None) -> dict:
    """Time every variant and the naive pipeline over the same ``ticks`` operating points at horizon
    N (``progress`` advances once per stage: the trot, the variants, naive, naive at default
    tolerances)."""
    config = replace(SIM_TROT_WALK, horizon=horizon)
    points = trot_operating_points(config, ticks)
    stage = progress.update if progress is not None else lambda note: None
    for variant in VARIANTS:  # compile (or load the cache of) the kernels outside the timing
        variant.mpc(config).update(points[0].state, points[0].p_feet_world, points[0].reference)
    stage(f"N{horizon}: {len(VARIANTS)} implementations, interleaved")
    variants = time_variants(VARIANTS, config, points)
    stage(f"N{horizon}: naive")
    naive_s, naive_forces = _timed(lambda p: naive_update(config, p, **CLARABEL_AGREEMENT_OPTIONS), points)
    stage(f"N{horizon}: naive at default tolerances")
    default_s, default_forces = _timed(lambda p: naive_update(config, p), points)
    stage("")
    naive_p50, naive_p99 = _percentiles_us(naive_s)
    for row in variants.values():
        forces = row.pop("forces")
        row["ratio_p50"] = round(naive_p50 / row["total_p50_us"], 2)
        row["max_force_diff_N"] = float(np.max(np.abs(forces - naive_forces)))
    ours = variants[DEFAULT_VARIANT]
    stance_now = np.bincount([int(p.reference.contact[0].sum()) for p in points], minlength=5)
    return {
        "ticks": len(points),
        "ticks_with_2_and_4_stance_legs": [int(stance_now[2]), int(stance_now[4])],
        "default": DEFAULT_VARIANT,
        "ours_p50_us": ours["total_p50_us"],
        "ours_p99_us": ours["total_p99_us"],
        "naive_p50_us": round(naive_p50, 1),
        "naive_p99_us": round(naive_p99, 1),
        "ratio_p50": ours["ratio_p50"],
        "max_force_diff_N": ours["max_force_diff_N"],
        "naive_default_tol_p50_us": round(_percentiles_us(default_s)[0], 1),
        "naive_default_tol_max_force_diff_N": float(np.max(np.abs(default_forces - naive_forces))),
        "variants": variants,
    }


MIN_TICKS = 200
"""Fewest operating points a run replays: a p99 needs a few hundred samples, and the trot needs
that long to pass both stance patterns many times."""


def measure(ticks: int) -> dict:
    """Both horizons over ``ticks`` operating points, and the machine (the ``--json`` object)."""
    with Progress(2 * 4, "rfmpc.bench") as progress:
        results: dict = {f"N{n}": benchmark_horizon(n, ticks, progress) for n in (6, 10)}
    results["machine"] = f"{platform.processor() or platform.machine()}, {platform.python_version()}"
    return results


def print_table(results: dict) -> None:
    """The per-stage table of every variant, then the naive pipeline, per horizon."""
    header = ("", "linearize", "build", "solve", "total p50", "total p99", "x naive", "max |dF|", "iters")
    print("{:24} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8} {:>10} {:>6}".format(*header))
    for key in ("N6", "N10"):
        r = results[key]
        print(f"{key} ({r['ticks']} ticks; default {r['default']})")
        for name, v in r["variants"].items():
            times = [v[k] for k in ("linearize_p50_us", "build_p50_us", "solve_p50_us", "total_p50_us")]
            print(
                f"  {name:22}" + "".join(f" {t:>8.0f}us" for t in times) + f" {v['total_p99_us']:>8.0f}us"
                f" {v['ratio_p50']:>8.1f} {v['max_force_diff_N']:>9.1e}N {v['mean_iterations']:>6.1f}"
            )
        naive = f"{r['naive_p50_us']:>8.0f}us {r['naive_p99_us']:>8.0f}us {1.0:>8.1f}"
        print(
            f"  {'naive':22} {'':>10} {'':>10} {'':>10} {naive}   (at default tolerances: p50 "
            f"{r['naive_default_tol_p50_us']:.0f}us, {r['naive_default_tol_max_force_diff_N']:.1e}N off)"
        )
    print(f"build includes linearize; total is the whole update; {results['machine']}")


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point: print a table, or one JSON object with ``--json``."""
    parser = argparse.ArgumentParser(prog="python -m rfmpc.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument(
        "--ticks", type=int, default=300, help=f"operating points per horizon (>= {MIN_TICKS}, default 300)"
    )
    args = parser.parse_args(argv)
    if args.ticks < MIN_TICKS:
        parser.error(
            f"--ticks must be >= {MIN_TICKS} (a p99 of fewer samples means little), got {args.ticks}"
        )
    results = measure(args.ticks)
    if args.json:
        print(json.dumps(results))
        return
    print_table(results)


if __name__ == "__main__":
    main()
