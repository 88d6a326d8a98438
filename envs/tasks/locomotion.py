"""The velocity-tracking terms shared by the trot and the bound."""

from __future__ import annotations

import numpy as np

from envs.tasks.base import height_error, tilt, velocity_tracking, yaw_rate_tracking
from envs.world import World
from rfmpc.robot import PANTHER
from rfmpc.srb import BodyState

LOCOMOTION_WEIGHTS = {
    "tracking": 1.0,
    "yaw_rate": 0.5,
    "tilt": -2.0,
    "height": -20.0,
    "alive": 0.2,
    "qp_failure": -1.0,
}
"""Default reward weights of the locomotion tasks."""


def locomotion_kernels(
    truth: BodyState, command: np.ndarray, qp_failures: int, world: World
) -> dict[str, float]:
    """Velocity and yaw-rate tracking of the (vx, vy, yaw rate) command, tilt, height against the
    nominal height above the ground, alive, failed QPs."""
    return {
        "tracking": velocity_tracking(truth, command),
        "yaw_rate": yaw_rate_tracking(truth, float(command[2])),
        "tilt": tilt(truth),
        "height": height_error(truth, world.ground_height_m + PANTHER.nominal_height_m),
        "alive": 1.0,
        "qp_failure": float(qp_failures),
    }
