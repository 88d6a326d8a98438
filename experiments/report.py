"""Output helpers shared by the studies: metrics.json, a summary table, figures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from rfmpc.robot import LEG_NAMES


def study_parser(study: str, doc: str) -> argparse.ArgumentParser:
    """The argument parser of ``python -m experiments <study>``, with ``--out`` (default runs/<study>)."""
    parser = argparse.ArgumentParser(prog=f"python -m experiments {study}", description=doc.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs") / study, help="output folder")
    return parser


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def write_metrics(out: Path, metrics: dict) -> Path:
    """Write ``out/metrics.json`` (numpy scalars converted) and return its path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "metrics.json"
    path.write_text(json.dumps(_plain(metrics), indent=2) + "\n")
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
    """Save and close a figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_vertical_forces(ax: plt.Axes, t: np.ndarray, forces: np.ndarray) -> None:
    """Vertical GRFs (K, 4, 3) of the four legs against time."""
    for leg, name in enumerate(LEG_NAMES):
        ax.plot(t, forces[:, leg, 2], label=name, linewidth=1)
    ax.set_ylabel("vertical GRF [N]")
    ax.legend(loc="upper right", ncol=4, fontsize=8)
