"""Environment speed: steps per second and simulated seconds per wall-clock second of the trot env.

``python -m envs.bench [--json] [--seconds S]`` runs ``Panther/Trot-v0`` with the zero action (the
pure RF-MPC baseline) on each backend in this one process, after one warm-up episode start:

* pybullet: the full stack of the robot - multibody physics at 1 kHz, the IMU + leg-kinematics
  estimator, observer-detected touchdowns, RF-MPC at 250 Hz with the Table II experiment gains,
  stance and swing torques every physics step;
* srb: the nonlinear single-rigid-body plant with RF-MPC at 100 Hz and the Table II simulation gains.

For comparison it also runs PyBullet on ground truth and the time-based schedule (no estimator, no
observer), as ``pybullet_ground_truth``. It prints a table, or with ``--json`` one object
``{"pybullet": {"steps_per_s": .., "sim_s_per_wall_s": ..}, "srb": {..}, "pybullet_ground_truth":
{..}, "machine": ".."}``.
Targets (issue 4): pybullet >= 2 simulated seconds per wall second, srb >= 10.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import gymnasium
import numpy as np

import envs  # noqa: F401 - registers the ids

TARGETS = {"pybullet": 2.0, "srb": 10.0}


def measure(backend: str, seconds: float, seed: int = 0, **options) -> dict[str, float]:
    """Step ``Panther/Trot-v0`` on ``backend`` for ``seconds`` of simulated time with zero actions
    (``options``: more keyword arguments of the env)."""
    env = gymnasium.make("Panther/Trot-v0", backend=backend, timing_in_info=False, **options)
    env.reset(seed=seed)
    decision_s = env.unwrapped.decision_period_s
    steps = max(1, round(seconds / decision_s))
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            raise RuntimeError(f"the baseline trot ended early on {backend}")
    wall = time.perf_counter() - start
    env.close()
    return {
        "steps_per_s": round(steps / wall, 1),
        "sim_s_per_wall_s": round(steps * decision_s / wall, 2),
        "sim_seconds": round(steps * decision_s, 2),
    }


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--seconds", type=float, default=8.0, help="simulated seconds per backend (<= 10)")
    args = parser.parse_args(argv)
    if not 0.0 < args.seconds <= 10.0:
        parser.error("--seconds must be in (0, 10] (one episode)")
    results: dict[str, object] = {backend: measure(backend, args.seconds) for backend in TARGETS}
    results["pybullet_ground_truth"] = measure(
        "pybullet", args.seconds, state_source="ground_truth", contact_detection="schedule"
    )
    results["machine"] = f"{platform.processor() or platform.machine()}, {platform.python_version()}"
    if args.json:
        print(json.dumps(results))
        return
    print(f"{'backend':22} {'steps/s':>9} {'sim s / wall s':>15} {'target':>7}")
    for backend, target in (*TARGETS.items(), ("pybullet_ground_truth", None)):
        r = results[backend]
        goal = "" if target is None else f"{target:.1f}"
        print(f"{backend:22} {r['steps_per_s']:>9.1f} {r['sim_s_per_wall_s']:>15.2f} {goal:>7}")
    print(f"Panther/Trot-v0, zero action, {args.seconds:g} simulated s per backend; {results['machine']}")


if __name__ == "__main__":
    main()
