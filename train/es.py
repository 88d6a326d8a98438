"""An evolution strategy over RF-MPC: a gait table conditioned on the commanded speed, learned by
CMA-ES on a benchmark's own measures (the speed sweep or the disturbances).

::

    python -m train es --out DIR [--task speed-sweep|disturbances] [--action NAME]
        [--episodes-per-candidate E] [--knots 0.2 0.5 0.8 1.1 1.4 1.6] [--generations 6]
        [--population 8] [--sigma 0.4] [--seed 0] [--workers K] [--seconds 10]
        [--resume DIR/checkpoint.pkl] [--init TABLE.json]

**The policy** (:class:`GaitTable`). An action of :class:`policies.actions.GaitPresetSwingAction`
(19 entries: the gait preset, gait timing, footholds, body offsets and the swing apex height; or
its variant with twice the timing range, :data:`policies.actions.GAIT_PRESET_SWING_WIDE`) that
depends only on
the commanded forward speed vx, the observation's entry :data:`COMMAND_VX_INDEX`: piecewise linear
between the speed knots, constant beyond them, and constant within an episode. This is the shape of
the gait policies that pick gait and timing from the commanded speed (e.g. Yang et al., CoRL 2021,
who also trained theirs with an evolution strategy). :data:`TUNED_ENTRIES` are learned: the preset,
stance and swing durations, the velocity-command offset, body height and pitch, and the swing apex
height; the per-leg phase
shifts and the foothold residuals stay zero (a constant phase shift would drift the gait every
decision).

**Training.** One CMA-ES (the ``cmaes`` package, bounds [-1, 1]) per knot, all in lockstep: every
generation each asks for ``--population`` candidates, and each candidate runs E benchmark
episodes (``train.benchmark.run_episode`` on PyBullet with the robot's estimator and observer: the
cost of transport needs its motors). A speed-sweep episode runs at the knot's speed, 1 m/s^2 ramp
from the stand; a disturbances episode is a draw of that benchmark (pushes, friction, mass, lateral
and yaw commands) on the run's seed with its forward command set to the knot's speed, the same E
draws for every candidate of a knot in a generation (:func:`_jobs`). A candidate's cost is the mean
of :func:`episode_cost` over its episodes: a fall costs 10 to 20 (the earlier, the more), a
surviving episode its cost of transport plus :data:`VELOCITY_PENALTY` per m/s of mean velocity
error beyond :data:`VELOCITY_TOLERANCE_MPS`. The search starts at the cheapest pure preset at
the knot (E episodes of each) and the final table is each CMA-ES's mean. ``--init TABLE.json``
starts each knot's search at the values of an earlier table instead (the same knots; entries it
lacks start at 0), with no preset probe. Episode e of a run resets with seed ``seed * 1000 + e``
(``train.benchmark.episode_seed``), disjoint from the held-out benchmark seed 10000 for any
``--seed`` below 10000.

**Output** in ``--out``: ``model.zip`` (the table as a stable-baselines3 PPO ``MlpPolicy``: one
hidden ReLU layer of one unit per knot reading only the speed command, whose output layer holds
the table exactly, :func:`table_model`; ``train.benchmark``, ``train.evaluate`` and
``policies.export`` load it like any PPO policy) with ``model.meta.json``; ``table.json`` (knots,
entries, values, and the run's config); ``progress.csv`` (per generation and knot: mean and best
cost, survival, mean cost of transport and velocity error of the survivors, sigma, wall time);
``curve.png``; ``checkpoint.pkl`` after every generation (the optimisers and the history), which
``--resume`` continues up to ``--generations``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import pickle
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from policies.actions import GAIT_PRESET_SWING_WIDE, GaitPresetSwingAction
from policies.export import OneLineArgumentParser
from rfmpc.cli_args import finite_float, int_at_least, seed_int
from train.benchmark_env import HELD_OUT_SEEDS

COMMAND_VX_INDEX = 48
"""Index of the commanded forward speed vx [m/s] in a velocity env's observation (after the body
state 16, joints 24 and gait phase 8)."""
ACTION = GaitPresetSwingAction()
ACTIONS = (ACTION.name, GAIT_PRESET_SWING_WIDE.name)
"""The 19-entry parameterisations a table may act in (the same entries; the second with stance and
swing durations of +-60 % at +-1 instead of +-30 %)."""
TUNED_ENTRIES = (0, 1, 2, 15, 16, 17, 18)
"""Entries of the 19-entry action the evolution strategy sets: gait preset, stance and swing
duration, velocity-command offset, body height and pitch offsets, swing apex height."""
STEP_SCALES = (0.5, 0.33, 0.33, 1.0, 1.0, 0.33, 1.0)
"""CMA-ES's initial standard deviation of each of :data:`TUNED_ENTRIES`, in units of ``sigma``:
small on the preset (so that a search started on a preset stays mostly on it), the timing and the
pitch, to which the bound is sensitive (measured: at 1.4 m/s every bound candidate with
``sigma`` 0.3 on all entries fell)."""
PRESET_ENTRIES = {"own gait": 0.0, "running_trot": 0.5, "bound": 5.0 / 6.0}
"""Entry 0 of :class:`policies.actions.GaitPresetSwingAction` that picks each pure preset (mid-range)."""
TASKS = ("speed-sweep", "disturbances")
"""The benchmarks whose episodes score the candidates."""
BACKEND = "pybullet"
FALL_COST = 10.0
"""Cost of a fall at the episode's end; one at the start costs twice this."""
VELOCITY_TOLERANCE_MPS = 0.07
VELOCITY_PENALTY = 10.0
"""Cost per m/s of mean velocity error beyond :data:`VELOCITY_TOLERANCE_MPS`."""
MAX_EPISODES_PER_SEED = 1000
CHECKPOINT_NAME = "checkpoint.pkl"


