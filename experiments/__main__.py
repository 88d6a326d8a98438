"""``python -m experiments <study> [options]``: runs one study and writes its metrics and plots."""

from __future__ import annotations

import sys

from experiments import bound, linearization_schemes, pose_demo, singularity_sweep, trot, twist_jump

STUDIES = {
    "bound": bound.main,
    "linearization-schemes": linearization_schemes.main,
    "pose-demo": pose_demo.main,
    "singularity-sweep": singularity_sweep.main,
    "trot": trot.main,
    "twist-jump": twist_jump.main,
}


def main() -> None:
    """Dispatch to a study by name."""
    if len(sys.argv) < 2 or sys.argv[1] not in STUDIES:
        names = ", ".join(sorted(STUDIES))
        print(f"usage: python -m experiments <study> [options]; studies: {names}", file=sys.stderr)
        raise SystemExit(2)
    STUDIES[sys.argv[1]](sys.argv[2:])


if __name__ == "__main__":
    main()
