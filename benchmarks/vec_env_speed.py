"""Environment steps per second of the vectorised envs PPO can train on: one env, two copies in
this process (``DummyVecEnv``), in subprocesses (``SubprocVecEnv``) and as Ray actors
(:class:`train.ray_vec_env.RayVecEnv`, 1 and 2 workers on a local Ray).

``python benchmarks/vec_env_speed.py [--backend srb|pybullet] [--steps 400]`` steps each with
zero actions (the pure RF-MPC baseline) after a warm-up of 20 steps and prints a table: steps per
second summed over the copies, and the time to build the vectorised env (Ray's includes starting
the actors, not the cluster).
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from train.ppo import make_env
from train.ray_vec_env import RayVecEnv, connect


def _rate(venv, steps: int) -> float:
    actions = np.zeros((venv.num_envs, *venv.action_space.shape), dtype=np.float32)
    venv.reset()
    for _ in range(20):
        venv.step(actions)
    start = time.perf_counter()
    for _ in range(steps):
        venv.step(actions)
    return steps * venv.num_envs / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("srb", "pybullet"), default="srb")
    parser.add_argument("--steps", type=int, default=400, help="steps per copy, after the warm-up")
    args = parser.parse_args(argv)

    def fns(n: int):
        return [partial(make_env, "Panther/Trot-v0", args.backend, rank, None, rank) for rank in range(n)]

    started = time.perf_counter()
    connect("local")
    print(f"local Ray started in {time.perf_counter() - started:.1f} s")
    kinds = (
        ("single env (DummyVecEnv, 1)", lambda: DummyVecEnv(fns(1))),
        ("DummyVecEnv, 2 copies", lambda: DummyVecEnv(fns(2))),
        ("SubprocVecEnv, 2 workers", lambda: SubprocVecEnv(fns(2), start_method="fork")),
        ("RayVecEnv, 1 worker", lambda: RayVecEnv(fns(1), "auto")),
        ("RayVecEnv, 2 workers", lambda: RayVecEnv(fns(2), "auto")),
    )
    print(f"{'Panther/Trot-v0 [' + args.backend + ']':<32} {'steps/s':>9} {'build [s]':>10}")
    for name, build in kinds:
        start = time.perf_counter()
        venv = build()
        built = time.perf_counter() - start
        try:
            print(f"{name:<32} {_rate(venv, args.steps):>9.1f} {built:>10.2f}")
        finally:
            venv.close()


if __name__ == "__main__":
    main()