@dataclass(frozen=True)
class GaitTable:
    """A speed-conditioned constant action, callable as a policy: observation -> action.

    Attributes:
        knots_mps: (K,) increasing commanded forward speeds [m/s].
        values: (K, A) the action at each knot (A entries of the action ``action_name``), in [-1, 1].
    """

    knots_mps: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]
    action_name: str = ACTION.name

    def action(self, vx_mps: float) -> np.ndarray:
        """(A,) float32 the action at commanded speed ``vx_mps`` (linear between knots, constant beyond)."""
        values = np.asarray(self.values, dtype=float)
        knots = np.asarray(self.knots_mps, dtype=float)
        return np.array([np.interp(vx_mps, knots, column) for column in values.T], dtype=np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """(A,) the action for observation ``obs`` (its speed command)."""
        return self.action(float(obs[COMMAND_VX_INDEX]))


def candidate_cost(results: list[dict], seconds: float) -> float:
    """A candidate's cost: the mean :func:`episode_cost` of its episodes."""
    return float(np.mean([episode_cost(result, seconds) for result in results]))


def episode_cost(result: dict, seconds: float) -> float:
    """The cost of one ``train.benchmark.run_episode`` result (lower is better, see the module docstring)."""
    if not result["survived"]:
        fell_at = float(result.get("fell_at_s", 0.0))
        return FALL_COST * (2.0 - min(fell_at / seconds, 1.0))
    error = result["mean_vel_error_mps"]
    cot = result["cost_of_transport"]
    if not (math.isfinite(error) and math.isfinite(cot)):
        return FALL_COST
    return cot + VELOCITY_PENALTY * max(0.0, error - VELOCITY_TOLERANCE_MPS)


@dataclass(frozen=True)
class ESConfig:
    """A gait-table run (see the module docstring).

    Attributes:
        out_dir: where the model, table, progress and checkpoint go.
        knots_mps: commanded speeds [m/s] of the table's knots, increasing, within the sweep's range.
        generations: CMA-ES generations (all knots in lockstep).
        population: candidates per knot and generation.
        sigma: CMA-ES's initial step size, in action units (entries in [-1, 1]).
        seed: seeds the optimisers and the episodes' resets.
        workers: episodes run in parallel over this many processes.
        seconds: length of each episode [s].
        init: a ``table.json`` whose values start the search (None: the cheapest pure preset).
        task: the benchmark of the episodes (:data:`TASKS`).
        action: the parameterisation the table acts in (:data:`ACTIONS`).
        episodes_per_candidate: episodes each candidate runs (its cost their mean).
    """

    out_dir: str = "runs/es"
    knots_mps: tuple[float, ...] = (0.2, 0.5, 0.8, 1.1, 1.4, 1.6)
    generations: int = 6
    population: int = 8
    sigma: float = 0.4
    seed: int = 0
    workers: int = 2
    seconds: float = 10.0
    resume: str | None = field(default=None, compare=False)
    init: str | None = None
    task: str = "speed-sweep"
    action: str = ACTION.name
    episodes_per_candidate: int = 1

    def __post_init__(self) -> None:
        if self.task not in TASKS or self.action not in ACTIONS:
            raise ValueError(
                f"task must be one of {TASKS} and action one of {ACTIONS}, got {self.task!r}, {self.action!r}"
            )
        if self.seed in HELD_OUT_SEEDS:
            raise ValueError(f"seed {self.seed} is a held-out benchmark seed {HELD_OUT_SEEDS}: use another")
        if not (isinstance(self.episodes_per_candidate, int) and self.episodes_per_candidate >= 1):
            raise ValueError(
                f"episodes_per_candidate must be an integer >= 1, got {self.episodes_per_candidate!r}"
            )
        knots = np.asarray(self.knots_mps, dtype=float)
        if knots.ndim != 1 or knots.size < 1 or not np.isfinite(knots).all() or (np.diff(knots) <= 0).any():
            raise ValueError(f"knots_mps must be increasing finite speeds, got {self.knots_mps!r}")
        if self.generations < 1 or self.population < 4 or self.workers < 1:
            raise ValueError(
                f"generations >= 1, population >= 4 and workers >= 1 needed, got "
                f"{self.generations}, {self.population}, {self.workers}"
            )
        if not (math.isfinite(self.sigma) and 0.0 < self.sigma <= 2.0):
            raise ValueError(f"sigma must be in (0, 2], got {self.sigma}")
        if (
            len(self.knots_mps)
            * self.episodes_per_candidate
            * (len(PRESET_ENTRIES) + self.generations * self.population)
            > MAX_EPISODES_PER_SEED
        ):
            raise ValueError(
                f"knots * episodes_per_candidate * (3 + generations * population) must be at most "
                f"{MAX_EPISODES_PER_SEED} (the episodes of one seed)"
            )


def table_from_means(knots_mps, means: list[np.ndarray], action: str = ACTION.name) -> GaitTable:
    """The gait table in ``action`` whose :data:`TUNED_ENTRIES` at knot k are ``means[k]`` (the
    rest zero)."""
    values = np.zeros((len(knots_mps), ACTION.size))
    values[:, list(TUNED_ENTRIES)] = np.asarray(means, dtype=float)
    knots = tuple(float(v) for v in knots_mps)
    return GaitTable(knots, tuple(map(tuple, np.clip(values, -1.0, 1.0))), action)


def table_model(table: GaitTable, env):
    """A stable-baselines3 PPO whose deterministic action is exactly ``table``'s.

    The actor is one hidden ReLU layer of K units, unit k = relu(vx - c_k) (c_k the knots, vx the
    observation's speed command), and an output layer y_0 + sum_k (s_k - s_{k-1}) relu(vx - c_k)
    with s_k the slope after knot k (0 before the first and after the last): the piecewise-linear
    table, constant beyond its knots. The critic is untrained.
    """
    import torch
    from stable_baselines3 import PPO

    knots = np.asarray(table.knots_mps, dtype=float)
    values = np.asarray(table.values, dtype=float)
    slopes = np.zeros((len(knots) + 1, values.shape[1]))  # slopes[k + 1]: after knot k
    if len(knots) > 1:
        slopes[1:-1] = np.diff(values, axis=0) / np.diff(knots)[:, None]
    model = PPO(
        "MlpPolicy",
        env,
        policy_kwargs={
            "net_arch": {"pi": [len(knots)], "vf": [64, 64]},
            "activation_fn": torch.nn.ReLU,
            "log_std_init": -3.0,
        },
        device="cpu",
        seed=0,
    )
    hidden = model.policy.mlp_extractor.policy_net[0]
    out = model.policy.action_net
    with torch.no_grad():
        hidden.weight.zero_()
        hidden.weight[:, COMMAND_VX_INDEX] = 1.0
        hidden.bias.copy_(torch.as_tensor(-knots, dtype=torch.float32))
        out.weight.copy_(torch.as_tensor((slopes[1:] - slopes[:-1]).T, dtype=torch.float32))
        out.bias.copy_(torch.as_tensor(values[0], dtype=torch.float32))
    return model


# --- training -------------------------------------------------------------------------------------
def _conditions(config: ESConfig, vx: float, index: int) -> dict:
    """An episode's conditions at commanded speed ``vx``: the speed alone for the speed sweep; for
    the disturbances, draw ``index`` of the task's distribution on ``config.seed`` with its speed
    set to ``vx``."""
    if config.task == "speed-sweep":
        return {"vx_mps": float(vx)}
    from train.benchmark import BENCHMARKS, draw_conditions

    benchmark = BENCHMARKS[config.task]
    return {**draw_conditions(benchmark, benchmark.ranges, config.seed, index), "vx_mps": float(vx)}


def _jobs(config: ESConfig, first_episode: int, candidates: list[list[np.ndarray]]) -> list[tuple]:
    """``train.benchmark.run_episode`` jobs: episode j of candidate i of knot k at that knot's
    speed, episode indices counting from ``first_episode`` knot by knot, candidate by candidate.
    Every candidate of a knot runs the same E drawn conditions (common random numbers: the
    candidates are ranked on the same pushes)."""
    jobs, per = [], config.episodes_per_candidate
    for k, vx in enumerate(config.knots_mps):
        block = first_episode + k * len(candidates[k]) * per
        conditions = [_conditions(config, vx, block + j) for j in range(per)]
        for i, x in enumerate(candidates[k]):
            for j in range(per):
                jobs.append((config.task, table_from_means((vx,), [x], config.action), config.seed,
                             block + i * per + j, conditions[j], BACKEND, config.seconds))  # fmt: skip
    return jobs


def _candidate_costs(config: ESConfig, results: list[dict], knot: int, count: int) -> list[float]:
    """The costs of knot ``knot``'s ``count`` candidates from the results of :func:`_jobs`."""
    per = config.episodes_per_candidate
    first = knot * count * per
    return [
        candidate_cost(results[first + i * per : first + (i + 1) * per], config.seconds) for i in range(count)
    ]


def initial_means(path: str, knots_mps) -> list[np.ndarray]:
    """The :data:`TUNED_ENTRIES` of a saved ``table.json`` at each knot (entries it lacks: 0).

    Raises:
        ValueError: the file is not a gait table, or its knots are not ``knots_mps``.
    """
    try:
        saved = json.loads(Path(path).read_text())
        knots, values = list(map(float, saved["knots_mps"])), np.asarray(saved["values"], dtype=float)
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"--init {path}: not a gait table ({error})") from None
    if knots != [float(k) for k in knots_mps] or values.ndim != 2 or len(values) != len(knots):
        raise ValueError(f"--init {path}: its knots {knots} are not the run's {list(knots_mps)}")
    wide = np.zeros((len(knots), ACTION.size))
    wide[:, : min(values.shape[1], ACTION.size)] = values[:, : ACTION.size]
    return [np.clip(row[list(TUNED_ENTRIES)], -1.0, 1.0) for row in wide]


