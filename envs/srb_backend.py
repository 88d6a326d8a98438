"""The paper's single-rigid-body plant as a backend: forces in (through
:class:`envs.loops.HeldForceLoop`), the body state and kinematic joint angles out.

The plant has no legs: its joints are the inverse kinematics of the kinematic feet, and their rates
the difference of those angles over the last physics step; it has no IMU, so the controller runs on
the ground truth and the schedule. With the compiled kernels in force at the backend's construction
(:mod:`rfmpc.jit`, the default) its plants integrate in compiled held steps and the joint angles
come from one kernel call (:func:`rfmpc.srb_kernels.joint_angles`); otherwise from numpy.
"""

from __future__ import annotations

import math

import numpy as np

from envs.srb_sim import SRBSimulator
from envs.world import World
from rfmpc import jit, srb_kernels
from rfmpc.errors import ShapeError
from rfmpc.leg import SIDE, inverse_kinematics
from rfmpc.robot import PANTHER, RobotParams
from rfmpc.srb import BodyState
from rfmpc.stack import Measurement


class SRBBackend:
    """The SRB plant with four kinematic feet.

    Args:
        robot: the plant's mass and inertia (scale them for model mismatch: the controller keeps
            its own model) and geometry.
        physics_dt_s: physics step [s].
        friction: ground Coulomb coefficient (tangential forces clipped to it).
        world: the ground (a rocking platform moves the support plane).
    """

    def __init__(
        self,
        robot: RobotParams = PANTHER,
        physics_dt_s: float = 1e-3,
        friction: float = 1.0,
        world: World | None = None,
    ) -> None:
        self.robot, self.physics_dt_s, self.friction = robot, float(physics_dt_s), float(friction)
        self.world = World() if world is None else world
        self.sim: SRBSimulator | None = None
        self._kernels = jit.backend()
        self._abad_offsets = SIDE * robot.abad_offset_m

    def set_friction(self, friction: float) -> None:
        """The ground's Coulomb coefficient from the next :meth:`reset` on."""
        self.friction = float(friction)

    def reset(
        self, rng: np.random.Generator, height_m: float, pose: tuple[BodyState, np.ndarray] | None = None
    ) -> Measurement:
        """The body at rest ``height_m`` above the feet, under the shoulders on the world's ground,
        or at ``pose``: a body state and the (4, 3) foot contact points [m] in {S}, kept where
        given (feet on the backflip's stage) (``rng`` is unused: the plant has no sensor noise)."""
        if pose is not None:
            body, feet = pose
            with jit.kernels(self._kernels):
                self.sim = SRBSimulator(self.robot, body, np.array(feet, dtype=float), self.physics_dt_s,
                                        friction=self.friction, project_feet=False)  # fmt: skip
            self._q = self.joint_angles()
            return self.measure(self._q)
        ground = self.world.ground_height_m
        body = BodyState(np.array([0.0, 0.0, ground + height_m]), np.zeros(3), np.eye(3), np.zeros(3))
        motion = None
        if self.world.rocking is not None:
            rocking = self.world.rocking
            motion = lambda t_s: rocking.top_frame(t_s, ground)  # noqa: E731
        feet = self.robot.nominal_feet_world() + np.array([0.0, 0.0, ground])
        with jit.kernels(self._kernels):
            self.sim = SRBSimulator(self.robot, body, feet, self.physics_dt_s, friction=self.friction,
                                    ground_motion=motion)  # fmt: skip
        self._q = self.joint_angles()
        return self.measure(self._q)

    @property
    def truth(self) -> BodyState:
        """The plant's body state now."""
        return self.sim.state

    def joint_angles(self) -> np.ndarray:
        """(12,) joint angles that put the feet (contact points) where the plant has them.

        Raises:
            ShapeError: the plant's state or feet are not finite.
        """
        body, robot = self.sim.state, self.robot
        if self._kernels == "numba":
            f64 = np.ascontiguousarray
            q = srb_kernels.joint_angles(
                f64(body.p_com_world, dtype=float), f64(body.R_world_from_body, dtype=float), self.sim.feet,
                robot.foot_radius_m, robot.hip_positions_body, self._abad_offsets, robot.thigh_length_m,
                robot.shank_length_m,
            )  # fmt: skip
            if not math.isfinite(sum(q.tolist())):
                raise ShapeError(f"the plant's feet are not finite relative to its body: joint angles {q}")
            return q
        centres = self.sim.feet + np.array([0.0, 0.0, robot.foot_radius_m])
        relative = (centres - body.p_com_world) @ body.R_world_from_body - robot.hip_positions_body
        return np.concatenate([inverse_kinematics(leg, relative[leg], robot) for leg in range(4)])

    def measure(self, q_one_step_ago: np.ndarray, t_s: float = 0.0) -> Measurement:
        """The state at ``t_s`` [s] (now): ground truth, joint angles, and their rates against
        ``q_one_step_ago``."""
        q = self.joint_angles()
        return Measurement(t_s, q, (q - q_one_step_ago) / self.physics_dt_s, ground_truth=self.sim.state)

    def close(self) -> None:
        """Nothing to release."""
