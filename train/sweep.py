"""``python -m train.sweep``: a grid of hyperparameters times a set of seeds, as Ray Tune trials.

::

    python -m train.sweep ALGO --env ID --timesteps T --seeds 0 1 2 --out DIR
        [--grid learning_rate=3e-4,1e-3 log_std_init=-1,0 ...] [--ray auto|local|ADDRESS]
        [--cpus-per-trial 1] [--config FILE] [--<TrainConfig field> VALUE ...]

Trial ``k`` is the ``k``-th of the cartesian product of the ``--grid`` values (in the order given)
and, innermost, the ``--seeds``; it runs :func:`train.run.train`, exactly what ``python -m train``
runs, into ``DIR/trial_<k>/`` (the whole run folder, see :mod:`train.run`) and reports every
held-out evaluation (``eval.csv``'s rows: ``timesteps``, ``mean_return``, ``fall_fraction``, ...) to
Tune as it is written, the final model's last. The trials are a ``ray.tune.Tuner`` grid over
``k`` (``DIR/tune/`` holds Tune's own records), each with ``--cpus-per-trial`` CPUs, on the Ray
cluster at ``--ray`` (default ``local``: a Ray started for the sweep on this machine; ``auto``: the
one running here; or a cluster's address).

``--grid NAME=V1,V2,...`` takes any hyperparameter field of :class:`train.config.TrainConfig` that
``ALGO`` uses (``learning_rate``, ``log_std_init``, ``batch_size``, ``n_steps``, ``buffer_size``,
...; ``net_arch`` values are written ``64x64``), each value parsed as the command line parses it. The
other options and ``--config`` give the fields every trial shares, as for ``python -m train``.

At the end it prints one row per hyperparameter combination: the mean +- std (sample std over the
seeds) of the final held-out evaluation's return, of its fall fraction and of the trials' wall time
(``run_time_s``), and writes them to ``DIR/summary.csv`` and, with every trial's figures, to
``DIR/summary.json``. Bad input (grid syntax, an unknown or foreign hyperparameter, a combination
``TrainConfig`` refuses, Ray Tune not installed, a ``DIR`` that already holds a sweep) exits 2 with
one line before anything starts; failed trials are listed and the exit status is 1.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from policies.export import OneLineArgumentParser
from rfmpc.cli_args import positive_float, seed_int
from rfmpc.errors import ConfigError
from train.algorithms import ALGORITHMS, per_algorithm_fields
from train.cli import (
    REQUIRED,
    add_field_options,
    budget_notes,
    check_environment,
    check_output_dir,
    given_values,
)
from train.config import HYPERPARAMETERS, TrainConfig, option_of, parse_field
from train.run import SUMMARY_NAME

PROG = "python -m train.sweep"
TRIAL_FIELDS = ("seed", "out_dir", "resume", "vec_env", "ray_address")
"""Fields that are not options of the sweep: it sets the seed and folder of each trial, trains from
scratch, and its ``--ray`` is Tune's cluster (a config file may still set ``vec_env`` and
``ray_address`` for the trials' env copies)."""
SUMMARY_COLUMNS = ("seeds", "return_mean", "return_std", "fall_mean", "fall_std", "wall_s_mean", "wall_s_std")


@dataclass(frozen=True)
class Trial:
    """One trial: its index, hyperparameter combination (index and values), seed and config."""

    index: int
    combination: int
    values: dict[str, Any]
    seed: int
    config: TrainConfig


# --- the command line -----------------------------------------------------------------------------
def build_parser() -> OneLineArgumentParser:
    """The command-line interface (see the module docstring); its errors are one line, exit 2."""
    p = OneLineArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("algo", metavar="ALGO", choices=sorted(ALGORITHMS), help="one of %(choices)s")
    p.add_argument("--seeds", type=seed_int, nargs="+", required=True, help="the seeds of every combination")
    p.add_argument("--grid", nargs="+", default=[], metavar="NAME=V1,V2", help="hyperparameter values")
    p.add_argument("--out", required=True, help="the sweep folder: DIR/trial_<k>/, summary.csv, summary.json")
    p.add_argument(
        "--ray",
        dest="tune_address",
        default="local",
        metavar="ADDRESS",
        help="the Ray cluster: local, auto or an address",
    )
    p.add_argument("--cpus-per-trial", type=positive_float, default=1.0, help="CPUs Tune reserves per trial")
    p.add_argument(
        "--config", metavar="FILE", help="a JSON or TOML file of the trials' shared TrainConfig fields"
    )
    add_field_options(p, exclude=TRIAL_FIELDS)
    return p


