"""Panther in PyBullet as the robot behind the stack: :class:`rfmpc.stack.JointCommand` in,
:class:`rfmpc.stack.Measurement` out, one physics step at a time.

What the robot would measure is simulated here: a noisy, biased IMU (:class:`envs.imu.SimulatedImu`)
and the joint encoders (no torque sensing: the stack's observer uses the torques it commanded,
which the simulated drivers apply exactly within their limit); the simulator's base state comes
along as ground truth (for reward, termination and ground-truth
control). The joints behave like the motor drivers: the command's PD law plus feed-forward on the
latest joint state, saturated at the actuator limit (a command with a non-finite torque gives zero
torque).
"""

from __future__ import annotations

import math

import numpy as np

from envs.imu import ImuNoise, SimulatedImu
from envs.pybullet_quiet import pybullet
from envs.pybullet_sim import PyBulletPanther, SimulatedState
from envs.world import Stage, World
from rfmpc import jit, leg_kernels
from rfmpc.robot import PANTHER, ActuatorParams, RobotParams
from rfmpc.srb import BodyState
from rfmpc.stack import JointCommand, Measurement

MOTOR_LOSS_PER_NM2 = 0.3
"""Copper-loss coefficient of the motor model [W / (N m)^2] (the energy of a cost of transport, as
in Yang et al., CoRL 2021)."""


