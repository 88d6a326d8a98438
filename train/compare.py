"""Compare benchmark runs episode by episode: ``python -m train.compare REFERENCE RUN [RUN ...]``.

Each argument is a ``metrics.json`` written by ``train.benchmark`` (or its folder). The runs must be
of the same task, seed and episodes (so episode k had the same conditions in every run). Prints,
per run: survival (or success), mean velocity error and cost of transport over its surviving
episodes, and against the first run (the reference): the survival difference, the episodes only
one of the two survived, and the mean cost of transport of both over the episodes that **both**
survived, with its relative change. ``--json FILE`` also writes these figures.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from policies.export import OneLineArgumentParser

SAME = ("task", "seed", "episodes", "backend")
"""What runs must share to compare."""


def load_run(path: str | Path) -> dict:
    """A benchmark's ``metrics.json`` (``path`` the file or its folder).

    Raises:
        ValueError: missing, unreadable, or not a benchmark's metrics.
    """
    file = Path(path)
    file = file / "metrics.json" if file.is_dir() else file
    try:
        metrics = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a readable metrics.json ({type(error).__name__})") from None
    if not isinstance(metrics, dict) or not all(key in metrics for key in (*SAME, "per_episode", "policy")):
        raise ValueError(f"{path}: not a train.benchmark metrics.json")
    return metrics


def _mean(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(values)) if values else math.nan


def compare(reference: dict, run: dict) -> dict:
    """``run`` against ``reference``, episode by episode (see the module docstring).

    Raises:
        ValueError: the runs differ in task, seed, episodes or backend.
    """
    for key in SAME:
        if reference[key] != run[key]:
            raise ValueError(f"runs differ in {key}: {reference[key]!r} and {run[key]!r}")
    ref, other = reference["per_episode"], run["per_episode"]
    both = [k for k in range(len(ref)) if ref[k]["survived"] and other[k]["survived"]]
    ref_cot = _mean(ref[k]["cost_of_transport"] for k in both)
    run_cot = _mean(other[k]["cost_of_transport"] for k in both)
    return {
        "policy": run["policy"],
        "survival": _mean(float(e["survived"]) for e in other),
        "survival_gain": _mean(float(e["survived"]) for e in other)
        - _mean(float(e["survived"]) for e in ref),
        "only_this_survived": sum(other[k]["survived"] and not ref[k]["survived"] for k in range(len(ref))),
        "only_reference_survived": sum(
            ref[k]["survived"] and not other[k]["survived"] for k in range(len(ref))
        ),
        "mean_vel_error_mps": _mean(e["mean_vel_error_mps"] for e in other if e["survived"]),
        "cost_of_transport": _mean(e["cost_of_transport"] for e in other if e["survived"]),
        "both_survived": len(both),
        "cot_both_reference": ref_cot,
        "cot_both": run_cot,
        "cot_both_change": run_cot / ref_cot - 1.0 if ref_cot > 0 else math.nan,
    }


def table(reference: dict, runs: list[dict]) -> str:
    """The comparison table of ``runs`` against ``reference`` as text."""
    header = (
        f"{'policy':<28} {'survival':>8} {'gain':>6} {'+only':>5} {'-only':>5} {'vel err':>7} {'CoT':>6} "
        f"{'both':>4} {'CoT ref':>7} {'CoT':>6} {'change':>7}"
    )
    lines = [f"{reference['task']} [{reference['backend']}] seed {reference['seed']}, "
             f"{reference['episodes']} episodes; reference {reference['policy']}", header]  # fmt: skip
    for run in [reference, *runs]:
        c = compare(reference, run)
        lines.append(
            f"{c['policy'][-28:]:<28} {c['survival']:>8.2f} {c['survival_gain']:>+6.2f} "
            f"{c['only_this_survived']:>5d} {c['only_reference_survived']:>5d} "
            f"{c['mean_vel_error_mps']:>7.3f} "
            f"{c['cost_of_transport']:>6.3f} {c['both_survived']:>4d} {c['cot_both_reference']:>7.3f} "
            f"{c['cot_both']:>6.3f} {100 * c['cot_both_change']:>+6.1f}%"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog="python -m train.compare", description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "runs", nargs="+", help="metrics.json files (or their folders); the first is the reference"
    )
    parser.add_argument("--json", help="also write the comparison here")
    args = parser.parse_args(argv)
    if len(args.runs) < 2:
        parser.error("give a reference and at least one run")
    try:
        runs = [load_run(path) for path in args.runs]
        text = table(runs[0], runs[1:])
        figures = [compare(runs[0], run) for run in runs[1:]]
    except ValueError as error:
        parser.error(str(error))
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
