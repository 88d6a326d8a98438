"""``Panther/Pose-v0``: body pose control on all four feet (Table II Pose gains), and the pose
tasks' shared parts.

Command: (height offset [m], pitch [rad], yaw [rad]) of the commanded pose, held from t = 0
(default the nominal stand; limits :data:`POSE_LIMITS`). Reward: pose tracking
exp(-|log(R_cmd^T R)|^2 / 0.1^2), yaw rate toward 0, height toward the commanded height, alive,
failed QPs (no tilt term: pitch is commanded).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from envs.rocking import RockingMotion
from envs.tasks.base import height_error, pose_tracking, tilt, yaw_rate_tracking
from envs.world import World
from rfmpc.fall import LOCOMOTION_FALL, FallLimits
from rfmpc.robot import PANTHER
from rfmpc.srb import BodyState
from rfmpc.stack import PoseSpec, StackConfig, preset

POSE_WEIGHTS = {
    "tracking": 1.0,
    "yaw_rate": 0.5,
    "tilt": 0.0,
    "height": -20.0,
    "alive": 0.2,
    "qp_failure": -1.0,
}
"""Default reward weights of the pose task."""


POSE_LIMITS = ((-0.06, 0.06), (-0.7, 0.7), (-0.6, 0.6))
"""Pose commands: height offset [m], pitch and yaw [rad] (pitch 0.7 rad and yaw 0.6 rad with a 6 cm
offset held for 3 s on both backends, measured)."""


def pose_spec(command: np.ndarray, world: World) -> PoseSpec:
    """The held pose of a (height offset, pitch, yaw) command over the world's ground."""
    dz, pitch, yaw = (float(c) for c in command)
    return PoseSpec(dz, pitch, yaw, world.ground_height_m)


def pose_kernels(truth: BodyState, command: np.ndarray, qp_failures: int, world: World) -> dict[str, float]:
    """Pose tracking, yaw rate toward 0, tilt, height toward the commanded, alive, failed QPs."""
    spec = pose_spec(command, world)
    return {
        "tracking": pose_tracking(truth, spec.R_world_from_body),
        "yaw_rate": yaw_rate_tracking(truth, 0.0),
        "tilt": tilt(truth),
        "height": height_error(truth, float(spec.p_com_world(PANTHER)[2])),
        "alive": 1.0,
        "qp_failure": float(qp_failures),
    }


@dataclass(frozen=True)
class PoseTask:
    """A held pose of :func:`rfmpc.stack.preset` ``motion``, on flat ground or on a rocking platform.

    Attributes:
        name: the id's stem.
        motion: the stack preset ("pose" or "balance").
        platform_top_m: height of the platform's surface when level [m]; None for flat ground.
    """

    name: str
    motion: str
    reward_weights: dict[str, float] = field(default_factory=lambda: dict(POSE_WEIGHTS))
    platform_top_m: float | None = None
    default_command: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fall_limits: FallLimits = LOCOMOTION_FALL
    command_names: tuple[str, str, str] = ("height offset [m]", "pitch [rad]", "yaw [rad]")
    command_limits: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = POSE_LIMITS

    def world(self, platform_motion: RockingMotion | None) -> World:
        """Flat ground, or the platform rocking as given (default :class:`RockingMotion`)."""
        if self.platform_top_m is None:
            return World()
        return World(self.platform_top_m, RockingMotion() if platform_motion is None else platform_motion)

    def stack_config(self, gains: str, command: np.ndarray) -> StackConfig:
        """The preset holding ``command`` over the task's ground."""
        return preset(self.motion, gains, reference=pose_spec(command, self.world(None)))

    reward_kernels = staticmethod(pose_kernels)


POSE = PoseTask(name="pose", motion="pose")
