"""``Panther/Bound-v0``: the bound (Table II Sim. Bound gains and timing) at a planar velocity.

Command: (vx [m/s], vy [m/s], yaw rate [rad/s]), reached by a 1 m/s^2 ramp (default (1, 0, 0));
the bound fades in from the stand over one gait period (from rest the full cycle put the body
0.155 rad off its pitch reference in the first 0.1 s, faded in 0.067 rad; PyBullet, measured).
Reward: :data:`envs.tasks.locomotion.LOCOMOTION_WEIGHTS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from envs.rocking import RockingMotion
from envs.tasks.locomotion import LOCOMOTION_WEIGHTS, locomotion_kernels
from envs.world import World
from rfmpc.fall import LOCOMOTION_FALL, FallLimits
from rfmpc.stack import BoundSpec, StackConfig, preset


@dataclass(frozen=True)
class BoundTask:
    """The bound."""

    name: str = "bound"
    default_command: tuple[float, float, float] = (1.0, 0.0, 0.0)
    reward_weights: dict[str, float] = field(default_factory=lambda: dict(LOCOMOTION_WEIGHTS))
    fall_limits: FallLimits = LOCOMOTION_FALL

    def world(self, platform_motion: RockingMotion | None) -> World:
        """Flat ground."""
        return World()

    def stack_config(self, gains: str, command: np.ndarray) -> StackConfig:
        """The bound preset on a velocity ramp to ``command``."""
        vx, vy, yaw_rate = (float(c) for c in command)
        return preset("bound", gains, reference=BoundSpec(vx, vy, yaw_rate))

    reward_kernels = staticmethod(locomotion_kernels)
