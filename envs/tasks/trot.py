"""``Panther/Trot-v0``: the walking trot (Table II TrotWalk) at a planar velocity command.

Command: (vx [m/s], vy [m/s], yaw rate [rad/s]), reached by a 0.5 m/s^2 ramp from the stand
(default (0.5, 0, 0)). Reward: :data:`envs.tasks.locomotion.LOCOMOTION_WEIGHTS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from envs.rocking import RockingMotion
from envs.tasks.locomotion import LOCOMOTION_WEIGHTS, locomotion_kernels
from envs.world import World
from rfmpc.fall import LOCOMOTION_FALL, FallLimits
from rfmpc.stack import RampSpec, StackConfig, preset


@dataclass(frozen=True)
class TrotTask:
    """The walking trot."""

    name: str = "trot"
    default_command: tuple[float, float, float] = (0.5, 0.0, 0.0)
    reward_weights: dict[str, float] = field(default_factory=lambda: dict(LOCOMOTION_WEIGHTS))
    fall_limits: FallLimits = LOCOMOTION_FALL

    def world(self, platform_motion: RockingMotion | None) -> World:
        """Flat ground."""
        return World()

    def stack_config(self, gains: str, command: np.ndarray) -> StackConfig:
        """The walking-trot preset on a velocity ramp to ``command``."""
        vx, vy, yaw_rate = (float(c) for c in command)
        return preset("walking_trot", gains, reference=RampSpec(vx, vy, yaw_rate))

    reward_kernels = staticmethod(locomotion_kernels)
