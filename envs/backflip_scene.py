"""The backflip's scene: the stage under the front feet and the robot's start on it.

The front feet stand on a stage of height ``stage_m``, the hind feet on the ground, where the plan's
start (:func:`rfmpc.backflip.initial_pose`) puts them for that height; the stage's back edge lies
:data:`rfmpc.backflip_trajopt.STAGE_EDGE_BEHIND_FOOT_M` behind the front feet, as in the plan's
collision model. A trial's initial pose error moves the body by a pitch and a fore-aft offset with
the feet kept in place (the legs solved by inverse kinematics).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.world import Stage, World
from rfmpc.backflip import BackflipPlan, initial_pose
from rfmpc.backflip_control import start_posture
from rfmpc.backflip_trajopt import STAGE_EDGE_BEHIND_FOOT_M
from rfmpc.robot import PANTHER, RobotParams
from rfmpc.srb import BodyState


@dataclass(frozen=True)
class PoseError:
    """Bounds of the uniformly drawn initial pose error: body pitch [rad] and CoM x [m]."""

    pitch_rad: float = 0.02
    x_m: float = 0.005


def stage_world(stage_m: float, robot: RobotParams = PANTHER) -> World:
    """Flat ground with the stage of height ``stage_m`` [m] under the start's front feet."""
    front_foot = initial_pose(stage_m, robot)[2]
    return World(stage=Stage(height_m=stage_m, edge_x_m=float(front_foot[0]) - STAGE_EDGE_BEHIND_FOOT_M))


def start_pose(
    plan: BackflipPlan, stage_m: float, rng: np.random.Generator | None = None,
    error: PoseError | None = None, robot: RobotParams = PANTHER,
) -> tuple[BodyState, np.ndarray]:  # fmt: skip
    """The robot at rest on a stage of ``stage_m`` [m]: base state and (12,) joint angles [rad],
    with an initial pose error drawn from ``rng`` within ``error`` (none without ``rng``)."""
    pitch = x = 0.0
    if rng is not None:
        error = PoseError() if error is None else error
        pitch = float(rng.uniform(-error.pitch_rad, error.pitch_rad))
        x = float(rng.uniform(-error.x_m, error.x_m))
    body, q, _ = start_posture(plan, stage_m, pitch, x, robot)
    return body, q