def parse_grid(tokens: list[str], algo: str) -> dict[str, list[Any]]:
    """``NAME=V1,V2,...`` tokens as ``{name: [values]}`` (in the order given), each value parsed.

    Raises:
        ConfigError: bad syntax, an unknown name, one ``algo`` does not use, a repeated name or
            value, a bad value; one line naming the token.
    """
    grid: dict[str, list[Any]] = {}
    for token in tokens:
        name, equals, text = token.partition("=")
        parts = text.split(",")
        if not equals or not name or not all(parts):
            raise ConfigError(f"--grid {token!r}: write NAME=VALUE[,VALUE...] (e.g. learning_rate=3e-4,1e-3)")
        if name not in HYPERPARAMETERS:
            raise ConfigError(f"--grid {name}: not a hyperparameter; one of {', '.join(HYPERPARAMETERS)}")
        users = per_algorithm_fields().get(name, (algo,))
        if algo not in users:
            raise ConfigError(f"--grid {name} is a hyperparameter of {' and '.join(users)}, not of {algo}")
        if name in grid:
            raise ConfigError(f"--grid {name} is given twice")
        try:
            values = [parse_field(name, part) for part in parts]
        except ConfigError as error:
            raise ConfigError(f"--grid {error}") from None
        if len({json.dumps(v) for v in values}) < len(values):
            raise ConfigError(f"--grid {token!r} repeats a value")
        grid[name] = values
    return grid


def plan_trials(args: argparse.Namespace) -> tuple[list[Trial], list[str]]:
    """The trials of the parsed arguments, every config checked, creating nothing; and the warnings.

    Raises:
        ConfigError: one line (see the module docstring).
    """
    grid = parse_grid(args.grid, args.algo)
    shared = given_values(args)
    if "resume" in shared:
        raise ConfigError("--config: a sweep trains every trial from scratch; leave resume out")
    if "total_timesteps" not in shared:
        raise ConfigError(
            f"{option_of(REQUIRED[0])} is required (on the command line, or total_timesteps in --config)"
        )
    out = check_output_dir(args.out).absolute()
    if out.is_dir() and (any(out.glob("trial_*")) or (out / "summary.json").exists()):
        raise ConfigError(f"--out {args.out} already holds a sweep; give a new folder")
    trials, notes = [], []
    for combination, values in enumerate(itertools.product(*grid.values())):
        point = dict(zip(grid, values))
        for seed in args.seeds:
            index = len(trials)
            fields = shared | point | {"seed": seed, "out_dir": str(out / f"trial_{index}")}
            try:
                config = TrainConfig(**fields)
                notes += [note for note in budget_notes(config) if note not in notes]
            except ConfigError as error:
                shown = " ".join(f"{k}={v}" for k, v in point.items())
                raise ConfigError(f"--grid {shown}: {error}" if point else str(error)) from None
            trials.append(Trial(index, combination, point, seed, config))
    check_environment(trials[0].config)
    return trials, notes


# --- running --------------------------------------------------------------------------------------
def import_tune():
    """``ray`` and ``ray.tune``, imported now.

    Raises:
        ConfigError: Ray Tune is not installed (one line, how to install it).
    """
    try:
        import ray
        from ray import tune
    except ImportError:
        raise ConfigError("Ray Tune is not installed: pip install 'ray[tune]' (or the ray extra)") from None
    return ray, tune


def _trial(params: dict[str, int], trials: list[Trial], command: list[str]) -> None:
    """A Tune trial: train trial ``params["trial"]``, reporting each held-out evaluation."""
    from ray import tune

    from train.run import train

    trial = trials[params["trial"]]
    train(trial.config, on_eval=lambda row: tune.report(row | {"trial": trial.index}), command=command)


def run_trials(
    trials: list[Trial], address: str, cpus_per_trial: float, out: Path, command: list[str]
) -> dict[int, str]:
    """Run the trials on Ray Tune; returns the errors of the failed ones, by trial index."""
    ray, tune = import_tune()
    from train.ray_vec_env import connect

    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # Tune's classic output, silent at verbose=0
    started_here = not ray.is_initialized()
    connect(address)
    try:
        trainable = tune.with_resources(
            tune.with_parameters(_trial, trials=trials, command=command), {"cpu": cpus_per_trial}
        )
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search([trial.index for trial in trials])},
            tune_config=tune.TuneConfig(num_samples=1),
            run_config=tune.RunConfig(
                name="tune",
                storage_path=str(out),
                verbose=0,
                failure_config=tune.FailureConfig(max_failures=0),
            ),
        )
        results = tuner.fit()
        return {
            int(result.config["trial"]): " ".join(str(result.error).split())[:300]
            for result in results
            if result.error is not None
        }
    finally:
        if started_here:
            ray.shutdown()


