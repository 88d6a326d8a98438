"""What a task asks of the simulated world beyond a flat plane: the ground's height, a rocking
platform and the backflip's stage. Each backend realises it its own way (PyBullet: a jointed board,
a fixed box; SRB plant: a moving support plane, feet placed on the stage)."""

from __future__ import annotations

from dataclasses import dataclass

from envs.rocking import RockingMotion


@dataclass(frozen=True)
class Stage:
    """A fixed box on the ground that the front feet stand on before the backflip.

    Attributes:
        height_m: its top's height [m].
        edge_x_m: x of its back edge [m]; it extends ``length_m`` toward +x.
        length_m, width_m: its size along x and y [m].
    """

    height_m: float
    edge_x_m: float
    length_m: float = 0.4
    width_m: float = 0.6

    def __post_init__(self) -> None:
        if not (0.0 < self.height_m <= 0.3 and self.length_m > 0.0 and self.width_m > 0.0):
            raise ValueError(f"Stage needs a height in (0, 0.3] m and a positive size, got {self!r}")


@dataclass(frozen=True)
class World:
    """The ground the robot stands on.

    Attributes:
        ground_height_m: height of the support surface when level [m] (the ground plane z = 0, or
            the platform's top).
        rocking: the platform's motion, or None for fixed ground.
        stage: the backflip's stage, or None.
    """

    ground_height_m: float = 0.0
    rocking: RockingMotion | None = None
    stage: Stage | None = None
