"""``Panther/Balance-v0``: the body held level on a rocking platform (paper Fig. 12).

The platform (0.6 x 0.4 m, top 0.06 m above the ground when level) rocks by
:class:`envs.rocking.RockingMotion` (default 0.15 rad at 0.5 Hz; the ``platform_motion`` keyword
of the environment). Command and reward as the pose task, with a tilt term (weight -2).
"""

from envs.tasks.pose import POSE_WEIGHTS, PoseTask

PLATFORM_TOP_M = 0.06
"""Height of the platform's surface when level [m]."""

BALANCE = PoseTask(
    name="balance",
    motion="balance",
    reward_weights={**POSE_WEIGHTS, "tilt": -2.0},
    platform_top_m=PLATFORM_TOP_M,
)
