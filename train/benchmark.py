"""Held-out benchmarks of a policy over RF-MPC: fixed condition distributions, seeded episode by
episode, so that two policies compare on the same draws.

::

    python -m train.benchmark TASK --policy baseline|preset:NAME|best-preset|PATH --episodes N
        --seed S --out DIR [--backend pybullet|srb] [--speed LO HI] [--push-N LO HI]
        [--friction LO HI] [--mass-scale LO HI] [--stage-mm LO HI] [--workers K] [--seconds T]
        [--calibration-episodes M] [--ray auto|local|ADDRESS]

Tasks (:data:`BENCHMARKS`):

- ``speed-sweep``: ``Panther/Trot-v0``, a forward command vx ~ U[0.2, 1.6] m/s reached by a
  1 m/s^2 ramp from the stand, 10 s.
- ``disturbances``: ``Panther/Trot-v0``, commands vx ~ U[-0.3, 0.8], vy ~ U[-0.2, 0.2] m/s, yaw
  rate ~ U[-0.5, 0.5] rad/s; friction ~ U[0.4, 1.0]; mass scale ~ U[0.9, 1.3]; two pushes of 0.2 s
  per 10 s episode, magnitude ~ U[40, 110] N, horizontal direction uniform, start uniform in
  [2, 9] s (the second at least 0.5 s after the first).
- ``backflip``: ``Panther/Backflip-v0``, stage height ~ U[50, 150] mm, mass scale ~ U[0.9, 1.15].

Episode k of seed S draws its conditions from ``numpy.random.default_rng([S, k])`` and resets the
environment with seed S * 1000 + k (:func:`episode_seed`), whatever the policy.

Policies: ``baseline`` (the zero action: the env's default gait, pure RF-MPC); ``preset:NAME``
(the zero action on another pure RF-MPC gait preset with its own Table II gains: ``walking_trot``,
``running_trot``, ``bound``; velocity tasks); ``best-preset`` (per drawn condition the preset that
a calibration run found best: every preset runs ``--calibration-episodes`` episodes on the
disjoint seed S + :data:`CALIBRATION_SEED_OFFSET`; each episode then takes the preset with the
highest survival, then the lowest cost of transport, over the five calibration episodes nearest to
its conditions, each condition scaled by its range); ``pretrained:NAME`` (a policy shipped in
:mod:`policies.pretrained`); a path to a policy trained by ``python -m train``.

Measures per episode: ``survived`` (no fall, or for the backflip its ``success``, the landing),
``mean_vel_error_mps`` (the mean |v_xy - v_cmd| of the true body, sampled every decision, after the
ramp), ``cost_of_transport`` (the motors' energy, the integral of sum_j max(tau_j omega_j + 0.3
tau_j^2, 0) dt, over m g times the path length; PyBullet only), ``return``. ``metrics.json``
holds them per episode in seed order with the conditions drawn, and their means (velocity error and
cost of transport over the surviving episodes); ``benchmark.png`` plots survival and cost of
transport against each condition. Episodes run in parallel over ``--workers`` processes (default:
the machine's cores), or with ``--ray`` as Ray tasks over a cluster.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import gymnasium
import numpy as np

import envs  # noqa: F401 - registers the Panther ids
from envs.disturbance import Push, PushSequence
from policies.pretrained import PRETRAINED_PREFIX, resolve_policy
from rfmpc.cli_args import finite_float, int_at_least, seed_int
from rfmpc.errors import ConfigError
from rfmpc.robot import GRAVITY_MPS2, PANTHER
from rfmpc.so3 import rot_z

PRESETS = ("walking_trot", "running_trot", "bound")
CALIBRATION_SEED_OFFSET = 1_000_000
NEIGHBOURS = 5
PUSH_DURATION_S = 0.2
PUSH_GAP_S = 0.5
RAMP_SETTLE_S = 0.5
"""The velocity error counts from this long after the ramp's end [s]."""


@dataclass(frozen=True)
class Benchmark:
    """One benchmark: its environment and the uniform ranges of what each episode draws."""

    env_id: str
    seconds: float
    ranges: dict[str, tuple[float, float]]
    pushes: int = 0
    accel_mps2: float | None = None
    options: tuple[str, ...] = field(default=())
    """The range options (``--speed`` ...) that apply."""


