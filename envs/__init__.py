"""Gymnasium environments and simulation backends of Panther (PyBullet, and the SRB plant).

Importing this package registers ``Panther/<Task>-v0`` for every task of :data:`envs.tasks.TASKS`
(``Panther/Trot-v0``, ``Panther/Bound-v0``, ``Panther/Pose-v0``, ``Panther/Balance-v0``; 10 s
episodes of 0.04 s decisions) and ``Panther/Backflip-v0`` (:mod:`envs.backflip_env`, one flip per
episode); pass ``backend="srb"`` to ``gymnasium.make`` for the single-rigid-body plant.
"""

import gymnasium

from envs.tasks import TASKS

DECISIONS_PER_EPISODE = 250  # 10 s at 0.04 s per decision
FLIP_DECISIONS = 60  # the flip's episode ends itself after about 2 s (50 decisions)

for _name in TASKS:
    _id = f"Panther/{_name.capitalize()}-v0"
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id,
            entry_point="envs.panther_env:PantherEnv",
            kwargs={"task": _name},
            max_episode_steps=DECISIONS_PER_EPISODE,
        )

if "Panther/Backflip-v0" not in gymnasium.registry:
    gymnasium.register(
        id="Panther/Backflip-v0",
        entry_point="envs.backflip_env:BackflipEnv",
        max_episode_steps=FLIP_DECISIONS,
    )
