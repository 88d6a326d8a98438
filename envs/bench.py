"""Environment speed: steps per second and simulated seconds per wall-clock second of the trot env.

``python -m envs.bench [--json] [--seconds S]`` runs ``Panther/Trot-v0`` with the zero action (the
pure RF-MPC baseline) on each backend in this one process, after one warm-up episode start:

* pybullet: the full stack of the robot - multibody physics at 1 kHz, the IMU + leg-kinematics
  estimator, observer-detected touchdowns, RF-MPC at 250 Hz with the Table II experiment gains,
  stance and swing torques every physics step;
* srb: the nonlinear single-rigid-body plant with RF-MPC at 100 Hz and the Table II simulation gains.

For comparison it also runs PyBullet on ground truth and the time-based schedule (no estimator, no
observer), as ``pybullet_ground_truth``. Each is run ``--repeats`` times (default 3, the same
seeded episode each time) and reported by the median run, every run's rate listed as well: on a
shared host single runs scatter by tens of percent. It prints a table, or with ``--json`` one object
``{"pybullet": {"steps_per_s": .., "sim_s_per_wall_s": .., "sim_s_per_wall_s_runs": [..]}, "srb":
{..}, "pybullet_ground_truth": {..}, "machine": ".."}``.
Targets: pybullet >= 2 simulated seconds per wall second, srb >= 10.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import gymnasium
import numpy as np
from tqdm import tqdm

import envs  # noqa: F401 - registers the ids

TARGETS = {"pybullet": 2.0, "srb": 10.0}


def measure(backend: str, seconds: float, seed: int = 0, repeats: int = 1, progress=None, **options) -> dict:
    """Step ``Panther/Trot-v0`` on ``backend`` for ``seconds`` of simulated time with zero actions,
    ``repeats`` times from the same seeded reset, in one env (``options``: more keyword arguments of
    the env); the median run's rates and every run's simulated seconds per wall second. ``progress``
    (a tqdm bar) advances after each run."""
    env = gymnasium.make("Panther/Trot-v0", backend=backend, **options)
    decision_s = env.unwrapped.decision_period_s
    steps = max(1, round(seconds / decision_s))
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    walls = []
    for _ in range(repeats):
        env.reset(seed=seed)
        start = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                raise RuntimeError(f"the baseline trot ended early on {backend}")
        walls.append(time.perf_counter() - start)
        if progress is not None:
            progress.update()
    env.close()
    wall = float(np.median(walls))
    return {
        "steps_per_s": round(steps / wall, 1),
        "sim_s_per_wall_s": round(steps * decision_s / wall, 2),
        "sim_seconds": round(steps * decision_s, 2),
        "sim_s_per_wall_s_runs": [round(steps * decision_s / w, 2) for w in walls],
    }


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(prog="python -m envs.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--seconds", type=float, default=8.0, help="simulated seconds per backend (<= 10)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per backend, the median reported")
    args = parser.parse_args(argv)
    if not 0.0 < args.seconds <= 10.0:
        parser.error("--seconds must be in (0, 10] (one episode)")
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    quiet = not sys.stderr.isatty()
    with tqdm(total=3 * args.repeats, desc="envs.bench", unit="run", leave=False, disable=quiet) as bar:
        results: dict[str, object] = {
            backend: measure(backend, args.seconds, repeats=args.repeats, progress=bar) for backend in TARGETS
        }
        results["pybullet_ground_truth"] = measure(
            "pybullet", args.seconds, repeats=args.repeats, progress=bar, state_source="ground_truth",
            contact_detection="schedule",
        )  # fmt: skip
    results["machine"] = f"{platform.processor() or platform.machine()}, {platform.python_version()}"
    if args.json:
        print(json.dumps(results))
        return
    print(f"{'backend':22} {'steps/s':>9} {'sim s / wall s':>15} {'target':>7}   runs")
    for backend, target in (*TARGETS.items(), ("pybullet_ground_truth", None)):
        r = results[backend]
        goal = "" if target is None else f"{target:.1f}"
        runs = " ".join(f"{x:.2f}" for x in r["sim_s_per_wall_s_runs"])
        print(f"{backend:22} {r['steps_per_s']:>9.1f} {r['sim_s_per_wall_s']:>15.2f} {goal:>7}   {runs}")
    print(
        f"Panther/Trot-v0, zero action, {args.seconds:g} simulated s per run, median of {args.repeats}; "
        f"{results['machine']}"
    )


if __name__ == "__main__":
    main()