BENCHMARKS = {
    "speed-sweep": Benchmark(
        "Panther/Trot-v0",
        10.0,
        {"vx_mps": (0.2, 1.6)},
        accel_mps2=1.0,
        options=("speed", "friction", "mass_scale"),
    ),
    "disturbances": Benchmark(
        "Panther/Trot-v0",
        10.0,
        {
            "vx_mps": (-0.3, 0.8),
            "vy_mps": (-0.2, 0.2),
            "yaw_rate_radps": (-0.5, 0.5),
            "friction": (0.4, 1.0),
            "mass_scale": (0.9, 1.3),
            "push_N": (40.0, 110.0),
        },
        pushes=2,
        options=("speed", "push_N", "friction", "mass_scale"),
    ),
    "backflip": Benchmark(
        "Panther/Backflip-v0",
        2.0,
        {"stage_mm": (50.0, 150.0), "mass_scale": (0.9, 1.15)},
        options=("stage_mm", "mass_scale", "friction"),
    ),
}
OPTION_RANGE = {
    "speed": "vx_mps",
    "push_N": "push_N",
    "friction": "friction",
    "mass_scale": "mass_scale",
    "stage_mm": "stage_mm",
}
"""Range option -> the condition it sets."""


def episode_seed(seed: int, episode: int) -> int:
    """The environment's reset seed of episode ``episode`` of benchmark seed ``seed``."""
    return seed * 1000 + episode


def draw_conditions(
    benchmark: Benchmark, ranges: dict[str, tuple[float, float]], seed: int, episode: int
) -> dict:
    """The conditions of one episode, drawn from ``default_rng([seed, episode])``."""
    rng = np.random.default_rng([seed, episode])
    conditions = {name: float(rng.uniform(*ranges[name])) for name in sorted(ranges) if name != "push_N"}
    if benchmark.pushes:
        starts = sorted(rng.uniform(2.0, 9.0 - PUSH_GAP_S, size=benchmark.pushes))
        starts = [start + PUSH_GAP_S * i for i, start in enumerate(starts)]  # never overlapping
        conditions["pushes"] = [
            {
                "start_s": float(start),
                "magnitude_N": float(rng.uniform(*ranges["push_N"])),
                "direction_rad": float(rng.uniform(-math.pi, math.pi)),
            }
            for start in starts
        ]
    return conditions


# --- one episode ----------------------------------------------------------------------------------
_POLICIES: dict = {}


def _policy(spec, env):
    if callable(spec):
        return spec
    if spec == "baseline" or spec.startswith("preset:"):
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        return lambda obs: zero
    if spec not in _POLICIES:
        from train.policy_io import load_policy

        _POLICIES[spec] = load_policy(spec, env)
    return _POLICIES[spec]


def policy_action(policy) -> str | None:
    """The action parameterisation ``policy`` acts in: a callable's ``action_name``, a saved
    policy's (from the metadata beside it), None for the zero-action policies (the env's default)."""
    if callable(policy):
        return getattr(policy, "action_name", None)
    if policy in ("baseline", "best-preset") or policy.startswith("preset:"):
        return None
    from train.policy_io import trained_action

    return trained_action(policy)


def make_env(
    task: str, conditions: dict, backend: str, action: str | None = None, motion: str | None = None, **kwargs
):
    """The environment of one episode of ``task`` under ``conditions``, and its reset options.

    Args:
        task: a key of :data:`BENCHMARKS`.
        conditions: what :func:`draw_conditions` drew.
        backend: "pybullet" or "srb".
        action: the action parameterisation (velocity tasks; None: the env's default).
        motion: the gait preset (velocity tasks; None: the env's default gait).
        **kwargs: further arguments of ``gymnasium.make`` (e.g. ``max_episode_steps``).
    """
    import envs  # noqa: F401, F811 - the ids, also in a worker that unpickled this function by value

    benchmark = BENCHMARKS[task]
    kwargs = {
        "max_episode_steps": None,
        **kwargs,
        "backend": backend,
        "mass_scale": conditions.get("mass_scale", 1.0),
        "friction": conditions.get("friction", 1.0),
    }
    options: dict = {}
    if benchmark.env_id == "Panther/Backflip-v0":
        options["stage_mm"] = conditions["stage_mm"]
    else:
        kwargs["command"] = (
            conditions["vx_mps"],
            conditions.get("vy_mps", 0.0),
            conditions.get("yaw_rate_radps", 0.0),
        )
        if benchmark.accel_mps2 is not None:
            kwargs["ramp_accel_mps2"] = benchmark.accel_mps2
        if action is not None:
            kwargs["action"] = action
        if motion is not None:
            kwargs["motion"] = motion
        if "pushes" in conditions:
            kwargs["push"] = PushSequence(
                tuple(
                    Push(
                        (
                            p["magnitude_N"] * math.cos(p["direction_rad"]),
                            p["magnitude_N"] * math.sin(p["direction_rad"]),
                            0.0,
                        ),
                        p["start_s"],
                        PUSH_DURATION_S,
                    )
                    for p in conditions["pushes"]
                )
            )
    return gymnasium.make(benchmark.env_id, **kwargs), options


