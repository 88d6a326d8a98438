"""Gymnasium environments and simulation backends of Panther (PyBullet, and the SRB plant).

Importing this package registers ``Panther/<Task>-v0`` for every task of :data:`envs.tasks.TASKS`
(``Panther/Trot-v0``, ``Panther/Bound-v0``, ``Panther/Pose-v0``, ``Panther/Balance-v0``; 10 s
episodes of 0.04 s decisions); pass ``backend="srb"`` to ``gymnasium.make`` for the
single-rigid-body plant.
"""

import gymnasium

from envs.tasks import TASKS

DECISIONS_PER_EPISODE = 250  # 10 s at 0.04 s per decision

for _name in TASKS:
    _id = f"Panther/{_name.capitalize()}-v0"
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id,
            entry_point="envs.panther_env:PantherEnv",
            kwargs={"task": _name},
            max_episode_steps=DECISIONS_PER_EPISODE,
        )
