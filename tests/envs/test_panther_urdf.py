"""The URDF agrees with rfmpc's constants, and the hand-derived leg kinematics agree with PyBullet."""

import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

from envs.panther_urdf import JOINT_NAMES, URDF_PATH, panther_urdf, realizable_inertia
from rfmpc.leg import foot_jacobian, foot_position_body
from rfmpc.robot import LEG_NAMES, PANTHER, LegMassModel


@pytest.fixture(scope="module")
def sim():
    client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    robot = client.loadURDF(str(URDF_PATH), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True)
    yield client, robot
    client.disconnect()


def joints_by_name(client, robot):
    return {client.getJointInfo(robot, j)[1].decode(): j for j in range(client.getNumJoints(robot))}


def test_committed_urdf_is_the_generated_one():
    assert URDF_PATH.read_text() == panther_urdf()


def test_mass_inertia_and_leg_mass_fraction(sim):
    client, _ = sim
    # a fixed base reports no mass; without the flag PyBullet derives inertia from collision shapes
    robot = client.loadURDF(
        str(URDF_PATH), [0, 0, 1], [0, 0, 0, 1], flags=pybullet.URDF_USE_INERTIA_FROM_FILE
    )
    masses = [client.getDynamicsInfo(robot, link)[0] for link in range(-1, client.getNumJoints(robot))]
    assert sum(masses) == pytest.approx(PANTHER.mass_kg, abs=1e-9)
    assert 4 * LegMassModel().leg_kg < 0.1 * PANTHER.mass_kg
    loaded = np.asarray(client.getDynamicsInfo(robot, -1)[2])
    np.testing.assert_allclose(loaded, realizable_inertia(PANTHER.inertia_body), rtol=1e-5)
    # Table I itself is not a rigid body's inertia; the URDF departs from it by the least it must
    np.testing.assert_allclose(loaded, PANTHER.inertia_body, atol=0.0045)
    assert loaded[0] + loaded[2] > loaded[1]


def test_realizable_inertia_is_the_identity_on_valid_tensors_and_fixes_table_one():
    assert realizable_inertia((0.1, 0.2, 0.25)) == (0.1, 0.2, 0.25)
    fixed = realizable_inertia((0.026, 0.112, 0.075))
    assert fixed[0] + fixed[2] == pytest.approx(fixed[1] + 1e-3)
    assert sum(fixed) == pytest.approx(0.026 + 0.112 + 0.075 + 0.004, abs=1e-12)


def test_joint_order_types_and_hip_positions(sim):
    client, robot = sim
    revolute = [
        j
        for j in range(client.getNumJoints(robot))
        if client.getJointInfo(robot, j)[2] == pybullet.JOINT_REVOLUTE
    ]
    assert tuple(client.getJointInfo(robot, j)[1].decode() for j in revolute) == JOINT_NAMES
    names = joints_by_name(client, robot)
    for leg, name in enumerate(LEG_NAMES):
        parent_frame = client.getJointInfo(robot, names[f"{name}_abad"])[14]
        np.testing.assert_allclose(parent_frame, PANTHER.hip_positions_body[leg], atol=1e-12)


def test_leg_kinematics_match_pybullet_at_random_configurations(sim):
    client, robot = sim
    names = joints_by_name(client, robot)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = np.concatenate(
            [[rng.uniform(-0.6, 0.6), rng.uniform(-1.5, 1.5), rng.uniform(-2.5, -0.3)] for _ in range(4)]
        )
        for index, name in enumerate(JOINT_NAMES):
            client.resetJointState(robot, names[name], q[index])
        for leg, name in enumerate(LEG_NAMES):
            foot = names[f"{name}_foot_fixed"]
            position = client.getLinkState(robot, foot, computeForwardKinematics=True)[4]
            np.testing.assert_allclose(
                position, foot_position_body(leg, q[3 * leg : 3 * leg + 3], PANTHER), atol=1e-9
            )
            linear, _ = client.calculateJacobian(robot, foot, [0, 0, 0], list(q), [0.0] * 12, [0.0] * 12)
            jacobian = np.asarray(linear)[:, 3 * leg : 3 * leg + 3]
            np.testing.assert_allclose(
                jacobian, foot_jacobian(leg, q[3 * leg : 3 * leg + 3], PANTHER), atol=1e-9
            )


def test_link_lengths_at_zero_angles(sim):
    client, robot = sim
    names = joints_by_name(client, robot)
    for name in JOINT_NAMES:
        client.resetJointState(robot, names[name], 0.0)
    for name in LEG_NAMES:
        knee = np.asarray(client.getLinkState(robot, names[f"{name}_knee"], computeForwardKinematics=True)[4])
        foot = np.asarray(
            client.getLinkState(robot, names[f"{name}_foot_fixed"], computeForwardKinematics=True)[4]
        )
        hip = np.asarray(client.getLinkState(robot, names[f"{name}_hip"], computeForwardKinematics=True)[4])
        assert np.linalg.norm(knee - hip) == pytest.approx(PANTHER.thigh_length_m)
        assert np.linalg.norm(foot - knee) == pytest.approx(PANTHER.shank_length_m)


def test_leg_dynamics_match_pybullet_inverse_dynamics(sim):
    from rfmpc.leg_dynamics import bias_torques, inverse_dynamics, mass_matrix
    from rfmpc.robot import leg_inertia

    client, _ = sim
    robot = client.loadURDF(str(URDF_PATH), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True,
                            flags=pybullet.URDF_USE_INERTIA_FROM_FILE)  # fmt: skip
    client.setGravity(0, 0, -9.81)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.concatenate([rng.uniform([-0.5, -1.2, -2.4], [0.5, 1.2, -0.4]) for _ in range(4)])
        dq, ddq = rng.normal(size=12) * 3.0, rng.normal(size=12) * 20.0
        expected = np.asarray(client.calculateInverseDynamics(robot, list(q), list(dq), list(ddq)))
        full_mass = np.asarray(client.calculateMassMatrix(robot, list(q)))
        for leg in range(4):
            joints = slice(3 * leg, 3 * leg + 3)
            inertia = leg_inertia(leg)
            ours = inverse_dynamics(leg, q[joints], dq[joints], ddq[joints], PANTHER, inertia)
            np.testing.assert_allclose(ours, expected[joints], atol=1e-9, rtol=1e-6)
            mass = mass_matrix(leg, q[joints], PANTHER, inertia)
            np.testing.assert_allclose(mass, full_mass[joints, joints], atol=1e-10, rtol=1e-6)
            h = bias_torques(leg, q[joints], dq[joints], PANTHER, inertia)
            np.testing.assert_allclose(mass @ ddq[joints] + h, ours, atol=1e-12)
