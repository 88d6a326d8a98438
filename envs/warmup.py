"""Compile every kernel the environments use now, instead of inside the first episode.

``python -m envs.warmup`` runs :func:`rfmpc.warmup.warm_up` (the controller's kernels) and a few
decisions of ``Panther/Trot-v0`` on each backend, on the SRB plant also with a push (its held
steps with and without an external wrench, and joint angles; PyBullet's compiled servo step), as
the environments call them. numba caches what
it compiles on disk, so this is needed once after installing; later processes load the cache.
"""

from __future__ import annotations

import time

import gymnasium
import numpy as np

import envs  # noqa: F401 - registers the Panther ids
from envs.disturbance import Push
from rfmpc import jit
from rfmpc.warmup import run_command
from rfmpc.warmup import warm_up as warm_up_controller

DECISIONS = 5
"""Decisions stepped per backend: past the reset, through the first MPC ticks and servo steps."""
WARMUP_PUSH = Push((0.0, 20.0, 0.0), 0.06, 0.04)
"""A push within those decisions (the held-force loop integrates a pushed interval apart)."""


def warm_up() -> float:
    """Compile (or load from numba's cache) every kernel of both backends; seconds taken."""
    start = time.perf_counter()
    warm_up_controller()
    with jit.kernels("numba"):
        for backend, push in (("srb", None), ("srb", WARMUP_PUSH), ("pybullet", None)):
            env = gymnasium.make("Panther/Trot-v0", backend=backend)
            env.reset(seed=0, options={"push": push})
            action = np.zeros(env.action_space.shape, dtype=np.float32)
            for _ in range(DECISIONS):
                env.step(action)
            env.close()
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    run_command("python -m envs.warmup", __doc__.splitlines()[0], warm_up, argv)


if __name__ == "__main__":
    main()