def run_episode(
    task: str, policy, seed: int, episode: int, conditions: dict, backend: str, seconds: float
) -> dict:
    """One episode's measures (see the module docstring). ``policy``: a ``--policy`` string, or a
    callable observation -> action with an optional ``action_name`` (its parameterisation). A fall
    also records ``fell_at_s``, the time of the fall [s]."""
    motion = policy.split(":", 1)[1] if isinstance(policy, str) and policy.startswith("preset:") else None
    env, options = make_env(task, conditions, backend, policy_action(policy), motion)
    try:
        act = _policy(policy, env)
        obs, _ = env.reset(seed=episode_seed(seed, episode), options=options or None)
        unwrapped = env.unwrapped
        period = unwrapped.decision_period_s
        steps = max(1, math.ceil(seconds / period - 1e-9))
        command = np.asarray(getattr(unwrapped, "command", np.zeros(3)), dtype=float)
        accel = BENCHMARKS[task].accel_mps2 or 0.5
        settled_s = max(abs(command[0]), abs(command[1])) / accel + RAMP_SETTLE_S
        total, errors, path, terminated, info = 0.0, [], 0.0, False, {}
        previous = unwrapped.plant.truth.p_com_world[:2].copy()
        for _ in range(steps):
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += float(reward)
            truth = unwrapped.plant.truth
            path += float(np.linalg.norm(truth.p_com_world[:2] - previous))
            previous = truth.p_com_world[:2].copy()
            if info["t"] >= settled_s and command.any():
                yaw = math.atan2(truth.R_world_from_body[1, 0], truth.R_world_from_body[0, 0])
                target = rot_z(yaw)[:2, :2] @ command[:2]
                errors.append(float(np.linalg.norm(truth.v_com_world[:2] - target)))
            if terminated or truncated:
                break
        result = {"episode": episode, "conditions": conditions, "return": total}
        if "outcome" in info:  # the backflip
            result["success"] = bool(info["outcome"]["landed"])
            result["survived"] = result["success"]
        else:
            result["survived"] = not terminated
            if terminated:
                result["fell_at_s"] = float(info["t"])
        result["mean_vel_error_mps"] = float(np.mean(errors)) if errors else math.nan
        work = getattr(unwrapped.plant, "motor_work_J", None)
        mass = PANTHER.mass_kg * conditions.get("mass_scale", 1.0)
        moved = path > 1e-3 and work is not None and "outcome" not in info
        result["cost_of_transport"] = work / (mass * GRAVITY_MPS2 * path) if moved else math.nan
        return result
    finally:
        env.close()


def _run(job: tuple) -> dict:
    return run_episode(*job)


def run_all(jobs: list[tuple], workers: int, ray_address: str | None = None) -> list[dict]:
    """Episodes in parallel, results in job order: as Ray tasks on the cluster at ``ray_address``
    (one CPU each), else in a fork pool of ``workers`` processes."""
    if ray_address is not None:
        import ray

        from train.ray_vec_env import connect

        connect(ray_address)
        remote = ray.remote(num_cpus=1)(_run)
        return ray.get([remote.remote(job) for job in jobs])
    if workers <= 1 or len(jobs) <= 1:
        return [_run(job) for job in jobs]
    with get_context("fork").Pool(min(workers, len(jobs))) as pool:
        return pool.map(_run, jobs, chunksize=1)


# --- best preset ------------------------------------------------------------------------------------
def _features(conditions: dict, ranges: dict[str, tuple[float, float]]) -> np.ndarray:
    """The conditions as a vector, each entry scaled by its range (pushes by their strongest)."""
    values = []
    for name in sorted(ranges):
        low, high = ranges[name]
        if name == "push_N":
            value = max(p["magnitude_N"] for p in conditions["pushes"])
        else:
            value = conditions[name]
        values.append((value - low) / max(high - low, 1e-9))
    return np.array(values)


