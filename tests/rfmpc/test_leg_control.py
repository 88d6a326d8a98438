import numpy as np

from rfmpc import so3
from rfmpc.leg import foot_jacobian, foot_position_body
from rfmpc.leg_control import SwingGains, jacobian_rate_product, leg_torques, swing_leg_torques
from rfmpc.leg_dynamics import LegInertia, bias_torques, mass_matrix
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


LEG = LegInertia(
    masses=(0.04, 0.05, 0.036),
    coms=(np.array([0.0, 0.025, 0.0]), np.array([0.0, 0.0, -0.07]), np.array([0.0, 0.0, -0.072])),
    inertias=(np.eye(3) * 1e-5, np.diag([8e-5, 8e-5, 1e-7]), np.diag([6e-5, 6e-5, 1e-7])),
)
"""A leg's links for the feed-forward tests (any consistent model does; these are near the URDF's)."""


def test_jacobian_rate_product_is_the_foot_acceleration_at_zero_joint_acceleration():
    rng = np.random.default_rng(4)
    for leg in range(4):
        q0 = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-1.0, 1.0), rng.uniform(-2.4, -0.4)])
        dq = rng.normal(size=3) * 5.0
        dt = 1e-5

        def velocity(t, q0=q0, dq=dq, leg=leg):  # q(t) = q0 + t dq, so ddq = 0
            return foot_jacobian(leg, q0 + t * dq, PANTHER) @ dq

        numeric = (velocity(dt) - velocity(-dt)) / (2 * dt)
        np.testing.assert_allclose(jacobian_rate_product(leg, q0, dq, PANTHER), numeric, atol=1e-6)
    assert not jacobian_rate_product(0, Q[:3], np.zeros(3), PANTHER).any()


def test_feed_forward_makes_the_model_leg_follow_the_desired_foot_acceleration():
    """On the stationary-base model D ddq + h = tau, eqs. 47-49 at zero error give J ddq + Jdot dq = a_d."""
    rng = np.random.default_rng(5)
    gravity = so3.exp(np.array([0.2, -0.1, 0.0])).T @ np.array([0.0, 0.0, -9.81])
    for leg in range(4):
        q = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.8, 0.8), rng.uniform(-2.2, -0.6)])
        dq = rng.normal(size=3) * 4.0
        jacobian = foot_jacobian(leg, q, PANTHER)
        a_des = rng.normal(size=3) * 30.0
        tau = swing_leg_torques(
            leg, q, dq, foot_position_body(leg, q, PANTHER), jacobian @ dq, a_des, PANTHER, SwingGains(),
            LEG, gravity,
        )  # fmt: skip
        mass = mass_matrix(leg, q, PANTHER, LEG)
        ddq = np.linalg.solve(mass, tau - bias_torques(leg, q, dq, PANTHER, LEG, gravity))
        achieved = jacobian @ ddq + jacobian_rate_product(leg, q, dq, PANTHER)
        np.testing.assert_allclose(achieved, a_des, rtol=1e-3, atol=1e-3)  # damped J^-1: ~lambda^2


def test_gravity_compensation_holds_a_resting_leg_and_feedback_alone_does_not():
    q = Q[:3]
    foot = foot_position_body(0, q, PANTHER)
    gravity = np.array([0.0, 0.0, -9.81])
    args = (0, q, np.zeros(3), foot, np.zeros(3), np.zeros(3), PANTHER, SwingGains())
    tau = swing_leg_torques(*args, LEG, gravity)
    np.testing.assert_allclose(tau, bias_torques(0, q, np.zeros(3), PANTHER, LEG, gravity), atol=1e-12)
    assert np.abs(tau).max() > 0.05  # the leg's weight is not negligible at the hip
    assert not swing_leg_torques(*args, None, gravity).any()


def test_a_foot_carried_along_by_the_body_has_no_velocity_error():
    """v_d,B = R^T (v_d - v_com) - omega x p_d,B: a world velocity matching the body's motion at the
    foot asks nothing of the joints."""
    omega, v_com = np.array([0.3, -0.5, 1.0]), np.array([0.4, -0.2, 0.1])
    feet_body = np.stack([foot_position_body(leg, Q[3 * leg : 3 * leg + 3], PANTHER) for leg in range(4)])
    centres_world = feet_body @ ROTATION.T
    carried = v_com + np.cross(ROTATION @ omega, centres_world)
    tau = leg_torques(
        Q, np.zeros(12), ROTATION, omega, v_com, np.zeros(4, bool), np.zeros((4, 3)), centres_world,
        np.zeros(3), PANTHER, ActuatorParams(), SwingGains(), carried,
    )  # fmt: skip
    np.testing.assert_allclose(tau, 0.0, atol=1e-12)
    still = leg_torques(
        Q, np.zeros(12), ROTATION, omega, v_com, np.zeros(4, bool), np.zeros((4, 3)), centres_world,
        np.zeros(3), PANTHER, ActuatorParams(), SwingGains(),
    )  # fmt: skip
    assert np.abs(still).max() > 0.1  # a foot held still in the world must move against the body


def test_swing_torques_stay_finite_and_clipped_for_non_finite_joints_and_singular_legs():
    stretched = np.tile([0.0, 0.0, 0.0], 4)  # knees straight: J is singular
    targets = np.zeros((4, 3))
    for q, dq in ((stretched, np.ones(12)), (np.full(12, np.nan), np.zeros(12)), (Q, np.full(12, np.inf))):
        tau = leg_torques(
            q, dq, ROTATION, np.zeros(3), np.zeros(3), np.zeros(4, bool), np.zeros((4, 3)), targets,
            np.zeros(3), PANTHER, ActuatorParams(), SwingGains(), np.ones((4, 3)), np.full((4, 3), 50.0),
            [LEG] * 4,
        )  # fmt: skip
        assert np.isfinite(tau).all() and np.abs(tau).max() <= ActuatorParams().max_torque_Nm
