import numpy as np
import pytest

from rfmpc import so3
from rfmpc.errors import ConfigError
from rfmpc.foothold import capture_point_footholds
from rfmpc.robot import PANTHER, RobotParams
from rfmpc.srb import BodyState, ExternalWrench, rk4_step, srb_accelerations

NO_FORCES = np.zeros((4, 3))
FEET = PANTHER.nominal_feet_world()


def test_panther_constants_match_table_i_and_the_authors_code():
    assert PANTHER.mass_kg == 5.5
    np.testing.assert_array_equal(np.diag(PANTHER.inertia_matrix), [0.026, 0.112, 0.075])
    np.testing.assert_allclose(PANTHER.shoulder_positions_body[0], [0.1505, 0.094, 0.0])
    np.testing.assert_allclose(PANTHER.shoulder_positions_body[3], [-0.1505, -0.094, 0.0])
    np.testing.assert_allclose(FEET[:, 2], 0.0)
    with pytest.raises(ConfigError, match="mass_kg"):
        RobotParams(mass_kg=-1.0)


def test_free_flight_conserves_energy_and_angular_momentum():
    state = BodyState(np.zeros(3), np.array([1.0, 0.0, 2.0]), so3.exp(np.array([0.3, -0.2, 1.0])),
                      np.array([2.0, 7.0, -1.0]))  # fmt: skip
    inertia = PANTHER.inertia_matrix

    def invariants(s):
        momentum_world = s.R_world_from_body @ inertia @ s.omega_body
        rotational = 0.5 * s.omega_body @ inertia @ s.omega_body
        return momentum_world, rotational

    momentum0, energy0 = invariants(state)
    for _ in range(1000):  # 1 s at 1 kHz
        state = rk4_step(state, NO_FORCES, FEET, PANTHER, 1e-3)
    momentum1, energy1 = invariants(state)
    np.testing.assert_allclose(momentum1, momentum0, rtol=1e-8, atol=1e-10)
    assert energy1 == pytest.approx(energy0, rel=1e-8)
    np.testing.assert_allclose(state.R_world_from_body.T @ state.R_world_from_body, np.eye(3), atol=1e-13)


def test_without_contact_the_body_falls_at_g():
    state = BodyState.standing(PANTHER)
    for _ in range(500):
        state = rk4_step(state, NO_FORCES, FEET, PANTHER, 1e-3)
    assert state.p_com_world[2] == pytest.approx(0.2 - 0.5 * 9.81 * 0.25, abs=1e-12)
    assert state.v_com_world[2] == pytest.approx(-9.81 * 0.5, abs=1e-12)


def test_external_force_at_a_body_point_adds_force_and_torque():
    state = BodyState.standing(PANTHER)
    wrench = ExternalWrench(force_world=np.array([0.0, 10.0, 0.0]), point_body=np.array([0.15, -0.05, 0.0]))
    p_ddot, omega_dot = srb_accelerations(state, NO_FORCES, FEET, PANTHER, wrench)
    np.testing.assert_allclose(p_ddot, [0.0, 10.0 / 5.5, -9.81])
    np.testing.assert_allclose(
        omega_dot, np.cross([0.15, -0.05, 0.0], [0.0, 10.0, 0.0]) / [0.026, 0.112, 0.075]
    )


def test_capture_point_footholds_lie_under_the_shoulders_at_rest_and_step_ahead_when_moving():
    rest = BodyState.standing(PANTHER)
    np.testing.assert_allclose(capture_point_footholds(rest, np.zeros(3), 0.3, PANTHER), FEET, atol=1e-15)
    moving = BodyState(rest.p_com_world, np.array([0.5, 0.0, 0.0]), np.eye(3), np.zeros(3))
    footholds = capture_point_footholds(moving, np.array([0.5, 0.0, 0.0]), 0.3, PANTHER)
    np.testing.assert_allclose(footholds[:, 0] - FEET[:, 0], 0.5 * 0.3 * 0.5)  # k T_st v_d
    fast = BodyState(rest.p_com_world, np.array([5.0, 0.0, 0.0]), np.eye(3), np.zeros(3))
    clipped = capture_point_footholds(fast, np.zeros(3), 0.3, PANTHER)
    np.testing.assert_allclose(clipped[:, 0] - FEET[:, 0], 0.15)


def test_rk4_step_agrees_with_the_accelerations_of_eq_4_including_an_external_wrench():
    state = BodyState(np.array([0.02, -0.01, 0.21]), np.array([0.3, 0.1, -0.2]),
                      so3.exp(np.array([0.2, -0.1, 0.4])), np.array([1.0, -2.0, 3.0]))  # fmt: skip
    forces = np.array([[1.0, 2.0, 12.0], [-1.0, 0.5, 14.0], [0.0, -1.0, 13.0], [2.0, 0.0, 11.0]])
    wrench = ExternalWrench(np.array([3.0, 10.0, -2.0]), np.array([0.15, -0.094, 0.02]))
    dt = 1e-6
    after = rk4_step(state, forces, FEET, PANTHER, dt, wrench)
    p_ddot, omega_dot = srb_accelerations(state, forces, FEET, PANTHER, wrench)
    np.testing.assert_allclose((after.v_com_world - state.v_com_world) / dt, p_ddot, rtol=1e-6)
    np.testing.assert_allclose((after.omega_body - state.omega_body) / dt, omega_dot, rtol=1e-4, atol=1e-4)