def best_preset_choices(
    calibration: dict[str, list[dict]], conditions: list[dict], ranges: dict
) -> list[str]:
    """Per episode's conditions, the preset whose nearest calibration episodes survive most, then
    cost least (cost of transport, NaN counted as worst)."""
    names = sorted(calibration)
    reference = calibration[names[0]]
    points = np.array([_features(r["conditions"], ranges) for r in reference])
    choices = []
    for condition in conditions:
        nearest = np.argsort(np.linalg.norm(points - _features(condition, ranges), axis=1))[:NEIGHBOURS]
        scores = []
        for name in names:
            runs = [calibration[name][k] for k in nearest]
            survival = np.mean([r["survived"] for r in runs])
            cost = [
                r["cost_of_transport"]
                for r in runs
                if r["survived"] and math.isfinite(r["cost_of_transport"])
            ]
            scores.append((-survival, np.mean(cost) if cost else math.inf, name))
        choices.append(min(scores)[2])
    return choices


# --- summary and outputs ----------------------------------------------------------------------------
def summarise(results: list[dict]) -> dict:
    """Rates over all episodes, velocity error and cost of transport over the surviving ones."""
    survived = [r for r in results if r["survived"]]

    def mean(key: str, runs: list[dict]) -> float:
        values = [r[key] for r in runs if math.isfinite(r[key])]
        return float(np.mean(values)) if values else math.nan

    summary = {
        "survival_rate": float(np.mean([r["survived"] for r in results])),
        "mean_vel_error_mps": mean("mean_vel_error_mps", survived),
        "cost_of_transport": mean("cost_of_transport", survived),
        "mean_return": float(np.mean([r["return"] for r in results])),
    }
    if "success" in results[0]:
        summary["success_rate"] = float(np.mean([r["success"] for r in results]))
    return summary


