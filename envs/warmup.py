"""Compile every kernel the environments use now, instead of inside the first episode.

``python -m envs.warmup`` runs :func:`rfmpc.warmup.warm_up` (the controller's kernels) and a few
decisions of ``Panther/Trot-v0`` on each backend (the SRB plant's held steps and joint angles,
PyBullet's leg control, estimator and observer as the environments call them). numba caches what
it compiles on disk, so this is needed once after installing; later processes load the cache.
"""

from __future__ import annotations

import time

import gymnasium
import numpy as np

import envs  # noqa: F401 - registers the Panther ids
from rfmpc import jit
from rfmpc.warmup import run_command
from rfmpc.warmup import warm_up as warm_up_controller

DECISIONS = 5
"""Decisions stepped per backend: past the reset, through the first MPC ticks and servo steps."""


def warm_up() -> float:
    """Compile (or load from numba's cache) every kernel of both backends; seconds taken."""
    start = time.perf_counter()
    warm_up_controller()
    with jit.kernels("numba"):
        for backend in ("srb", "pybullet"):
            env = gymnasium.make("Panther/Trot-v0", backend=backend)
            env.reset(seed=0)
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
