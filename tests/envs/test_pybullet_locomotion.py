"""Pure RF-MPC on the full multibody Panther in PyBullet: standing, pose and the walking trot."""

import numpy as np
import pytest

from envs.pybullet_sim import PyBulletPanther, quaternion_from_rotation, rotation_from_quaternion
from rfmpc import so3
from rfmpc.config import EXP_POSE, EXP_TROT_WALK
from rfmpc.gait import STAND, WALKING_TROT, GaitSchedule
from rfmpc.locomotion import LocomotionController, PoseReference, RampReference
from rfmpc.mpc import RFMPC
from rfmpc.reference import PlanarCommand, VelocityRampReference
from rfmpc.robot import PANTHER


@pytest.fixture
def sim():
    robot = PyBulletPanther()
    yield robot
    robot.close()


def run(sim, controller, seconds, on_step=None):
    for _ in range(round(seconds / sim.physics_dt_s)):
        measurement = sim.measure()
        sim.step(controller.joint_torques(sim.t, measurement.body, measurement.q, measurement.dq))
        if on_step is not None:
            on_step(sim.t, measurement, controller)
    return sim.measure()


def test_quaternion_round_trip():
    rotation = so3.exp(np.array([0.3, -1.0, 2.0]))
    np.testing.assert_allclose(
        rotation_from_quaternion(quaternion_from_rotation(rotation)), rotation, atol=1e-12
    )


def test_stands_and_tracks_a_commanded_pose(sim):
    start = sim.reset()
    assert start.foot_contact.all() or not start.foot_contact.any()  # touching, or 1e-4 m above
    target = so3.rot_z(0.2) @ so3.rot_y(0.15) @ so3.rot_x(-0.1)
    reference = PoseReference([0.0, 0.0, 0.22], target, PANTHER)
    controller = LocomotionController(RFMPC(EXP_POSE), GaitSchedule(STAND), reference, PANTHER)
    final = run(sim, controller, 1.5)
    assert np.linalg.norm(so3.log(target.T @ final.body.R_world_from_body)) < 0.02
    assert abs(final.body.p_com_world[2] - 0.22) < 0.01
    assert final.foot_contact.all()
    assert np.abs(final.body.p_com_world[:2]).max() < 0.01


@pytest.mark.slow
def test_walking_trot_at_half_a_metre_per_second(sim):
    sim.reset()
    ramp = VelocityRampReference(PANTHER, PlanarCommand(vx=0.5), accel_mps2=0.5)
    controller = LocomotionController(
        RFMPC(EXP_TROT_WALK), GaitSchedule(WALKING_TROT), RampReference(ramp), PANTHER, foothold_gain=0.8
    )
    orientation_errors, velocity_errors = [], []

    def record(t, measurement, ctrl):
        reference = ctrl.last_command.reference
        if t > 1.5:
            rotation_error = reference.R_world_from_body[0].T @ measurement.body.R_world_from_body
            orientation_errors.append(np.linalg.norm(so3.log(rotation_error)))
            velocity_errors.append(
                np.linalg.norm(measurement.body.v_com_world[:2] - reference.v_com_world[0, :2])
            )

    final = run(sim, controller, 4.0, record)
    assert final.body.p_com_world[2] > 0.15
    assert max(orientation_errors) < 0.06
    assert np.mean(velocity_errors) < 0.1
    assert final.body.p_com_world[0] > 1.2
