"""Speed of the full RF-MPC update (linearize + build + solve) along a walking trot.

``python -m rfmpc.bench [--json] [--ticks K]`` first simulates a walking trot of the SRB model
(Table II Sim. TrotWalk, 0.5 m/s, MPC at 100 Hz, RK4 plant at 1 kHz) to collect K distinct
operating points with two-foot stance and four-foot overlaps. It then replays them, for N = 6 and
N = 10, through

- ours: :class:`rfmpc.mpc.RFMPC` with its persistent, warm-started proxsuite solver, and
- naive: the authors' pipeline, a sparse QP rebuilt from scratch (:mod:`rfmpc.qp_sparse`) and
  solved cold by Clarabel through ``qpsolvers.solve_qp`` (interior point, like their qpSWIFT),

timing each full update, and checks that both give the same first-step forces. Clarabel at its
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


def benchmark_horizon(horizon: int, ticks: int, progress: Progress | None = None) -> dict[str, float]:
    """Time ours and naive over the same ``ticks`` operating points at horizon N (``progress``
    advances once per stage: the trot, ours, naive, naive at default tolerances)."""
    config = replace(SIM_TROT_WALK, horizon=horizon)
    points = trot_operating_points(config, ticks)
    stage = progress.update if progress is not None else lambda note: None
    stage(f"N{horizon}: ours")
    mpc = RFMPC(config, PANTHER)

    def ours(point: OperatingPoint) -> np.ndarray:
        if not np.array_equal(mpc.u_op, point.u_op):  # the replay reproduces the recording exactly
            mpc.reset(point.u_op)
        result = mpc.update(point.state, point.p_feet_world, point.reference)
        return result.forces_world if result.ok else np.full((4, 3), np.nan)

    ours_s, ours_forces = _timed(ours, points)
    stage(f"N{horizon}: naive")
    naive_s, naive_forces = _timed(lambda p: naive_update(config, p, **CLARABEL_AGREEMENT_OPTIONS), points)
    stage(f"N{horizon}: naive at default tolerances")
    default_s, default_forces = _timed(lambda p: naive_update(config, p), points)
    stage("")
    ours_p50, ours_p99 = _percentiles_us(ours_s)
    naive_p50, naive_p99 = _percentiles_us(naive_s)
    default_p50, _ = _percentiles_us(default_s)
    stance_now = np.bincount([int(p.reference.contact[0].sum()) for p in points], minlength=5)
    return {
        "ticks": len(points),
        "ticks_with_2_and_4_stance_legs": [int(stance_now[2]), int(stance_now[4])],
        "ours_p50_us": round(ours_p50, 1),
        "ours_p99_us": round(ours_p99, 1),
        "naive_p50_us": round(naive_p50, 1),
        "naive_p99_us": round(naive_p99, 1),
        "ratio_p50": round(naive_p50 / ours_p50, 2),
        "ratio_p99": round(naive_p99 / ours_p99, 2),
        "max_force_diff_N": float(np.max(np.abs(ours_forces - naive_forces))),
        "naive_default_tol_p50_us": round(default_p50, 1),
        "naive_default_tol_max_force_diff_N": float(np.max(np.abs(ours_forces - default_forces))),
    }


MIN_TICKS = 200
"""Fewest operating points a run replays: a p99 needs a few hundred samples, and the trot needs
that long to pass both stance patterns many times."""


def measure(ticks: int) -> dict:
    """Both horizons over ``ticks`` operating points, and the machine (the ``--json`` object)."""
    with Progress(8, "rfmpc.bench") as progress:
        results: dict = {f"N{n}": benchmark_horizon(n, ticks, progress) for n in (6, 10)}
    results["machine"] = f"{platform.processor() or platform.machine()}, {platform.python_version()}"
    return results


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
    header = (
        "",
        "ours p50",
        "ours p99",
        "naive p50",
        "naive p99",
        "ratio p50",
        "max |dF|",
        "naive@default p50",
    )
    print("{:4} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>18}".format(*header))
    for key in ("N6", "N10"):
        r = results[key]
        print(
            f"{key:4} {r['ours_p50_us']:>8.0f}us {r['ours_p99_us']:>8.0f}us {r['naive_p50_us']:>8.0f}us "
            f"{r['naive_p99_us']:>8.0f}us {r['ratio_p50']:>10.1f} {r['max_force_diff_N']:>9.1e}N "
            f"{r['naive_default_tol_p50_us']:>16.0f}us"
        )
    print(f"{results['N6']['ticks']} trot operating points per horizon; {results['machine']}")


if __name__ == "__main__":
    main()
