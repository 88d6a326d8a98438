"""A platform pivoted under its centre and rocked about x and y (the balance task, paper Fig. 12).

The platform is a 0.6 x 0.4 x 0.02 m board on two stacked revolute joints (roll, then pitch) at a
pivot in its mid-plane, driven along a :class:`envs.rocking.RockingMotion`. It lives in the robot's
PyBullet client.
"""

from __future__ import annotations

import numpy as np

from envs.pybullet_quiet import pybullet
from envs.pybullet_sim import PyBulletPanther, rotation_from_quaternion
from envs.rocking import BOARD_HALF_THICKNESS_M, RockingMotion


class RockingPlatform:
    """The board under the robot; call :meth:`drive` before every physics step.

    Args:
        sim: the robot's simulation (the platform joins its client).
        motion: how the platform rocks.
        top_height_m: height of the board's upper surface when level [m].
    """

    HALF_EXTENTS = (0.3, 0.2, BOARD_HALF_THICKNESS_M)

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
