"""``Panther/Trot-v0``: the walking trot (Table II TrotWalk) at a planar velocity command.

Command: (vx [m/s], vy [m/s], yaw rate [rad/s]), reached by a 0.5 m/s^2 ramp from the stand
(default (0.5, 0, 0); limits +-1.6 m/s, +-0.5 m/s, +-1.5 rad/s).
Reward: :data:`envs.tasks.locomotion.LOCOMOTION_WEIGHTS`.
"""

from envs.tasks.locomotion import VelocityTask
from rfmpc.stack import RampSpec

TROT = VelocityTask(
    name="trot",
    motion="walking_trot",
    reference=RampSpec,
    default_command=(0.5, 0.0, 0.0),
    command_limits=((-1.6, 1.6), (-0.5, 0.5), (-1.5, 1.5)),
)
"""Commands up to 1.6 m/s: the zero action falls above about 1 m/s in PyBullet, a policy's shorter
gait timing reaches further (the speed range of the learning benchmarks)."""