def _new_state(config: ESConfig) -> dict:
    """Start each knot's CMA-ES: at ``config.init``'s values, or at the cheapest pure preset there
    (one episode of each)."""
    from cmaes import CMA

    from train.benchmark import run_all

    start, results = [], []
    if config.init is not None:
        means = initial_means(config.init, config.knots_mps)
        start = [{"knot_mps": vx, "init": config.init} for vx in config.knots_mps]
    else:
        starts = [np.array([entry] + [0.0] * (len(TUNED_ENTRIES) - 1)) for entry in PRESET_ENTRIES.values()]
        results = run_all(_jobs(config, 0, [starts] * len(config.knots_mps)), config.workers)
        means = []
        for k, vx in enumerate(config.knots_mps):
            costs = _candidate_costs(config, results, k, len(starts))
            best = int(np.argmin(costs))
            start.append({"knot_mps": vx, "preset": list(PRESET_ENTRIES)[best],
                          "costs": dict(zip(PRESET_ENTRIES, costs))})  # fmt: skip
            means.append(starts[best])
    bounds = np.tile([-1.0, 1.0], (len(TUNED_ENTRIES), 1))
    optimisers = []
    for k, mean in enumerate(means):
        seed = int(np.random.SeedSequence([config.seed, k]).generate_state(1)[0])
        optimisers.append(
            CMA(
                mean=mean, sigma=config.sigma, bounds=bounds, seed=seed, population_size=config.population,
                cov=np.diag(np.square(STEP_SCALES)),
            )
        )  # fmt: skip
    return {
        "config": asdict(config), "generation": 0, "optimisers": optimisers, "history": [], "start": start,
        "wall_s": 0.0, "episodes": len(results),
    }  # fmt: skip


