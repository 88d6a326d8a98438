"""``python -m experiments <study> [options]``: runs one study and writes its metrics and plots."""

from __future__ import annotations

import sys
from collections.abc import Callable
from types import ModuleType

from experiments import (
    backflip,
    backflip_plan,
    backflip_srb,
    bound,
    linearization_schemes,
    pose_demo,
    singularity_sweep,
    trot,
    twist_jump,
)

PROG = "python -m experiments"
MODULES: dict[str, ModuleType] = {
    "backflip": backflip,
    "backflip-plan": backflip_plan,
    "backflip-srb": backflip_srb,
    "bound": bound,
    "linearization-schemes": linearization_schemes,
    "pose-demo": pose_demo,
    "singularity-sweep": singularity_sweep,
    "trot": trot,
    "twist-jump": twist_jump,
}
STUDIES: dict[str, Callable[[list[str] | None], object]] = {name: m.main for name, m in MODULES.items()}


def describe(name: str) -> str:
    """The first line of a study's docstring."""
    return (MODULES[name].__doc__ or "").strip().splitlines()[0]


def usage() -> str:
    """The dispatcher's help: usage, then each study with its one-line description."""
    width = max(len(name) for name in STUDIES)
    lines = [
        f"usage: {PROG} <study> [options]   ({PROG} <study> --help for a study's options)",
        "",
        "Runs one of the paper's numerical studies on the SRB plant; writes metrics.json and a PNG to --out.",
        "",
        "studies:",
        *(f"  {name:<{width}}  {describe(name)}" for name in sorted(STUDIES)),
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Dispatch to a study by name; ``argv`` defaults to ``sys.argv[1:]``.

    Exit status 0 for ``--help``/``-h`` and a finished study, 2 (with one line on stderr) for a
    missing or unknown study name or a study's invalid options.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    names = ", ".join(sorted(STUDIES))
    if not args:
        sys.stderr.write(f"{PROG}: error: name a study ({names}); see {PROG} --help\n")
        raise SystemExit(2)
    if args[0] in ("-h", "--help"):
        sys.stdout.write(usage())
        raise SystemExit(0)
    if args[0] not in STUDIES:
        sys.stderr.write(f"{PROG}: error: unknown study {args[0]!r} (studies: {names}); see {PROG} --help\n")
        raise SystemExit(2)
    STUDIES[args[0]](args[1:])


if __name__ == "__main__":
    main()
