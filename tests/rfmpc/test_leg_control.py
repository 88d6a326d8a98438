import numpy as np

from rfmpc import so3
from rfmpc.leg import foot_jacobian, foot_position_body
from rfmpc.leg_control import SwingGains, leg_torques
from rfmpc.robot import PANTHER, ActuatorParams

Q = np.tile([0.1, 0.8, -1.5], 4)
ROTATION = so3.exp(np.array([0.1, -0.2, 0.3]))


def torques(stance, forces, targets=None, dq=None, limits=None, q=Q):
    return leg_torques(
        q, np.zeros(12) if dq is None else dq, ROTATION, np.zeros(3), np.zeros(3), stance, forces,
        np.zeros((4, 3)) if targets is None else targets, np.zeros(3), PANTHER,
        ActuatorParams() if limits is None else limits, SwingGains(),
    )  # fmt: skip


def test_stance_torques_do_the_virtual_work_of_pushing_the_ground():
    forces = np.array([[1.0, -2.0, 15.0], [0.5, 1.0, 12.0], [-1.0, 0.0, 14.0], [2.0, 2.0, 10.0]])
    tau = torques(np.ones(4, bool), forces)
    rng = np.random.default_rng(0)
    for leg in range(4):
        dq = rng.normal(size=3)
        foot_velocity_world = ROTATION @ foot_jacobian(leg, Q[3 * leg : 3 * leg + 3], PANTHER) @ dq
        # power into the joints equals the power the foot delivers against the ground force
        assert np.isclose(tau[3 * leg : 3 * leg + 3] @ dq, -forces[leg] @ foot_velocity_world)


def test_swing_servo_pulls_the_foot_toward_its_target_and_torques_are_clipped():
    stance = np.zeros(4, bool)
    feet_world = np.stack(
        [ROTATION @ foot_position_body(leg, Q[3 * leg : 3 * leg + 3], PANTHER) for leg in range(4)]
    )
    targets = feet_world + np.array([0.0, 0.0, 0.02])
    tau = torques(stance, np.zeros((4, 3)), targets)
    for leg in range(4):
        jacobian = foot_jacobian(leg, Q[3 * leg : 3 * leg + 3], PANTHER)
        motion_world = ROTATION @ jacobian @ tau[3 * leg : 3 * leg + 3]  # direction the torques move the foot
        assert motion_world[2] > 0.0
    big = torques(np.ones(4, bool), np.full((4, 3), 1e4), limits=ActuatorParams(max_torque_Nm=5.0))
    assert np.abs(big).max() <= 5.0


def test_non_finite_inputs_never_leave_as_torques():
    forces = np.full((4, 3), np.nan)
    tau = torques(np.ones(4, bool), forces)
    assert np.isfinite(tau).all()
