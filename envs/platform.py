"""A platform pivoted under its centre and rocked about x and y (the balance task, paper Fig. 12).

The platform is a 0.6 x 0.4 x 0.02 m board on two stacked revolute joints (roll, then pitch) at a
pivot below its centre, driven to roll = A sin(2 pi f t) and pitch = A sin(2 pi f t + pi/2), so its
normal circles the vertical. It lives in the robot's PyBullet client.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet

from envs.pybullet_sim import PyBulletPanther, rotation_from_quaternion
from rfmpc.errors import ConfigError
from rfmpc.so3 import rot_x, rot_y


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

        The same geometry as :class:`RockingPlatform`: the board turns by R = R_x(roll) R_y(pitch)
        about a pivot in its mid-plane, half a board thickness below the surface's centre.
        """
        roll, pitch = self.angles(t_s)
        rotation = rot_x(roll) @ rot_y(pitch)
        half_thickness = RockingPlatform.HALF_EXTENTS[2]
        pivot = np.array([0.0, 0.0, top_height_m - half_thickness])
        return rotation, pivot + rotation @ np.array([0.0, 0.0, half_thickness])


class RockingPlatform:
    """The board under the robot; call :meth:`drive` before every physics step.

    Args:
        sim: the robot's simulation (the platform joins its client).
        motion: how the platform rocks.
        top_height_m: height of the board's upper surface when level [m].
    """

    HALF_EXTENTS = (0.3, 0.2, 0.01)

    def __init__(self, sim: PyBulletPanther, motion: RockingMotion, top_height_m: float = 0.06) -> None:
        self.sim = sim
        self.motion = motion
        self.top_height_m = float(top_height_m)
        sim.add_scenery(self._build)

    def _build(self) -> None:
        """Create the board in the robot's client (again after each world rebuild)."""
        client = self.sim.client
        board = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=self.HALF_EXTENTS)
        visual = client.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=self.HALF_EXTENTS, rgbaColor=[0.6, 0.5, 0.4, 1]
        )
        identity = [0.0, 0.0, 0.0, 1.0]
        self.body_id = client.createMultiBody(
            baseMass=0.0,
            basePosition=[0.0, 0.0, self.top_height_m - self.HALF_EXTENTS[2]],
            linkMasses=[0.01, 2.0],
            linkCollisionShapeIndices=[-1, board],
            linkVisualShapeIndices=[-1, visual],
            linkPositions=[[0.0, 0.0, 0.0]] * 2,
            linkOrientations=[identity] * 2,
            linkInertialFramePositions=[[0.0, 0.0, 0.0]] * 2,
            linkInertialFrameOrientations=[identity] * 2,
            linkParentIndices=[0, 1],
            linkJointTypes=[pybullet.JOINT_REVOLUTE, pybullet.JOINT_REVOLUTE],
            linkJointAxis=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        )
        client.changeDynamics(self.body_id, 1, lateralFriction=self.sim.ground_friction)

    def drive(self, t_s: float) -> None:
        """Servo the two pivot joints to the motion's angles at ``t_s``."""
        self.sim.client.setJointMotorControlArray(
            self.body_id, [0, 1], pybullet.POSITION_CONTROL, targetPositions=list(self.motion.angles(t_s)),
            forces=[500.0, 500.0],
        )  # fmt: skip

    def tilt_rad(self) -> float:
        """Angle between the board's normal and the vertical [rad]."""
        rotation = rotation_from_quaternion(self.sim.client.getLinkState(self.body_id, 1)[5])
        return float(np.arccos(np.clip(rotation[2, 2], -1.0, 1.0)))

    def feet_on_board(self) -> np.ndarray:
        """(4,) bool: the feet touching the board."""
        contacts = self.sim.client.getContactPoints(self.sim.body_id, self.body_id)
        touching = {c[3] for c in contacts}
        return np.array([foot in touching for foot in self.sim.foot_ids])