# --- the summary ----------------------------------------------------------------------------------
def trial_record(trial: Trial, error: str | None) -> dict[str, Any]:
    """A trial's figures from its ``train_summary.json`` (None where it failed)."""
    path = Path(trial.config.out_dir) / SUMMARY_NAME
    summary = json.loads(path.read_text()) if error is None and path.exists() else None
    final = summary["eval"]["final"] if summary else None
    return {
        "trial": trial.index,
        "combination": trial.combination,
        "seed": trial.seed,
        "values": trial.values,
        "out_dir": trial.config.out_dir,
        "timesteps": summary["timesteps"] if summary else None,
        "final_return": final["mean_return"] if final else None,
        "final_fall_fraction": final["fall_fraction"] if final else None,
        "wall_s": summary["run_time_s"] if summary else None,
        "error": error if summary else (error or f"no {SUMMARY_NAME}"),
    }


def _mean_std(values: list[float]) -> tuple[float | None, float | None]:
    """Mean and sample std (None for fewer than two values, and both None for none)."""
    if not values:
        return None, None
    return float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1 else None


def combination_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per combination: its values, the number of seeds that finished, and mean / std over
    them of the final return, fall fraction and wall time."""
    rows = []
    for _, group in itertools.groupby(records, key=lambda r: r["combination"]):
        trials = list(group)
        done = [r for r in trials if r["error"] is None]
        row: dict[str, Any] = dict(trials[0]["values"]) | {"seeds": len(done)}
        for key, column in (
            ("final_return", "return"),
            ("final_fall_fraction", "fall"),
            ("wall_s", "wall_s"),
        ):
            row[f"{column}_mean"], row[f"{column}_std"] = _mean_std([r[key] for r in done])
        rows.append(row)
    return rows


def format_table(rows: list[dict[str, Any]], names: list[str]) -> str:
    """The printed summary: one line per combination."""

    def pm(row: dict[str, Any], column: str, digits: int) -> str:
        mean, std = row[f"{column}_mean"], row[f"{column}_std"]
        if mean is None:
            return "failed"
        return f"{mean:.{digits}f} ± {std:.{digits}f}" if std is not None else f"{mean:.{digits}f}"

    header = [*names, "seeds", "final eval return", "fall fraction", "wall [s]"]
    body = [
        [
            *(str(row[n]) for n in names),
            str(row["seeds"]),
            pm(row, "return", 1),
            pm(row, "fall", 2),
            pm(row, "wall_s", 0),
        ]
        for row in rows
    ]
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(line, widths)).rstrip() for line in [header, *body]
    )


def write_summary(out: Path, sweep: dict[str, Any], grid_names: list[str], records, rows) -> None:
    """``summary.csv`` (the combination rows) and ``summary.json`` (the sweep, rows and trials)."""
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[*grid_names, *SUMMARY_COLUMNS])
        writer.writeheader()
        writer.writerows([{k: ("" if v is None else v) for k, v in row.items()} for row in rows])
    (out / "summary.json").write_text(
        json.dumps({"sweep": sweep, "combinations": rows, "trials": records}, indent=2, default=_json_default)
        + "\n"
    )


def _json_default(value: Any) -> Any:
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"not JSON-serialisable: {value!r}")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m train.sweep``; returns 0, or 1 when a trial failed (bad input:
    SystemExit 2)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        trials, notes = plan_trials(args)
        import_tune()
    except ValueError as error:
        parser.error(str(error))
    for note in notes:
        print(f"{PROG}: warning: {note}", file=sys.stderr)
    out = Path(args.out).absolute()
    out.mkdir(parents=True, exist_ok=True)
    command = [*PROG.split(), *argv]
    errors = run_trials(trials, args.tune_address, args.cpus_per_trial, out, command)
    records = [trial_record(trial, errors.get(trial.index)) for trial in trials]
    rows = combination_rows(records)
    names = list(trials[0].values)
    sweep = {"algo": args.algo, "seeds": args.seeds, "grid": args.grid, "command": shlex.join(command)}
    write_summary(out, sweep, names, records, rows)
    print(format_table(rows, names))
    failed = [r for r in records if r["error"] is not None]
    if failed:
        shown = "; ".join(f"trial_{r['trial']}: {r['error']}" for r in failed[:3])
        print(f"{PROG}: {len(failed)} of {len(records)} trials failed ({shown})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
