"""Helpers the studies share: the command line (one-line errors, validated options), metrics.json,
a summary table, figures and progress bars."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import NoReturn

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from tqdm import tqdm

from rfmpc.robot import LEG_NAMES

MAX_RUN_S = 600.0
"""Longest simulated run a study accepts [s]; none of the metrics changes past a few seconds."""


class StudyParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2), and which checks
    ``--out`` (a folder or a path where one can be created) without creating it."""

    def error(self, message: str) -> NoReturn:
        """Print ``<prog>: error: <message>`` as one line and exit with status 2."""
        text = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {text} (see --help)\n")

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        parsed = super().parse_args(args, namespace)
        out = getattr(parsed, "out", None)
        if out is not None:
            problem = out_problem(out)
            if problem is not None:
                self.error(f"--out {out}: {problem}")
        return parsed


def study_parser(study: str, doc: str) -> StudyParser:
    """The argument parser of ``python -m experiments <study>``, with ``--out`` (default runs/<study>)."""
    parser = StudyParser(prog=f"python -m experiments {study}", description=doc.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=Path("runs") / study,
        help=f"output folder (default runs/{study}; created when the run is done)",
    )  # fmt: skip
    return parser


def out_problem(out: Path) -> str | None:
    """Why ``out`` cannot be the output folder, or None: it must be a writable folder, or a path
    whose nearest existing ancestor is a writable folder."""
    if out.exists():
        if not out.is_dir():
            return "is a file, not a folder"
        if not os.access(out, os.W_OK | os.X_OK):
            return "the folder is not writable"
        return None
    ancestor = out.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        return f"{ancestor} is a file, not a folder"
    if not os.access(ancestor, os.W_OK | os.X_OK):
        return f"cannot create a folder in {ancestor} (not writable)"
    return None


def check_range(
    parser: argparse.ArgumentParser,
    option: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    unit: str = "",
    why: str = "",
) -> None:
    """``parser.error`` unless ``low <= value <= high`` (``low < value`` if ``low_open``)."""
    slack = 1e-9  # bounds computed in floating point (e.g. 1.0 + 0.01) accept the value as printed
    too_low = low is not None and (value <= low if low_open else value < low - slack * max(1.0, abs(low)))
    too_high = high is not None and value > high + slack * max(1.0, abs(high))
    if not (too_low or too_high):
        return
    unit_text = f" {unit}" if unit else ""
    if high is None:
        bound = f"{'>' if low_open else '>='} {low:g}{unit_text}"
    elif low is None:
        bound = f"<= {high:g}{unit_text}"
    else:
        bound = f"in {'(' if low_open else '['}{low:g}, {high:g}]{unit_text}"
    parser.error(f"{option} must be {bound}, got {value:g}" + (f" ({why})" if why else ""))


def progress(iterable: Iterable, total: int | None = None, desc: str = "") -> Iterable:
    """A tqdm progress bar on a terminal (stderr); nothing at all when stderr is piped."""
    return tqdm(iterable, total=total, desc=desc, leave=False, disable=not sys.stderr.isatty())


def _plain(value):
    """JSON-ready: numpy scalars as Python ones, non-finite floats as None (JSON null)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def write_metrics(out: Path, metrics: dict) -> Path:
    """Write ``out/metrics.json`` (numpy scalars converted, NaN and inf as null) and return its path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "metrics.json"
    path.write_text(json.dumps(_plain(metrics), indent=2, allow_nan=False) + "\n")
    return path


def print_summary(title: str, metrics: dict) -> None:
    """A two-column table of the (possibly nested, one level) metrics."""
    rows = []
    for key, value in metrics.items():
        if isinstance(value, dict):
            rows.extend((f"{key}.{k}", v) for k, v in value.items())
        else:
            rows.append((key, value))
    width = max(len(k) for k, _ in rows)
    print(title)
    for key, value in rows:
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:<{width}}  {text}")


def save(fig: plt.Figure, path: Path) -> Path:
    """Save and close a figure (creating its folder)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_vertical_forces(ax: plt.Axes, t: np.ndarray, forces: np.ndarray) -> None:
    """Vertical GRFs (K, 4, 3) of the four legs against time; legs whose curves coincide (a bound's
    front or hind pair) are drawn once and labelled together, e.g. "FL = FR"."""
    fz = forces[:, :, 2]
    drawn: list[list[int]] = []
    for leg in range(len(LEG_NAMES)):
        for group in drawn:
            if np.allclose(fz[:, leg], fz[:, group[0]], rtol=1e-9, atol=1e-9):
                group.append(leg)
                break
        else:
            drawn.append([leg])
    for group in drawn:
        label = " = ".join(LEG_NAMES[leg] for leg in group)
        ax.plot(t, fz[:, group[0]], label=label, linewidth=1)
    ax.set_ylabel("vertical GRF [N]")
    ax.legend(loc="upper right", ncol=len(drawn), fontsize=8, framealpha=0.9)


def mark_fall(axes: Iterable[plt.Axes], fell_at_s: float | None, label_first: bool = True) -> None:
    """A red vertical line at the time the run fell, labelled in the first axes' legend."""
    if fell_at_s is None:
        return
    for i, ax in enumerate(axes):
        label = f"fell at {fell_at_s:.2f} s" if (i == 0 and label_first) else None
        ax.axvline(fell_at_s, color="red", linestyle="-.", linewidth=1, label=label)


def robust_ylim(ax: plt.Axes, values: np.ndarray, low_pct: float = 1.0, high_pct: float = 99.0) -> int:
    """Clip the y-axis to the [low_pct, high_pct] percentile range of ``values`` (plus a margin)
    so that a few outliers do not flatten the rest, and say so in the legend (an entry without a
    line). Returns the number of points outside the shown range."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return 0
    low, high = np.percentile(finite, [low_pct, high_pct])
    margin = 0.1 * (high - low) if high > low else max(abs(high), 1.0) * 0.1
    bottom, top = low - margin, high + margin
    ax.set_ylim(bottom, top)
    outside = int(((finite < bottom) | (finite > top)).sum())
    ax.plot(
        [], [], " ",
        label=f"y-axis: percentiles {low_pct:g}-{high_pct:g}\n(+10 %); {outside} of {finite.size} points\n"
        f"outside, max {finite.max():.3g}",
    )  # fmt: skip
    return outside
