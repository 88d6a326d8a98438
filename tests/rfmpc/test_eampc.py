"""The Euler-angle baseline: its kinematics, and that it works where Euler angles are well defined."""

from dataclasses import replace

import numpy as np
import pytest

from rfmpc import so3
from rfmpc.config import SIM_POSE, ForceConstraint
from rfmpc.eampc import EAMPC
from rfmpc.errors import ConfigError
from rfmpc.euler import (
    euler_rate_matrix,
    euler_zyx_from_rotation,
    inverse_condition_number,
    rotation_from_euler_zyx,
    unwrap_toward,
)
from rfmpc.reference import pose_reference
from rfmpc.robot import GRAVITY_MPS2, PANTHER
from rfmpc.srb import BodyState, rk4_step

FEET = PANTHER.nominal_feet_world()


def test_euler_angles_round_trip_away_from_gimbal_lock():
    rng = np.random.default_rng(0)
    for _ in range(200):
        angles = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        np.testing.assert_allclose(
            euler_zyx_from_rotation(rotation_from_euler_zyx(angles)), angles, atol=1e-9
        )


def test_euler_rate_matrix_maps_angle_rates_to_world_angular_velocity():
    rng = np.random.default_rng(1)
    for _ in range(20):
        angles, rates = rng.uniform(-1.2, 1.2, 3), rng.normal(size=3)
        h = 1e-6
        r_dot = (
            rotation_from_euler_zyx(angles + h * rates) - rotation_from_euler_zyx(angles - h * rates)
        ) / (2 * h)
        omega_world = so3.vee(r_dot @ rotation_from_euler_zyx(angles).T)
        np.testing.assert_allclose(euler_rate_matrix(angles) @ rates, omega_world, atol=1e-8)


def test_singularity_measure_is_one_when_level_and_vanishes_at_gimbal_lock():
    assert inverse_condition_number(euler_rate_matrix(np.zeros(3))) == pytest.approx(1.0)
    assert inverse_condition_number(euler_rate_matrix(np.array([0.0, np.pi / 2, 0.3]))) < 1e-12
    values = [inverse_condition_number(euler_rate_matrix(np.array([0.0, p, 0.0]))) for p in (0.5, 1.0, 1.4)]
    assert values[0] > values[1] > values[2]


def test_unwrap_toward_picks_the_nearest_equivalent_angle():
    np.testing.assert_allclose(unwrap_toward(np.array([3.1]), np.array([-3.1])), [3.1 - 2 * np.pi])


def test_eampc_stands_and_tracks_a_moderate_pose():
    mpc = EAMPC(SIM_POSE)
    start = BodyState.standing(PANTHER)
    contact = np.ones((SIM_POSE.horizon, 4), bool)
    reference = pose_reference(start.p_com_world, np.eye(3), contact, PANTHER)
    first = mpc.update(start, FEET, reference)
    assert first.ok
    np.testing.assert_allclose(
        first.forces_world.sum(axis=0), [0, 0, PANTHER.mass_kg * GRAVITY_MPS2], atol=1e-3
    )

    target = so3.rot_z(0.2) @ so3.rot_y(0.3) @ so3.rot_x(0.1)
    reference = pose_reference(start.p_com_world, target, contact, PANTHER)
    state = start
    for _ in range(150):
        result = mpc.update(state, FEET, reference)
        assert result.ok
        for _ in range(10):
            state = rk4_step(state, result.forces_world, FEET, PANTHER, 0.001)
    assert np.linalg.norm(so3.log(target.T @ state.R_world_from_body)) < 0.01
    np.testing.assert_allclose(result.predicted_rotations()[-1], target, atol=0.02)


def test_eampc_full_rates_blow_up_near_the_singular_pose_while_yaw_only_does_not():
    config = replace(SIM_POSE, force_constraint=ForceConstraint.BOX)
    contact = np.ones((config.horizon, 4), bool)
    near_singular = so3.rot_y(np.pi / 2 - 1e-3)
    state = BodyState(np.array([0.0, 0.0, 0.2]), np.zeros(3), near_singular, np.zeros(3))
    full, yaw_only = EAMPC(config), EAMPC(config, euler_rates="yaw_only")
    reference = pose_reference([0.0, 0.0, 0.2], near_singular, contact, PANTHER)
    for controller in (full, yaw_only):
        controller.update(state, FEET, reference)
    assert np.abs(full._A[6:9, 9:12]).max() > 100 * config.dt_pred_s
    assert np.abs(yaw_only._A[6:9, 9:12]).max() <= config.dt_pred_s + 1e-12


def test_eampc_rejects_an_unknown_rate_model():
    with pytest.raises(ConfigError, match="euler_rates"):
        EAMPC(SIM_POSE, euler_rates="quaternion")