def _load_state(config: ESConfig) -> dict:
    with open(config.resume, "rb") as f:
        state = pickle.load(f)
    trained = {
        k: v for k, v in state["config"].items() if k not in ("generations", "workers", "out_dir", "resume")
    }
    wanted = {k: v for k, v in asdict(config).items() if k in trained}
    if json.loads(json.dumps(trained)) != json.loads(json.dumps(wanted)):
        raise ValueError(f"--resume {config.resume} was trained with {trained}, not {wanted}")
    return state


def run_generation(config: ESConfig, state: dict) -> list[dict]:
    """Ask every knot's CMA-ES for candidates, run their episodes, tell the costs; returns the
    generation's rows of ``progress.csv``."""
    from train.benchmark import run_all

    knots, population = config.knots_mps, config.population
    generation = state["generation"]
    candidates = [[opt.ask() for _ in range(population)] for opt in state["optimisers"]]
    jobs = _jobs(config, state["episodes"], candidates)
    started = time.perf_counter()
    results = run_all(jobs, config.workers)
    wall = time.perf_counter() - started
    rows = []
    per = config.episodes_per_candidate
    for k, vx in enumerate(knots):
        batch = results[k * population * per : (k + 1) * population * per]
        costs = _candidate_costs(config, results, k, population)
        state["optimisers"][k].tell(list(zip(candidates[k], costs)))
        survivors = [result for result in batch if result["survived"]]
        rows.append(
            {
                "generation": generation,
                "knot_mps": vx,
                "mean_cost": float(np.mean(costs)),
                "best_cost": float(np.min(costs)),
                "survival": len(survivors) / len(batch),
                "mean_cot_survivors": _mean(survivors, "cost_of_transport"),
                "mean_vel_error_survivors": _mean(survivors, "mean_vel_error_mps"),
                "sigma": float(getattr(state["optimisers"][k], "_sigma", math.nan)),
                "mean": " ".join(f"{v:.3f}" for v in state["optimisers"][k].mean),
                "wall_s": round(wall, 1),
            }
        )
    state["generation"] += 1
    state["episodes"] += len(jobs)
    state["wall_s"] += wall
    state["history"].extend(rows)
    return rows