class PyBulletBackend:
    """The multibody Panther in its own PyBullet client.

    Args:
        robot: the constants the URDF was generated from.
        physics_dt_s: physics step [s].
        friction: ground friction coefficient.
        mass_scale: factor on every link's mass and inertia (model mismatch: the controller keeps
            the nominal model).
        world: the ground (a rocking platform is built into the scene if it has one).
        imu: simulate the IMU (False: measurements carry no IMU fields, for ground-truth control).
        imu_noise: the IMU's noise and bias levels.
        actuators: joint torque limits of the simulated drivers.
        render: open PyBullet's GUI.
    """

    def __init__(
        self,
        robot: RobotParams = PANTHER,
        physics_dt_s: float = 1e-3,
        friction: float = 1.0,
        mass_scale: float = 1.0,
        world: World | None = None,
        imu: bool = True,
        imu_noise: ImuNoise | None = None,
        actuators: ActuatorParams | None = None,
        render: bool = False,
    ) -> None:
        self.world = World() if world is None else world
        self.sim = PyBulletPanther(robot, physics_dt_s, friction, render, mass_scale=mass_scale)
        self.physics_dt_s = self.sim.physics_dt_s
        self.platform = None
        if self.world.rocking is not None:
            from envs.platform import RockingPlatform

            self.platform = RockingPlatform(self.sim, self.world.rocking, self.world.ground_height_m)
        if self.world.stage is not None:
            self.sim.add_scenery(lambda: self._build_stage(self.world.stage))
        self.imu, self.imu_noise = bool(imu), imu_noise
        self._limit = (ActuatorParams() if actuators is None else actuators).max_torque_Nm
        self._compiled = jit.compiled()
        self._imu: SimulatedImu | None = None
        self._state: SimulatedState | None = None

    def set_friction(self, friction: float) -> None:
        """The ground's friction coefficient from the next :meth:`reset` on (the world is rebuilt there)."""
        self.sim.ground_friction = float(friction)

    def _build_stage(self, stage: Stage) -> None:
        """The stage as a fixed box with the ground's friction."""
        client = self.sim.client
        half = [0.5 * stage.length_m, 0.5 * stage.width_m, 0.5 * stage.height_m]
        shape = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        centre = [stage.edge_x_m + half[0], 0.0, half[2]]
        self.stage_id = client.createMultiBody(0, shape, -1, centre)
        client.changeDynamics(self.stage_id, -1, lateralFriction=self.sim.ground_friction)

    def reset(
        self, rng: np.random.Generator, height_m: float, pose: tuple[BodyState, np.ndarray] | None = None
    ) -> Measurement:
        """Stand the robot at rest, its base ``height_m`` above the feet on the world's ground, or
        at ``pose`` (the base state, whose velocities are ignored, and (12,) joint angles [rad]); a
        new IMU (biases drawn from ``rng``). Returns the first measurement (t = 0)."""
        self._steps = 0
        self.motor_work_J = 0.0
        """The motors' energy since the reset [J]: the integral of sum_j max(tau_j omega_j + 0.3
        tau_j^2, 0) dt (mechanical power plus copper losses, none recovered)."""
        self._state = self.sim.reset(height_m=height_m, ground_z_m=self.world.ground_height_m)
        if pose is not None:
            self.sim.show(*pose)
            self._state = self.sim.measure(contacts=False)
        self._imu = SimulatedImu(rng, self.imu_noise) if self.imu else None
        return self._measurement(np.zeros(3))

    @property
    def t_s(self) -> float:
        """Simulated time since the reset [s]."""
        return self._steps * self.physics_dt_s

    @property
    def truth(self) -> BodyState:
        """The simulator's base state now."""
        return self._state.body

    @property
    def state(self) -> SimulatedState:
        """The simulator's whole state now."""
        return self._state

    def step(self, command: JointCommand, external_force_world: np.ndarray | None = None) -> Measurement:
        """Apply ``command`` (and a (3,) force [N] at the base CoM, if given) for one physics step."""
        before = self._state
        limit = self._limit
        tau = command.torques(before.q, before.dq).tolist()
        if not math.isfinite(sum(tau)):  # the drivers refuse it: zero torque
            tau = [0.0] * len(tau)
        elif max(tau) > limit or min(tau) < -limit:  # the drivers saturate
            tau = [min(max(x, -limit), limit) for x in tau]
        if self.platform is not None:
            self.platform.drive(self.t_s)
        self.motor_work_J += self.physics_dt_s * self._motor_power(tau, before.dq)
        self.sim.step(tau, external_force_world)
        self._steps += 1
        self._state = state = self.sim.measure(contacts=False)
        if self._imu is None:
            return Measurement(self.t_s, state.q, state.dq, ground_truth=state.body)
        dt = self.physics_dt_s
        v0, v1 = before.body.v_com_world.tolist(), state.body.v_com_world.tolist()
        return self._measurement(((v1[0] - v0[0]) / dt, (v1[1] - v0[1]) / dt, (v1[2] - v0[2]) / dt))

    def _motor_power(self, tau: list[float], dq: np.ndarray) -> float:
        """sum_j max(tau_j dq_j + 0.3 tau_j^2, 0) [W] of the applied torques (12 floats) at the joint
        rates (12,): by the compiled :func:`rfmpc.leg_kernels.motor_power`, or on Python floats
        under ``jit.kernels("numpy")`` (read at construction)."""
        if self._compiled:
            return leg_kernels.motor_power(np.array(tau), dq, MOTOR_LOSS_PER_NM2)
        return sum(max(t * w + MOTOR_LOSS_PER_NM2 * t * t, 0.0) for t, w in zip(tau, dq.tolist()))

    def _measurement(self, acceleration_world) -> Measurement:
        """The measurement of the current state, the IMU seeing ``acceleration_world`` (3,) [m/s^2]
        (an array or three floats)."""
        state = self._state
        if self._imu is None:
            return Measurement(self.t_s, state.q, state.dq, ground_truth=state.body)
        quaternion, gyro, accel = self._imu.read(state.body, state.quaternion_wxyz, acceleration_world)
        return Measurement(self.t_s, state.q, state.dq, quaternion, gyro, accel, None, state.body)

    def contact_forces_world(self) -> np.ndarray:
        """(4, 3) contact forces on the feet FL, FR, HL, HR [N] in {S}: the simulator's contact points of
        the latest step (ground and scenery), normal force plus both friction components."""
        sim, forces = self.sim, np.zeros((4, 3))
        legs = {link: leg for leg, link in enumerate(sim.foot_ids)}
        for contact in sim.client.getContactPoints(bodyA=sim.body_id):
            leg = legs.get(contact[3])
            if leg is not None:
                normal, friction_1, friction_2 = (np.asarray(contact[i]) for i in (7, 11, 13))
                forces[leg] += contact[9] * normal + contact[10] * friction_1 + contact[12] * friction_2
        return forces

    def contacts(self) -> tuple[set[int], np.ndarray]:
        """The robot's links (PyBullet indices, -1 the base) touching the ground or the scenery in
        the latest step, feet included, and the (4,) normal forces on the feet FL, FR, HL, HR [N]."""
        sim = self.sim
        touching, normal = set(), np.zeros(4)
        legs = {link: leg for leg, link in enumerate(sim.foot_ids)}
        for contact in sim.client.getContactPoints(bodyA=sim.body_id):
            if contact[2] == sim.body_id:
                continue
            touching.add(contact[3])
            leg = legs.get(contact[3])
            if leg is not None:
                normal[leg] += contact[9]
        return touching, normal

    def camera_image(self, target_world: np.ndarray) -> np.ndarray:
        """(240, 320, 3) uint8 frame of the scene (TinyRenderer)."""
        return self.sim.camera_image(target_world)

    def close(self) -> None:
        """Disconnect the physics client."""
        self.sim.close()
