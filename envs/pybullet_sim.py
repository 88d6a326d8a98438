"""Panther in PyBullet: one physics client per instance, torque-controlled joints at 1 kHz or finer.

The physics under :class:`envs.pybullet_backend.PyBulletBackend`: it reports the simulator's state
(base pose and twist, joint angles and rates) and takes joint torques. Quaternions in PyBullet's
x, y, z, w order exist only here (:func:`rotation_from_quaternion` and :meth:`PyBulletPanther.measure`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from envs.panther_urdf import JOINT_NAMES, URDF_PATH
from envs.pybullet_quiet import bullet_client, pybullet, silenced
from rfmpc.errors import ConfigError
from rfmpc.leg import SIDE, inverse_kinematics
from rfmpc.robot import GRAVITY_MPS2, LEG_NAMES, PANTHER, RobotParams
from rfmpc.srb import BodyState


def rotation_from_quaternion(quaternion_xyzw) -> np.ndarray:
    """(3, 3) rotation matrix from a PyBullet quaternion (x, y, z, w)."""
    return np.asarray(pybullet.getMatrixFromQuaternion(quaternion_xyzw)).reshape(3, 3)


def quaternion_from_rotation(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """PyBullet quaternion (x, y, z, w) of a (3, 3) rotation matrix."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return float(x), float(y), float(z), float(w)


class SimulatedState(NamedTuple):
    """The simulator's state after a physics step (ground truth, not what the robot's sensors give:
    :class:`envs.pybullet_backend.PyBulletBackend` turns it into a :class:`rfmpc.stack.Measurement`;
    immutable, a named tuple because one is made every physics step).

    Attributes:
        body: base state in {S}.
        quaternion_wxyz: (4,) base orientation, body to world (w, x, y, z).
        q: (12,) joint angles [rad], legs FL, FR, HL, HR x (ABAD, HIP, KNEE).
        dq: (12,) joint rates [rad/s].
        foot_contact: (4,) bool, a foot touches the ground (simulation only; the controller does
            not use it, it is for evaluation and for tests of contact detection); None when
            measured without contacts.
    """

    body: BodyState
    quaternion_wxyz: tuple[float, float, float, float]
    q: np.ndarray
    dq: np.ndarray
    foot_contact: np.ndarray | None