def _mean(results: list[dict], key: str) -> float:
    values = [r[key] for r in results if math.isfinite(r[key])]
    return float(np.mean(values)) if values else math.nan


def train(config: ESConfig) -> GaitTable:
    """Run (or resume) the evolution strategy and write the run into ``config.out_dir``.

    Raises:
        ValueError: ``config.resume`` was trained with other settings.
    """
    import gymnasium

    import envs  # noqa: F401 - the ids
    from train.policy_io import policy_metadata, write_metadata

    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    state = _load_state(config) if config.resume else _new_state(config)
    while state["generation"] < config.generations:
        rows = run_generation(config, state)
        _write_progress(out, state["history"])
        with open(out / CHECKPOINT_NAME, "wb") as f:
            pickle.dump(state, f)
        summary = ", ".join(f"{r['knot_mps']:.1f}: {r['mean_cost']:.3f}" for r in rows)
        done = f"generation {state['generation']}/{config.generations}"
        print(f"{done} ({rows[0]['wall_s']:.0f} s) mean cost {summary}")
    table = table_from_means(config.knots_mps, [opt.mean for opt in state["optimisers"]], config.action)
    env = gymnasium.make("Panther/Trot-v0", backend=BACKEND, action=config.action)
    try:
        model = table_model(table, env)
        metadata = policy_metadata(env)
    finally:
        env.close()
    model.save(out / "model.zip")
    write_metadata(out / "model.zip", metadata)
    (out / "table.json").write_text(
        json.dumps(
            {
                "knots_mps": list(table.knots_mps),
                "entries": list(range(ACTION.size)),
                "tuned_entries": list(TUNED_ENTRIES),
                "values": [list(row) for row in table.values],
                "config": asdict(config),
                "generations_done": state["generation"],
                "episodes": state["episodes"],
                "start": state["start"],
                "episode_wall_s": round(state["wall_s"], 1),
                "git_revision": _git_revision(),
            },
            indent=2,
        )
        + "\n"
    )
    _plot(out, state["history"], config.knots_mps)
    return table


