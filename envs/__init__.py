"""Gymnasium environments and simulation backends of Panther (PyBullet, and the SRB plant).

Importing this package registers ``Panther/<Task>-v0`` for every task of :data:`envs.tasks.TASKS`
(``Panther/Trot-v0``, ``Panther/Bound-v0``, ``Panther/Pose-v0``, ``Panther/Balance-v0``; 10 s
episodes of 0.04 s decisions) and ``Panther/Backflip-v0`` (:mod:`envs.backflip_env`, one flip per
episode); pass ``backend="srb"`` to ``gymnasium.make`` for the single-rigid-body plant.

Each id's vector entry point is :class:`envs.vector_srb.SRBVectorEnv`, many SRB robots in one
process: ``gymnasium.make_vec("Panther/Trot-v0", num_envs=16)`` builds it (the default mode for
these ids), and ``vectorization_mode="sync"`` or ``"async"`` gives gymnasium's vector envs over
single environments of either backend.
"""

from functools import partial

import gymnasium

from envs.tasks import TASKS
from envs.vector_srb import SRBVectorEnv

DECISIONS_PER_EPISODE = 250  # 10 s at 0.04 s per decision
FLIP_DECISIONS = 60  # the flip's episode ends itself after about 2 s (50 decisions)

for _name in TASKS:
    _id = f"Panther/{_name.capitalize()}-v0"
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id,
            entry_point="envs.panther_env:PantherEnv",
            vector_entry_point=partial(SRBVectorEnv, _id),
            kwargs={"task": _name},
            max_episode_steps=DECISIONS_PER_EPISODE,
        )

if "Panther/Backflip-v0" not in gymnasium.registry:
    gymnasium.register(
        id="Panther/Backflip-v0",
        entry_point="envs.backflip_env:BackflipEnv",
        vector_entry_point=partial(SRBVectorEnv, "Panther/Backflip-v0"),
        max_episode_steps=FLIP_DECISIONS,
    )
