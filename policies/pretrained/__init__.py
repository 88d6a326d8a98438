"""Trained policies shipped with the package, one folder per benchmark of ``train.benchmark``.

Each folder holds ``model.zip`` (stable-baselines3, with ``model.meta.json``: what it was trained
on), ``model.onnx`` (its deterministic actor, ``python -m policies.export``), ``MODEL_CARD.md`` (the
exact training command, budget, wall time, seed and its benchmark figures beside the baselines') and
``metrics.json`` (its benchmark run). ``train.benchmark`` and ``train.evaluate`` take
``--policy pretrained:NAME``.
"""

from __future__ import annotations

from pathlib import Path

from rfmpc.errors import ConfigError

ROOT = Path(__file__).resolve().parent
PRETRAINED_PREFIX = "pretrained:"
"""A ``--policy`` spelled ``pretrained:NAME`` names a shipped policy."""


def names() -> list[str]:
    """The shipped policies (folders holding a ``model.zip``), sorted."""
    return sorted(p.parent.name for p in ROOT.glob("*/model.zip"))


def model_path(name: str) -> Path:
    """The ``model.zip`` of shipped policy ``name``.

    Raises:
        ConfigError: no such policy (the message lists the shipped ones).
    """
    path = ROOT / name / "model.zip"
    if "/" in name or not path.is_file():
        raise ConfigError(f"no pretrained policy {name!r}; shipped: {', '.join(names()) or 'none'}")
    return path


def resolve_policy(spec: str) -> str:
    """A ``--policy`` value with ``pretrained:NAME`` replaced by that policy's ``model.zip`` path
    (anything else unchanged).

    Raises:
        ConfigError: ``pretrained:NAME`` of a policy that is not shipped.
    """
    if not spec.startswith(PRETRAINED_PREFIX):
        return spec
    return str(model_path(spec[len(PRETRAINED_PREFIX) :]))