class PyBulletPanther:
    """Panther on a plane in its own PyBullet client.

    Args:
        robot: the constants the URDF was generated from.
        physics_dt_s: PyBullet time step [s].
        friction: ground lateral friction coefficient.
        render: open the GUI client instead of DIRECT.
        fixed_base: bolt the base to the world (for tests of the legs alone).
        mass_scale: factor on every link's mass and inertia (a model-mismatch test: the controller
            keeps the nominal model).
    """

    def __init__(
        self,
        robot: RobotParams = PANTHER,
        physics_dt_s: float = 1e-3,
        friction: float = 1.0,
        render: bool = False,
        fixed_base: bool = False,
        mass_scale: float = 1.0,
    ) -> None:
        if not (friction > 0.0 and 0.0 < mass_scale <= 3.0):
            raise ConfigError(f"friction must be > 0 and mass_scale in (0, 3], got {friction}, {mass_scale}")
        self.robot = robot
        self.mass_scale = float(mass_scale)
        self.physics_dt_s = float(physics_dt_s)
        self.foot_radius_m = robot.foot_radius_m
        self.ground_friction = float(friction)
        self.fixed_base = bool(fixed_base)
        with silenced(1):  # PyBullet's C code prints "argv[0]=" on connecting
            self.client = bullet_client.BulletClient(
                connection_mode=pybullet.GUI if render else pybullet.DIRECT
            )
        # the calls of every physics step, bound once: BulletClient builds a partial at each access
        client = self.client
        self._joint_motors, self._step_simulation = client.setJointMotorControlArray, client.stepSimulation
        self._base_pose, self._base_velocity = client.getBasePositionAndOrientation, client.getBaseVelocity
        self._joint_states = client.getJointStates
        self._scenery: list[Callable[[], None]] = []
        self._build_world()
        self._built_fresh = True
        self.t = 0.0

    def add_scenery(self, build: Callable[[], None]) -> None:
        """Register a function that adds bodies to :attr:`client`, and run it now.

        Every :meth:`reset` after the first rebuilds the whole world (``resetSimulation``) and runs
        these again: PyBullet's ``restoreState`` left contact and solver caches behind, and two
        same-seed episodes in one client differed by 1e-7 m after four steps.
        """
        self._scenery.append(build)
        build()

    def _build_world(self) -> None:
        """Gravity, time step, ground and robot in an empty world."""
        client = self.client
        client.resetSimulation()
        client.setGravity(0.0, 0.0, -GRAVITY_MPS2)
        client.setTimeStep(self.physics_dt_s)
        # Same inputs, same trajectory: without this the contact pairs' order (and the last bits of
        # the result) depend on memory layout, and two same-seed rollouts drift apart at 1e-9.
        client.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        self.ground = client.createMultiBody(0, client.createCollisionShape(pybullet.GEOM_PLANE))
        client.changeDynamics(self.ground, -1, lateralFriction=self.ground_friction)
        self.body_id = client.loadURDF(
            str(URDF_PATH),
            [0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
            useFixedBase=self.fixed_base,
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
        )
        names = {
            client.getJointInfo(self.body_id, j)[1].decode(): j
            for j in range(client.getNumJoints(self.body_id))
        }
        self.joint_ids = [names[name] for name in JOINT_NAMES]
        self.foot_ids = [names[f"{leg}_foot_fixed"] for leg in LEG_NAMES]
        if self.mass_scale != 1.0:
            for link in range(-1, client.getNumJoints(self.body_id)):
                mass, _, inertia = client.getDynamicsInfo(self.body_id, link)[:3]
                client.changeDynamics(
                    self.body_id, link, mass=mass * self.mass_scale,
                    localInertiaDiagonal=[self.mass_scale * i for i in inertia],
                )  # fmt: skip
        for build in self._scenery:
            build()

    def close(self) -> None:
        """Disconnect the physics client."""
        self.client.disconnect()

    def nominal_joint_angles(self, height_m: float | None = None) -> np.ndarray:
        """(12,) angles placing each foot under its shoulder, ``height_m`` below the hips."""
        height = self.robot.nominal_height_m if height_m is None else height_m
        return np.concatenate(
            [
                inverse_kinematics(
                    leg, np.array([0.0, SIDE[leg] * self.robot.abad_offset_m, -height]), self.robot
                )
                for leg in range(4)
            ]
        )

    def reset(
        self, height_m: float | None = None, p_xy: tuple[float, float] = (0.0, 0.0), ground_z_m: float = 0.0
    ) -> SimulatedState:
        """Stand at rest, base ``height_m`` above the foot contact points, feet at ``ground_z_m``."""
        height = self.robot.nominal_height_m if height_m is None else height_m
        client = self.client
        if not self._built_fresh:
            self._build_world()
        self._built_fresh = False
        client.resetBasePositionAndOrientation(
            self.body_id, [p_xy[0], p_xy[1], ground_z_m + height + self.foot_radius_m], [0.0, 0.0, 0.0, 1.0]
        )
        client.resetBaseVelocity(self.body_id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        for joint, angle in zip(self.joint_ids, self.nominal_joint_angles(height)):
            client.resetJointState(self.body_id, joint, angle, 0.0)
        # Joints are torque controlled: switch PyBullet's default velocity motors off.
        client.setJointMotorControlArray(
            self.body_id, self.joint_ids, pybullet.VELOCITY_CONTROL, forces=[0.0] * 12
        )
        self.t = 0.0
        return self.measure()

    def measure(self, contacts: bool = True) -> SimulatedState:
        """The current measurement; ``contacts=False`` leaves ``foot_contact`` None (a query the
        controller never needs, skipped in the env's 1 kHz loop).

        Three PyBullet calls (base pose, base velocity, the joints' states in one batch); omega_B =
        R^T omega_S on Python floats (it runs every physics step).
        """
        position, orientation = self._base_pose(self.body_id)
        velocity, (wx, wy, wz) = self._base_velocity(self.body_id)
        matrix = pybullet.getMatrixFromQuaternion(orientation)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = matrix
        omega_body = (
            r00 * wx + r10 * wy + r20 * wz,
            r01 * wx + r11 * wy + r21 * wz,
            r02 * wx + r12 * wy + r22 * wz,
        )
        q, dq, _, _ = zip(*self._joint_states(self.body_id, self.joint_ids))
        touching = None
        if contacts:
            feet = {c[3] for c in self.client.getContactPoints(self.body_id, self.ground)}
            touching = np.array([foot in feet for foot in self.foot_ids])
        rotation = np.array(matrix).reshape(3, 3)
        body = BodyState(np.array(position), np.array(velocity), rotation, np.array(omega_body))
        x, y, z, w = orientation
        return SimulatedState(body, (w, x, y, z), np.array(q), np.array(dq), touching)

    def show(self, body: BodyState, q: np.ndarray) -> None:
        """Pose the robot (base state and (12,) joint angles) without simulating, for rendering."""
        self.client.resetBasePositionAndOrientation(
            self.body_id, body.p_com_world.tolist(), quaternion_from_rotation(body.R_world_from_body)
        )
        for joint, angle in zip(self.joint_ids, q):
            self.client.resetJointState(self.body_id, joint, float(angle))

    def camera_image(self, target_world: np.ndarray, width: int = 320, height: int = 240) -> np.ndarray:
        """(height, width, 3) uint8 frame from a camera 1 m to the robot's side-front, TinyRenderer."""
        client = self.client
        view = client.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[float(target_world[0]), float(target_world[1]), 0.15], distance=1.0,
            yaw=35.0, pitch=-20.0, roll=0.0, upAxisIndex=2,
        )  # fmt: skip
        projection = client.computeProjectionMatrixFOV(
            fov=60.0, aspect=width / height, nearVal=0.05, farVal=10.0
        )
        _, _, rgba, _, _ = client.getCameraImage(
            width, height, view, projection, renderer=pybullet.ER_TINY_RENDERER
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]

    def step(self, torques: np.ndarray, external_force_world: np.ndarray | None = None) -> None:
        """Apply (12,) joint torques [N m] (an array, or a list of floats), and a (3,) force [N] at the base
        CoM if given, for one step."""
        self._joint_motors(
            self.body_id,
            self.joint_ids,
            pybullet.TORQUE_CONTROL,
            forces=torques if isinstance(torques, list) else np.asarray(torques, dtype=float).tolist(),
        )
        if external_force_world is not None:
            position = self._base_pose(self.body_id)[0]
            self.client.applyExternalForce(
                self.body_id, -1, [float(f) for f in external_force_world], position, pybullet.WORLD_FRAME
            )
        self._step_simulation()
        self.t += self.physics_dt_s
