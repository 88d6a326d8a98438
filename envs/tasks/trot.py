"""``Panther/Trot-v0``: the walking trot (Table II TrotWalk) at a planar velocity command.

Command: (vx [m/s], vy [m/s], yaw rate [rad/s]), reached by a 0.5 m/s^2 ramp from the stand
(default (0.5, 0, 0)). Reward: :data:`envs.tasks.locomotion.LOCOMOTION_WEIGHTS`.
"""

from envs.tasks.locomotion import VelocityTask
from rfmpc.stack import RampSpec

TROT = VelocityTask(name="trot", motion="walking_trot", reference=RampSpec, default_command=(0.5, 0.0, 0.0))
