"""When a robot counts as fallen: the one fall check of environments, studies and the runtime."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfmpc.errors import ConfigError
from rfmpc.srb import BodyState

UP_WORLD = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class FallLimits:
    """The body is down once its CoM is less than ``min_height_m`` [m] above the ground or its
    z-axis is more than ``max_tilt_rad`` [rad] from the ground's normal (or its state is not finite).
    """

    min_height_m: float = 0.1
    max_tilt_rad: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_height_m) and 0.0 < self.max_tilt_rad <= math.pi):
            raise ConfigError(f"FallLimits needs a finite height and a tilt in (0, pi], got {self!r}")


LOCOMOTION_FALL = FallLimits(min_height_m=0.1, max_tilt_rad=1.0)
"""Walking, bounding, pose and balance tasks: CoM below 0.1 m or tilted by more than 1 rad."""
STUDY_FALL = FallLimits(min_height_m=0.05, max_tilt_rad=0.5 * math.pi)
"""The paper's SRB studies, whose motions tilt far (twist jump on a slope): CoM below 5 cm or
upside down."""


def has_fallen(
    body: BodyState,
    limits: FallLimits,
    ground_point_world=(0.0, 0.0, 0.0),
    ground_normal_world=UP_WORLD,
) -> bool:
    """Whether ``body`` is down against a ground plane through ``ground_point_world`` (3,) [m] with
    unit normal ``ground_normal_world`` (3,), both in {S}."""
    if not body.is_finite():
        return True
    nx, ny, nz = (float(n) for n in ground_normal_world)
    gx, gy, gz = (float(g) for g in ground_point_world)
    px, py, pz = body.p_com_world.tolist()
    height = (px - gx) * nx + (py - gy) * ny + (pz - gz) * nz
    up = np.asarray(body.R_world_from_body)[:, 2].tolist()
    cos_tilt = up[0] * nx + up[1] * ny + up[2] * nz
    return height < limits.min_height_m or cos_tilt < math.cos(limits.max_tilt_rad)
