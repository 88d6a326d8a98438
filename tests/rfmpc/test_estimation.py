import numpy as np

from rfmpc import so3
from rfmpc.estimation import ComplementaryFilter, ImuReading
from rfmpc.leg import foot_position_leg, inverse_kinematics
from rfmpc.robot import PANTHER
from rfmpc.srb import GRAVITY_WORLD


def test_velocity_and_position_converge_despite_accelerometer_bias_and_a_wrong_start():
    """Body gliding at constant velocity over four planted feet; the filter starts 0.3 m/s off."""
    dt, velocity = 1e-3, np.array([0.04, -0.02, 0.0])  # 8 cm in 2 s: the feet stay in reach
    rotation = so3.rot_z(0.2)
    feet_world = np.array(
        [[0.15, 0.094, 0.0], [0.15, -0.094, 0.0], [-0.15, 0.094, 0.0], [-0.15, -0.094, 0.0]]
    )
    start = np.array([0.0, 0.0, 0.2])

    def joints_at(p):
        q = []
        for leg in range(4):
            target = rotation.T @ (feet_world[leg] - p) - PANTHER.hip_positions_body[leg]
            q.append(inverse_kinematics(leg, target, PANTHER))
        return np.concatenate(q)

    estimator = ComplementaryFilter(PANTHER, dt, velocity_gain=10.0, position_gain=5.0)
    estimator.reset(start, velocity + np.array([0.3, 0.0, 0.0]), rotation, joints_at(start))
    bias = np.array([0.2, -0.1, 0.15])
    q_prev = joints_at(start)
    for k in range(1, 2001):
        p = start + velocity * k * dt
        q = joints_at(p)
        dq = (q - q_prev) / dt
        q_prev = q
        imu = ImuReading(rotation, np.zeros(3), rotation.T @ (np.zeros(3) - GRAVITY_WORLD) + bias)
        estimate = estimator.update(imu, q, dq, np.ones(4, bool))
    # steady-state velocity error of a complementary filter: the world-frame bias / K_v
    np.testing.assert_allclose(estimate.v_com_world, velocity + rotation @ bias / 10.0, atol=2e-3)
    # position: the feet anchor it (anchored at the initial, correct kinematics)
    np.testing.assert_allclose(estimate.p_com_world, p, atol=0.01)
    check = foot_position_leg(0, q[:3], PANTHER) + PANTHER.hip_positions_body[0]
    np.testing.assert_allclose(p + rotation @ check, feet_world[0], atol=1e-9)


def test_flight_integrates_the_accelerometer_alone():
    estimator = ComplementaryFilter(PANTHER, 1e-3)
    estimator.reset(np.array([0.0, 0.0, 0.3]), np.array([1.0, 0.0, 2.0]), np.eye(3), np.zeros(12))
    falling = ImuReading(np.eye(3), np.zeros(3), np.zeros(3))  # free fall: no specific force
    for _ in range(100):
        estimate = estimator.update(falling, np.zeros(12), np.zeros(12), np.zeros(4, bool))
    np.testing.assert_allclose(estimate.v_com_world, [1.0, 0.0, 2.0 - 9.81 * 0.1], atol=1e-9)
