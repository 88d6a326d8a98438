"""Environment speed and memory: simulated seconds per wall-clock second of the trot env, and the
resident memory an env adds and gains over a long run.

``python -m envs.bench [--json] [--seconds S] [--repeats R] [--vector-envs K] [--memory]`` runs
``Panther/Trot-v0`` with the zero action (the pure RF-MPC baseline) on each backend in this one
process, after an untimed warm-up second of each env (numba loads its kernels at their first call):

* pybullet: the full stack of the robot - multibody physics at 1 kHz, the IMU + leg-kinematics
  estimator, observer-detected touchdowns, RF-MPC at 250 Hz with the Table II experiment gains,
  stance and swing torques every physics step;
* srb: the nonlinear single-rigid-body plant with RF-MPC at 100 Hz and the Table II simulation gains;
* srb_vector: K (default 16) srb robots in one :class:`envs.vector_srb.SRBVectorEnv`, on this one
  process's core: steps and simulated seconds summed over the robots.

For comparison it also runs both backends on the numpy kernels (the compiled kernels' oracle) with
the quadprog solver, as ``pybullet_numpy`` and ``srb_numpy``, and PyBullet on ground truth and the
time-based schedule (no estimator, no observer), as ``pybullet_ground_truth``. Each is run
``--repeats`` times (default 3, the same seeded episode each time) and reported by the median run,
every run's rate listed as well: on a shared host single runs scatter by tens of percent.

``--memory`` adds, per backend (pybullet, srb), measured in a fresh process each: the resident
memory (VmRSS of /proc/self/status) added per env (``--memory-envs`` more envs built, reset and
run for 2 s after one warmed-up env, the increment divided by their number), and its growth over
a run of ``--memory-steps`` (default 10 000) decisions of one env, zero actions, reset at each
episode's end, from after a warm-up of one episode (or of the run's length, if shorter). 10 000
PyBullet decisions (400 simulated s) take minutes.

Besides the wall-clock rates each row has simulated seconds per CPU second of the process, the rate
of one core whatever else shares it, and CPU seconds per wall second (below 1: it waited for a core).

It prints a table, or with ``--json`` one object with a row per name above (``"pybullet"``,
``"srb"``, ``"pybullet_numpy"``, ``"srb_numpy"``, ``"pybullet_ground_truth"``, ``"srb_vector"``),
each ``{"steps_per_s": .., "sim_s_per_wall_s": .., "sim_seconds": .., "sim_s_per_wall_s_runs": [..],
"sim_s_per_cpu_s": .., "cpu_s_per_wall_s": ..}`` (the vector's also ``"num_envs": K``), and
``"machine"``; with ``--memory`` also ``"memory": {"pybullet": {"rss_per_env_mib": .., "envs": ..,
"rss_after_warmup_mib": .., "rss_after_steps_mib": .., "rss_growth_mib": .., "steps": ..}, "srb":
{..}}`` (MiB = 2^20 bytes; a vector's ``steps_per_s`` counts every robot's decisions).
Targets: pybullet >= 8 simulated seconds per wall second, srb >= 60, srb_vector >= 150 per core.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import gymnasium
import numpy as np
from tqdm import tqdm

import envs  # noqa: F401 - registers the ids
from envs.vector_srb import SRBVectorEnv
from rfmpc import jit
from rfmpc.cli_args import int_at_least

ENV_ID = "Panther/Trot-v0"
TARGETS = {"pybullet": 8.0, "srb": 60.0}
ORACLE = {"kernels": "numpy", "qp_solver": "quadprog"}
"""The ``*_numpy`` rows: the numpy kernels (the compiled ones' oracle) and the quadprog solver."""
VECTOR_TARGET = 150.0
"""srb_vector: simulated seconds summed over the robots per wall second, on one core."""
WARMUP_S = 1.0
"""Simulated seconds each env runs untimed before its timed runs: numba loads (or compiles) a
kernel at its first call, and the first second of a trot calls every kernel of the timed runs."""
MEMORY_BACKENDS = ("pybullet", "srb")
ADDED_ENV_DECISIONS = 50
"""Decisions each env added for the RSS per env runs (2 s: past the start-up stance, through the
trot's contact patterns, whose QP data the controller keeps)."""
_MIB = 2.0**20


def measure(
    backend: str,
    seconds: float,
    seed: int = 0,
    repeats: int = 1,
    progress=None,
    kernels: str = "numba",
    **options,
) -> dict:
    """Step ``Panther/Trot-v0`` on ``backend`` for ``seconds`` of simulated time with zero actions,
    ``repeats`` times from the same seeded reset, in one env (``options``: more keyword arguments of
    the env) built and run on ``kernels`` (:mod:`rfmpc.jit`); the rates of :func:`_rates`.
    ``progress`` (a tqdm bar) advances after each run."""
    with jit.kernels(kernels):
        return _measure(backend, seconds, seed, repeats, progress, **options)


def _measure(backend: str, seconds: float, seed: int, repeats: int, progress, **options) -> dict:
    env = gymnasium.make(ENV_ID, backend=backend, **options)
    decision_s = env.unwrapped.decision_period_s
    steps = max(1, round(seconds / decision_s))
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    env.reset(seed=seed)
    for _ in range(min(steps, round(WARMUP_S / decision_s))):
        env.step(action)
    walls, cpus = [], []
    for _ in range(repeats):
        env.reset(seed=seed)
        start, cpu = time.perf_counter(), time.process_time()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                raise RuntimeError(f"the baseline trot ended early on {backend}")
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
        if progress is not None:
            progress.update()
    env.close()
    return _rates(steps, steps * decision_s, walls, cpus)


def measure_vector(num_envs: int, seconds: float, seed: int = 0, repeats: int = 1, progress=None) -> dict:
    """:func:`measure` of ``num_envs`` srb robots in one :class:`envs.vector_srb.SRBVectorEnv`
    (robot i seeded ``seed + i``), each for ``seconds`` of simulated time: steps and simulated
    seconds summed over the robots (``sim_seconds``: per robot), and ``num_envs``."""
    vec = SRBVectorEnv(ENV_ID, num_envs)
    decision_s = vec.envs[0].decision_period_s
    steps = max(1, round(seconds / decision_s))
    actions = np.zeros(vec.action_space.shape, dtype=np.float32)
    vec.reset(seed=seed)
    for _ in range(min(steps, round(WARMUP_S / decision_s))):
        vec.step(actions)
    walls, cpus = [], []
    for _ in range(repeats):
        vec.reset(seed=seed)
        start, cpu = time.perf_counter(), time.process_time()
        for _ in range(steps):
            _, _, terminated, truncated, _ = vec.step(actions)
            if terminated.any() or truncated.any():
                raise RuntimeError("the baseline trot ended early on a robot of the srb vector env")
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
        if progress is not None:
            progress.update()
    vec.close()
    rates = _rates(num_envs * steps, num_envs * steps * decision_s, walls, cpus)
    return rates | {"sim_seconds": round(steps * decision_s, 2), "num_envs": num_envs}


def _rates(steps: int, sim_s: float, walls: list[float], cpus: list[float]) -> dict:
    """Rates of ``steps`` decisions, ``sim_s`` simulated seconds, run once per entry of ``walls``
    (wall-clock [s]) and ``cpus`` (this process's CPU time [s]): the median run's steps and
    simulated seconds per wall second, every run's simulated seconds per wall second, simulated
    seconds per CPU second (what one core gives, whatever else shares it) and CPU seconds per
    wall second (below 1: the process waited for a shared core)."""
    wall, cpu = float(np.median(walls)), float(np.median(cpus))
    return {
        "steps_per_s": round(steps / wall, 1),
        "sim_s_per_wall_s": round(sim_s / wall, 2),
        "sim_seconds": round(sim_s, 2),
        "sim_s_per_wall_s_runs": [round(sim_s / w, 2) for w in walls],
        "sim_s_per_cpu_s": round(sim_s / cpu, 2),
        "cpu_s_per_wall_s": round(cpu / wall, 2),
    }


def rss_bytes() -> int:
    """This process's resident memory now (VmRSS of /proc/self/status) [bytes].

    Raises:
        RuntimeError: /proc/self/status has no VmRSS (not Linux).
    """
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024  # the kernel writes kB
    except OSError:
        pass
    raise RuntimeError("the memory benchmark reads VmRSS from /proc/self/status (Linux)")


def _run(env: gymnasium.Env, steps: int) -> None:
    """``steps`` zero-action decisions of ``env``, reset whenever an episode ends."""
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()


def memory_footprint(backend: str, envs_added: int, steps: int, seed: int = 0) -> dict:
    """Resident memory of ``Panther/Trot-v0`` envs on ``backend`` in this process [MiB].

    One env is made, reset and stepped for a warm-up of one episode (or ``steps``, if fewer); then
    ``envs_added`` more are made, reset, run for :data:`ADDED_ENV_DECISIONS` (or ``steps``) and
    kept (``rss_per_env_mib``: the increment per env); then the first env runs ``steps`` decisions
    (reset at each episode's end) and ``rss_growth_mib`` is the resident memory after them less
    that before them. Run it in a fresh process: memory freed earlier in a process absorbs later
    allocations.
    """
    env = gymnasium.make(ENV_ID, backend=backend)
    env.reset(seed=seed)
    _run(env, min(env.spec.max_episode_steps, steps))
    before = rss_bytes()
    added = [gymnasium.make(ENV_ID, backend=backend) for _ in range(envs_added)]
    for i, other in enumerate(added):
        other.reset(seed=seed + 1 + i)
        _run(other, min(ADDED_ENV_DECISIONS, steps))
    warm = rss_bytes()
    per_env = (warm - before) / envs_added
    _run(env, steps)
    after = rss_bytes()
    for each in (env, *added):
        each.close()
    return {
        "rss_per_env_mib": round(per_env / _MIB, 3),
        "envs": envs_added,
        "rss_after_warmup_mib": round(warm / _MIB, 1),
        "rss_after_steps_mib": round(after / _MIB, 1),
        "rss_growth_mib": round((after - warm) / _MIB, 3),
        "steps": steps,
    }


def measure_memory(envs_added: int, steps: int, progress=None) -> dict:
    """:func:`memory_footprint` of each backend, each in a fresh (spawned) process."""
    results = {}
    context = multiprocessing.get_context("spawn")
    for backend in MEMORY_BACKENDS:
        with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
            results[backend] = pool.submit(memory_footprint, backend, envs_added, steps).result()
        if progress is not None:
            progress.update()
    return results


def _print_table(results: dict, args: argparse.Namespace) -> None:
    print(f"{'backend':22} {'steps/s':>9} {'sim s / wall s':>15} {'sim s / CPU s':>14} {'target':>7}   runs")
    rows = (
        *TARGETS.items(), *((f"{backend}_numpy", None) for backend in TARGETS),
        ("pybullet_ground_truth", None), ("srb_vector", VECTOR_TARGET),
    )  # fmt: skip
    for backend, target in rows:
        r = results[backend]
        goal = "" if target is None else f"{target:.1f}"
        runs = " ".join(f"{x:.2f}" for x in r["sim_s_per_wall_s_runs"])
        name = f"srb_vector ({args.vector_envs})" if backend == "srb_vector" else backend
        print(
            f"{name:22} {r['steps_per_s']:>9.1f} {r['sim_s_per_wall_s']:>15.2f} "
            f"{r['sim_s_per_cpu_s']:>14.2f} {goal:>7}   {runs}"
        )
    print(
        f"{ENV_ID}, zero action, {args.seconds:g} simulated s per run (per robot), median of "
        f"{args.repeats}; *_numpy: the numpy kernels (the oracle) and quadprog; "
        f"srb_vector: steps and simulated s summed over its robots, on one core; "
        f"{results['machine']}"
    )
    if "memory" not in results:
        return
    print()
    print(f"{'backend':22} {'RSS/env MiB':>12} {'after warm-up':>14} {'after steps':>12} {'growth MiB':>11}")
    for backend, m in results["memory"].items():
        print(
            f"{backend:22} {m['rss_per_env_mib']:>12.2f} {m['rss_after_warmup_mib']:>14.1f} "
            f"{m['rss_after_steps_mib']:>12.1f} {m['rss_growth_mib']:>11.2f}"
        )
    m = results["memory"][MEMORY_BACKENDS[0]]
    print(f"resident memory (VmRSS): per env over {m['envs']} more envs; growth over {m['steps']} decisions")


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    summary = " ".join(__doc__.split("\n\n")[0].split())
    parser = argparse.ArgumentParser(prog="python -m envs.bench", description=summary)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--seconds", type=float, default=8.0, help="simulated seconds per backend (<= 10)")
    count = int_at_least(1)
    parser.add_argument("--repeats", type=count, default=3, help="runs per backend, the median reported")
    parser.add_argument("--vector-envs", type=count, default=16, help="robots of the srb vector env")
    parser.add_argument("--memory", action="store_true", help="also measure resident memory (minutes)")
    parser.add_argument("--memory-envs", type=count, default=4, help="envs built for the RSS per env")
    parser.add_argument("--memory-steps", type=count, default=10_000, help="decisions of the RSS growth run")
    args = parser.parse_args(argv)
    if not 0.0 < args.seconds <= 10.0:
        parser.error("--seconds must be in (0, 10] (one episode)")
    quiet = not sys.stderr.isatty()
    runs = 6 * args.repeats + (len(MEMORY_BACKENDS) if args.memory else 0)
    with tqdm(total=runs, desc="envs.bench", unit="run", leave=False, disable=quiet) as bar:
        results: dict[str, object] = {
            backend: measure(backend, args.seconds, repeats=args.repeats, progress=bar) for backend in TARGETS
        }
        for backend in TARGETS:
            results[f"{backend}_numpy"] = measure(
                backend, args.seconds, repeats=args.repeats, progress=bar, **ORACLE
            )
        results["pybullet_ground_truth"] = measure(
            "pybullet", args.seconds, repeats=args.repeats, progress=bar, state_source="ground_truth",
            contact_detection="schedule",
        )  # fmt: skip
        results["srb_vector"] = measure_vector(
            args.vector_envs, args.seconds, repeats=args.repeats, progress=bar
        )
        if args.memory:
            results["memory"] = measure_memory(args.memory_envs, args.memory_steps, progress=bar)
    results["machine"] = f"{platform.processor() or platform.machine()}, {platform.python_version()}"
    if args.json:
        print(json.dumps(results))
        return
    _print_table(results, args)


if __name__ == "__main__":
    main()
