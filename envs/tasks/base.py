"""What a task is to the Panther environment, and the reward kernels the tasks share.

A task names its stack preset and reference (what RF-MPC tracks), its world (ground, platform), its
reward terms and their default weights, and its fall check. Reward terms are reported unweighted
by :meth:`Task.reward_kernels` and weighted by name in the environment, so that a user changes a
weight without touching the task.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np

from envs.rocking import RockingMotion
from envs.world import World
from rfmpc import so3
from rfmpc.fall import FallLimits
from rfmpc.srb import BodyState
from rfmpc.stack import StackConfig

VELOCITY_SCALE_MPS = 0.25
"""Width of the velocity-tracking kernel exp(-|v - v_cmd|^2 / s^2) [m/s]."""
YAW_RATE_SCALE_RADPS = 0.5
"""Width of the yaw-rate kernel [rad/s]."""
POSE_SCALE_RAD = 0.1
"""Width of the pose-tracking kernel exp(-|log(R_cmd^T R)|^2 / s^2) [rad]."""


class Task(Protocol):
    """One motion of the Panther environment (see :mod:`envs.tasks` for the registered ones)."""

    name: str
    """The id's stem: ``Panther/<Name>-v0``."""
    default_command: tuple[float, float, float]
    """The command when none is given (its meaning is the task's)."""
    reward_weights: Mapping[str, float]
    """Default weight per reward term; the term names are those of :meth:`reward_kernels`."""
    fall_limits: FallLimits
    """When an episode ends by a fall."""
    command_names: tuple[str, str, str]
    """What each command entry is, with its unit (for messages)."""
    command_limits: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    """(low, high) per command entry: commands beyond them are refused."""

    def world(self, platform_motion: RockingMotion | None) -> World:
        """The ground of the task (``platform_motion``: the user's choice of rocking, if any)."""
        ...

    def stack_config(self, gains: str, command: np.ndarray) -> StackConfig:
        """The robot stack for ``command`` with the Table II column ``gains`` ("exp" or "sim")."""
        ...

    def reward_kernels(
        self, truth: BodyState, command: np.ndarray, qp_failures: int, world: World
    ) -> dict[str, float]:
        """Each reward term before its weight, from the true state after a decision."""
        ...


def check_command(task: Task, command) -> np.ndarray:
    """``command`` as a (3,) float array, checked against the task's limits.

    Raises:
        ValueError: not three finite numbers, or an entry beyond the task's limits.
    """
    array = np.asarray(command, dtype=float) if np.ndim(command) == 1 else np.full(0, np.nan)
    if array.shape != (3,) or not np.isfinite(array).all():
        raise ValueError(f"command must be three finite numbers, got {command!r}")
    for value, name, (low, high) in zip(array, task.command_names, task.command_limits):
        if not low <= value <= high:
            ranges = ", ".join(
                f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in zip(task.command_names, task.command_limits)
            )
            raise ValueError(
                f"command {name} = {value:g} is beyond what the {task.name} task supports: {ranges}"
            )
    return array


def velocity_tracking(truth: BodyState, command_heading: np.ndarray) -> float:
    """exp(-|v_xy - v_cmd|^2 / s^2) with the (vx, vy) command of the heading frame turned to {S}."""
    rotation = truth.R_world_from_body
    yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
    command_world = so3.rot_z(yaw)[:2, :2] @ command_heading[:2]
    return float(np.exp(-np.sum((truth.v_com_world[:2] - command_world) ** 2) / VELOCITY_SCALE_MPS**2))


def yaw_rate_tracking(truth: BodyState, yaw_rate_radps: float) -> float:
    """exp(-(w_z - w_cmd)^2 / s^2) of the world-frame yaw rate."""
    omega_world = truth.R_world_from_body @ truth.omega_body
    return float(np.exp(-((omega_world[2] - yaw_rate_radps) ** 2) / YAW_RATE_SCALE_RADPS**2))


def pose_tracking(truth: BodyState, R_command: np.ndarray) -> float:
    """exp(-|log(R_cmd^T R)|^2 / s^2)."""
    error = so3.log(R_command.T @ truth.R_world_from_body)
    return float(np.exp(-(error @ error) / POSE_SCALE_RAD**2))


def tilt(truth: BodyState) -> float:
    """1 - R_zz: 0 level, 2 upside down."""
    return float(1.0 - truth.R_world_from_body[2, 2])


def height_error(truth: BodyState, target_m: float) -> float:
    """(z - z_target)^2 [m^2]."""
    return float((truth.p_com_world[2] - target_m) ** 2)
