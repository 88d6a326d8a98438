"""Velocity-tracking tasks (trot, bound): a velocity command on flat ground, and their reward terms."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from envs.rocking import RockingMotion
from envs.tasks.base import height_error, tilt, velocity_tracking, yaw_rate_tracking
from envs.world import World
from rfmpc.fall import LOCOMOTION_FALL, FallLimits
from rfmpc.robot import PANTHER
from rfmpc.srb import BodyState
from rfmpc.stack import BoundSpec, RampSpec, StackConfig, preset

LOCOMOTION_WEIGHTS = {
    "tracking": 1.0,
    "yaw_rate": 0.5,
    "tilt": -2.0,
    "height": -20.0,
    "alive": 0.2,
    "qp_failure": -1.0,
}
"""Default reward weights of the velocity tasks."""
GAIT_REFERENCES: dict[str, type[RampSpec]] = {
    "walking_trot": RampSpec, "running_trot": RampSpec, "bound": BoundSpec,
}  # fmt: skip
"""The gait presets a velocity task can run (``PantherEnv(motion=...)``) and their reference type."""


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


@dataclass(frozen=True)
class VelocityTask:
    """A gait of :func:`rfmpc.stack.preset` tracking a (vx [m/s], vy [m/s], yaw rate [rad/s])
    command on flat ground.

    Attributes:
        name: the id's stem.
        motion: the stack preset.
        reference: the reference spec type the command fills (:class:`rfmpc.stack.RampSpec` or a
            subclass, e.g. :class:`rfmpc.stack.BoundSpec`).
        default_command: the command when none is given.
        command_limits: (low, high) of vx [m/s], vy [m/s], yaw rate [rad/s].
    """

    name: str
    motion: str
    reference: type[RampSpec]
    default_command: tuple[float, float, float]
    command_limits: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    reward_weights: dict[str, float] = field(default_factory=lambda: dict(LOCOMOTION_WEIGHTS))
    fall_limits: FallLimits = LOCOMOTION_FALL
    command_names: tuple[str, str, str] = ("vx [m/s]", "vy [m/s]", "yaw rate [rad/s]")

    def world(self, platform_motion: RockingMotion | None) -> World:
        """Flat ground."""
        return World()

    def stack_config(
        self, gains: str, command: np.ndarray, motion: str | None = None, accel_mps2: float | None = None
    ) -> StackConfig:
        """The preset on a velocity ramp to ``command``; ``motion`` another gait preset of
        :data:`GAIT_REFERENCES` (its own gains and reference type), ``accel_mps2`` another ramp
        [m/s^2] than the reference's default."""
        vx, vy, yaw_rate = (float(c) for c in command)
        reference = self.reference if motion is None else GAIT_REFERENCES[motion]
        ramp = {} if accel_mps2 is None else {"accel_mps2": float(accel_mps2)}
        return preset(motion or self.motion, gains, reference=reference(vx, vy, yaw_rate, **ramp))

    reward_kernels = staticmethod(locomotion_kernels)
