"""How the balance task's platform rocks (paper Fig. 12).

roll = A sin(2 pi f t) and pitch = A sin(2 pi f t + pi/2): the board's normal circles the
vertical. Pure geometry, shared by the PyBullet platform (:class:`envs.platform.RockingPlatform`)
and the SRB plant's moving support.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfmpc.errors import ConfigError
from rfmpc.so3 import rot_x, rot_y

BOARD_HALF_THICKNESS_M = 0.01
"""Half the board's thickness: its pivot lies this far below the upper surface [m]."""


@dataclass(frozen=True)
class RockingMotion:
    """Amplitude [rad] and frequency [Hz] of the rocking."""

    amplitude_rad: float = 0.15
    frequency_hz: float = 0.5

    def __post_init__(self) -> None:
        if not (0.0 <= self.amplitude_rad < 0.6 and 0.0 <= self.frequency_hz <= 5.0):
            raise ConfigError(
                f"RockingMotion out of range (amplitude < 0.6 rad, frequency <= 5 Hz): {self!r}"
            )

    def angles(self, t_s: float) -> tuple[float, float]:
        """(roll, pitch) of the platform at ``t_s`` [rad]."""
        phase = 2.0 * np.pi * self.frequency_hz * t_s
        return self.amplitude_rad * np.sin(phase), self.amplitude_rad * np.sin(phase + 0.5 * np.pi)

    def top_frame(self, t_s: float, top_height_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (3, 3) and origin (3,) in {S} of the board's upper surface at ``t_s``.

        The geometry of :class:`envs.platform.RockingPlatform`: the board turns by
        R = R_x(roll) R_y(pitch) about a pivot in its mid-plane, half a board thickness below the
        surface's centre.
        """
        roll, pitch = self.angles(t_s)
        rotation = rot_x(roll) @ rot_y(pitch)
        offset = np.array([0.0, 0.0, BOARD_HALF_THICKNESS_M])
        return rotation, np.array([0.0, 0.0, top_height_m]) - offset + rotation @ offset
