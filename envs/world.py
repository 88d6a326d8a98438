"""What a task asks of the simulated world beyond a flat plane: the ground's height and a rocking
platform. Each backend realises it its own way (PyBullet: a jointed board; SRB plant: a moving
support plane)."""

from __future__ import annotations

from dataclasses import dataclass

from envs.rocking import RockingMotion


@dataclass(frozen=True)
class World:
    """The ground the robot stands on.

    Attributes:
        ground_height_m: height of the support surface when level [m] (the ground plane z = 0, or
            the platform's top).
        rocking: the platform's motion, or None for fixed ground.
    """

    ground_height_m: float = 0.0
    rocking: RockingMotion | None = None