def _git_revision() -> str | None:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def _write_progress(out: Path, history: list[dict]) -> None:
    with open(out / "progress.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)


def _plot(out: Path, history: list[dict], knots) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for vx in knots:
        rows = [r for r in history if r["knot_mps"] == vx]
        gens = [r["generation"] + 1 for r in rows]
        axes[0].plot(gens, [r["mean_cost"] for r in rows], marker="o", label=f"{vx:.1f} m/s")
        axes[1].plot(gens, [r["survival"] for r in rows], marker="o")
    axes[0].set(xlabel="generation", ylabel="mean episode cost", yscale="log")
    axes[1].set(xlabel="generation", ylabel="survival of the candidates", ylim=(-0.05, 1.05))
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "curve.png", dpi=110)
    plt.close(fig)


# --- command line ---------------------------------------------------------------------------------
def build_parser(prog: str = "python -m train.es") -> argparse.ArgumentParser:
    defaults = ESConfig()
    p = OneLineArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument(
        "--knots", type=finite_float, nargs="+", default=list(defaults.knots_mps), help="speeds [m/s]"
    )
    p.add_argument("--generations", type=int_at_least(1), default=defaults.generations)
    p.add_argument("--population", type=int_at_least(4), default=defaults.population)
    p.add_argument("--sigma", type=finite_float, default=defaults.sigma)
    p.add_argument("--seed", type=seed_int, default=defaults.seed)
    p.add_argument("--workers", type=int_at_least(1), default=defaults.workers)
    p.add_argument("--seconds", type=finite_float, default=defaults.seconds)
    p.add_argument("--resume", help="a checkpoint.pkl of an earlier run with the same settings")
    p.add_argument("--init", help="a table.json (same knots) whose values start the search")
    p.add_argument("--task", choices=TASKS, default=defaults.task, help="the benchmark of the episodes")
    p.add_argument("--action", choices=ACTIONS, default=defaults.action, help="the table's parameterisation")
    p.add_argument(
        "--episodes-per-candidate", type=int_at_least(1), default=defaults.episodes_per_candidate,
        help="episodes per candidate (its cost their mean; every candidate of a knot on the same draws)",
    )  # fmt: skip
    return p


def main(argv: list[str] | None = None, prog: str = "python -m train.es") -> int:
    """Entry point of ``python -m train.es`` (also ``python -m train es``); returns the exit status."""
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    if args.resume is not None and not Path(args.resume).is_file():
        parser.error(f"--resume {args.resume}: no such file")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        parser.error(f"--out {args.out} is a file")
    if not 0.0 < args.seconds <= 60.0:
        parser.error(f"--seconds must be in (0, 60], got {args.seconds:g}")
    try:
        config = ESConfig(
            out_dir=args.out, knots_mps=tuple(args.knots), generations=args.generations,
            population=args.population, sigma=args.sigma, seed=args.seed, workers=args.workers,
            seconds=args.seconds, resume=args.resume, init=args.init, task=args.task, action=args.action,
            episodes_per_candidate=args.episodes_per_candidate,
        )  # fmt: skip
        if config.resume is not None:
            _load_state(config)  # refused before anything runs
        elif config.init is not None:
            initial_means(config.init, config.knots_mps)
    except (ValueError, OSError, pickle.UnpicklingError, KeyError, EOFError) as error:
        parser.error(f"{type(error).__name__}: {error}" if not isinstance(error, ValueError) else str(error))
    table = train(config)
    print(f"wrote {args.out}/model.zip, table.json, progress.csv, curve.png ({len(table.knots_mps)} knots)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
