"""``Panther/Balance-v0``: the body held level on a rocking platform (paper Fig. 12).

The platform (0.6 x 0.4 m, top 0.06 m above the ground when level) rocks by
:class:`envs.rocking.RockingMotion` (default 0.15 rad at 0.5 Hz; the ``platform_motion`` keyword
of the environment). Command and reward as the pose task, with a tilt term (weight -2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from envs.rocking import RockingMotion
from envs.tasks.pose import POSE_WEIGHTS, pose_kernels, pose_spec
from envs.world import World
from rfmpc.fall import LOCOMOTION_FALL, FallLimits
from rfmpc.stack import StackConfig, preset

PLATFORM_TOP_M = 0.06
"""Height of the platform's surface when level [m]."""
BALANCE_WEIGHTS = {**POSE_WEIGHTS, "tilt": -2.0}
"""Default reward weights of the balance task."""


@dataclass(frozen=True)
class BalanceTask:
    """Pose control on the rocking platform."""

    name: str = "balance"
    default_command: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reward_weights: dict[str, float] = field(default_factory=lambda: dict(BALANCE_WEIGHTS))
    fall_limits: FallLimits = LOCOMOTION_FALL

    def world(self, platform_motion: RockingMotion | None) -> World:
        """The platform, rocking as given (default :class:`RockingMotion`)."""
        return World(PLATFORM_TOP_M, RockingMotion() if platform_motion is None else platform_motion)

    def stack_config(self, gains: str, command: np.ndarray) -> StackConfig:
        """The balance preset holding ``command`` over the platform."""
        return preset("balance", gains, reference=pose_spec(command, self.world(None)))

    reward_kernels = staticmethod(pose_kernels)
