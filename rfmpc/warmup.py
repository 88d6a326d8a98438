"""Compile every kernel of the control loop now, instead of inside the first episode.

``python -m rfmpc.warmup`` runs a few ticks of each compiled path: a walking trot of the SRB plant
under RF-MPC (the compiled tick of a periodic gait: linearization and condensing, the dual
active-set solver, footholds and swing feet; the plant's integrator), one RF-MPC update alone, and
the robot's stack on a standing measurement: on its estimator with
the knee observer's event-based gait (the compiled servo step), then on the ground truth and on the
schedule alone (leg control, the estimator and the observer as separate kernels). numba caches
what it compiles on disk, so this is needed once after installing (or after the package's source
changed); a later process loads the cache.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from rfmpc import jit
from rfmpc.bench import trot_operating_points
from rfmpc.config import SIM_TROT_WALK
from rfmpc.leg import inverse_kinematics
from rfmpc.mpc import RFMPC
from rfmpc.robot import PANTHER
from rfmpc.srb import BodyState
from rfmpc.stack import ContactDetection, LocomotionStack, Measurement, StateSource, preset


def standing_measurement(t_s: float) -> Measurement:
    """Panther at rest on its four feet on z = 0, level, its CoM at the nominal height."""
    height = PANTHER.nominal_height_m
    sides = (1.0, -1.0, 1.0, -1.0)
    feet = [np.array([0.0, side * PANTHER.abad_offset_m, PANTHER.foot_radius_m - height]) for side in sides]
    q = np.concatenate([inverse_kinematics(leg, foot, PANTHER) for leg, foot in enumerate(feet)])
    body = BodyState(
        np.array([0.0, 0.0, height + PANTHER.foot_radius_m]), np.zeros(3), np.eye(3), np.zeros(3)
    )
    return Measurement(
        t_s=t_s, q=q, dq=np.zeros(12), imu_quaternion_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        imu_gyro_body=np.zeros(3), imu_specific_force_body=np.array([0.0, 0.0, 9.81]), ground_truth=body,
    )  # fmt: skip


def warm_up() -> float:
    """Run every compiled path a few ticks (compiling, or loading numba's cache); seconds taken."""
    start = time.perf_counter()
    with jit.kernels("numba"):
        points = trot_operating_points(SIM_TROT_WALK, 3)
        mpc = RFMPC(SIM_TROT_WALK)  # the update alone, as plans other than a periodic gait call it
        mpc.update(points[-1].state, points[-1].p_feet_world, points[-1].reference)
        config = preset("walking_trot")
        variants = (config, replace(config, state_source=StateSource.GROUND_TRUTH),
                    replace(config, contact_detection=ContactDetection.SCHEDULE))  # fmt: skip
        for variant in variants:
            stack = LocomotionStack.from_config(variant)
            stack.reset(standing_measurement(0.0))
            for tick in range(8):
                stack.step(standing_measurement(0.001 * (tick + 1)))
    return time.perf_counter() - start


def run_command(prog: str, description: str, warm: Callable[[], float], argv: list[str] | None) -> None:
    """A warm-up command line: no options; runs ``warm`` and prints the seconds it took."""
    argparse.ArgumentParser(prog=prog, description=description).parse_args(argv)
    print(f"compiled kernels ready in {warm():.1f} s (numba's on-disk cache holds them from now on)")


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    run_command("python -m rfmpc.warmup", __doc__.splitlines()[0], warm_up, argv)


if __name__ == "__main__":
    main()
