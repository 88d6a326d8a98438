"""``Panther/Bound-v0``: the bound (Table II Sim. Bound gains and timing) at a planar velocity.

Command: (vx [m/s], vy [m/s], yaw rate [rad/s]), reached by a 1 m/s^2 ramp (default (1, 0, 0);
limits vx in [-1, 3] m/s (the paper's SRB bound runs 2.5 m/s), +-0.3 m/s, +-1 rad/s);
the bound fades in from the stand over one gait period (from rest the full cycle put the body
0.155 rad off its pitch reference in the first 0.1 s, faded in 0.067 rad; PyBullet, measured).
Reward: :data:`envs.tasks.locomotion.LOCOMOTION_WEIGHTS`.
"""

from envs.tasks.locomotion import VelocityTask
from rfmpc.stack import BoundSpec

BOUND = VelocityTask(
    name="bound",
    motion="bound",
    reference=BoundSpec,
    default_command=(1.0, 0.0, 0.0),
    command_limits=((-1.0, 3.0), (-0.3, 0.3), (-1.0, 1.0)),
)