def plot(results: list[dict], ranges: dict, title: str, out: Path) -> Path:
    """Survival (and cost of transport) of each episode against each condition it drew."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted(ranges)
    fig, axes = plt.subplots(2, len(names), figsize=(4.2 * len(names), 6.5), squeeze=False)
    for column, name in enumerate(names):
        if name == "push_N":
            x = [max(p["magnitude_N"] for p in r["conditions"]["pushes"]) for r in results]
            label = "strongest push [N]"
        else:
            x, label = [r["conditions"][name] for r in results], name
        survived = np.array([r["survived"] for r in results], dtype=float)
        axes[0, column].plot(
            x, survived + np.random.default_rng(0).uniform(-0.03, 0.03, len(x)), "o", alpha=0.6
        )
        axes[0, column].set_ylabel("survived (success)")
        axes[0, column].set_yticks([0, 1])
        axes[1, column].plot(x, [r["cost_of_transport"] for r in results], "o", alpha=0.6)
        axes[1, column].set_ylabel("cost of transport")
        axes[1, column].set_xlabel(label)
        for ax in axes[:, column]:
            ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    path = out / "benchmark.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    return value


# --- command line -----------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m train.benchmark", description=__doc__.split("\n\n")[0])
    p.add_argument("task", choices=sorted(BENCHMARKS), help="the benchmark")
    p.add_argument(
        "--policy",
        default="baseline",
        help="baseline, preset:NAME, best-preset, pretrained:NAME or a policy zip",
    )
    p.add_argument("--episodes", type=int_at_least(1), default=100, help="episodes (default 100)")
    p.add_argument("--seed", type=seed_int, default=0, help="benchmark seed (draws and resets)")
    p.add_argument("--out", type=Path, required=True, help="output folder (created)")
    p.add_argument("--backend", choices=("pybullet", "srb"), default="pybullet")
    for option in OPTION_RANGE:
        p.add_argument(
            f"--{option.replace('_', '-')}",
            dest=option,
            type=finite_float,
            nargs=2,
            metavar=("LO", "HI"),
            default=None,
            help=f"range of {OPTION_RANGE[option]}",
        )
    p.add_argument("--workers", type=int_at_least(1), default=os.cpu_count() or 1, help="parallel episodes")
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run the episodes as Ray tasks on the cluster at ADDRESS (auto, local, host:port)",
    )
    p.add_argument(
        "--seconds", type=finite_float, default=None, help="episode length [s] (default the task's)"
    )
    p.add_argument(
        "--calibration-episodes",
        type=int_at_least(1),
        default=None,
        help="best-preset: episodes per preset on the calibration seeds (default --episodes)",
    )
    return p


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    benchmark = BENCHMARKS[args.task]
    ranges = dict(benchmark.ranges)
    for option, condition in OPTION_RANGE.items():
        value = getattr(args, option)
        if value is None:
            continue
        if option not in benchmark.options:
            parser.error(f"--{option.replace('_', '-')} does not apply to {args.task}")
        low, high = value
        if not low <= high:
            parser.error(f"--{option.replace('_', '-')} needs LO <= HI, got {low:g} {high:g}")
        ranges[condition] = (low, high)
    args.ranges = ranges
    velocity = benchmark.env_id != "Panther/Backflip-v0"
    if args.policy.startswith("preset:"):
        name = args.policy.split(":", 1)[1]
        if not velocity or name not in PRESETS:
            parser.error(
                f"--policy preset:NAME needs a velocity task and NAME in {PRESETS}, got {args.policy!r}"
            )
    elif args.policy == "best-preset" and not velocity:
        parser.error("--policy best-preset needs a velocity task")
    elif args.policy.startswith(PRETRAINED_PREFIX):
        try:
            args.policy_spec = resolve_policy(args.policy)
        except ConfigError as error:
            parser.error(f"--policy {args.policy}: {error}")
    elif (
        args.policy not in ("baseline", "best-preset") and not Path(args.policy).with_suffix(".zip").exists()
    ):
        parser.error(
            f"--policy {args.policy!r}: no such file "
            "(baseline, preset:NAME, best-preset, pretrained:NAME or a zip)"
        )
    if not hasattr(args, "policy_spec"):
        args.policy_spec = args.policy
    if args.seconds is not None and not 0.0 < args.seconds <= 60.0:
        parser.error(f"--seconds must be in (0, 60], got {args.seconds:g}")
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out {args.out} is a file")
    return args


def main(argv: list[str] | None = None) -> dict:
    """Run a benchmark (see the module docstring); returns the metrics written."""
    args = parse_args(argv)
    benchmark = BENCHMARKS[args.task]
    seconds = benchmark.seconds if args.seconds is None else args.seconds
    started = time.perf_counter()
    conditions = [draw_conditions(benchmark, args.ranges, args.seed, k) for k in range(args.episodes)]
    policies = [args.policy_spec] * args.episodes
    calibration_summary = None
    if args.policy == "best-preset":
        count = args.calibration_episodes or args.episodes
        seed = args.seed + CALIBRATION_SEED_OFFSET
        drawn = [draw_conditions(benchmark, args.ranges, seed, k) for k in range(count)]
        jobs = [
            (args.task, f"preset:{name}", seed, k, drawn[k], args.backend, seconds)
            for name in PRESETS
            for k in range(count)
        ]
        runs = run_all(jobs, args.workers, args.ray)
        calibration = {name: runs[i * count : (i + 1) * count] for i, name in enumerate(PRESETS)}
        calibration_summary = {name: summarise(results) for name, results in calibration.items()}
        policies = [f"preset:{name}" for name in best_preset_choices(calibration, conditions, args.ranges)]
    jobs = [
        (args.task, policies[k], args.seed, k, conditions[k], args.backend, seconds)
        for k in range(args.episodes)
    ]
    results = run_all(jobs, args.workers, args.ray)
    if args.policy == "best-preset":
        for result, policy in zip(results, policies):
            result["preset"] = policy.split(":", 1)[1]
    metrics = {
        "task": args.task,
        "policy": args.policy,
        "episodes": args.episodes,
        "seed": args.seed,
        "backend": args.backend,
        "seconds": seconds,
        "ranges": args.ranges,
        **summarise(results),
        "wall_s": round(time.perf_counter() - started, 1),
        "per_episode": results,
    }
    if calibration_summary is not None:
        metrics["calibration"] = {"seed": args.seed + CALIBRATION_SEED_OFFSET, "presets": calibration_summary}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics.json").write_text(json.dumps(_jsonable(metrics), indent=2, allow_nan=False) + "\n")
    plot(
        results,
        args.ranges,
        f"{args.task}: {args.policy}, {args.episodes} episodes, seed {args.seed}",
        args.out,
    )
    rows = [
        (key, metrics[key])
        for key in (
            "survival_rate",
            "success_rate",
            "mean_vel_error_mps",
            "cost_of_transport",
            "mean_return",
            "wall_s",
        )
        if key in metrics
    ]
    print(f"{args.task} [{args.backend}] policy={args.policy} episodes={args.episodes} seed={args.seed}")
    for key, value in rows:
        print(f"  {key:<20} {value:.4g}" if isinstance(value, float) else f"  {key:<20} {value}")
    print(f"  wrote {args.out}/metrics.json, benchmark.png")
    return metrics


if __name__ == "__main__":
    main()
