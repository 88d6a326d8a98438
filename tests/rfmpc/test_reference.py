import numpy as np
import pytest

from rfmpc import so3
from rfmpc.errors import ConfigError
from rfmpc.reference import PlanarCommand, VelocityRampReference, pose_reference, weight_sharing_forces
from rfmpc.robot import GRAVITY_MPS2, PANTHER

WEIGHT = PANTHER.mass_kg * GRAVITY_MPS2


def test_weight_sharing_forces_split_the_weight_over_stance_legs_eq_46():
    contact = np.array([[1, 1, 1, 1], [1, 0, 0, 1], [0, 0, 0, 0], [0, 1, 0, 0]], dtype=bool)
    forces = weight_sharing_forces(contact, PANTHER.mass_kg)
    np.testing.assert_allclose(forces[0, :, 2], WEIGHT / 4)
    np.testing.assert_allclose(forces[1, :, 2], [WEIGHT / 2, 0, 0, WEIGHT / 2])
    np.testing.assert_array_equal(forces[2], 0.0)
    np.testing.assert_allclose(forces[3, 1, 2], WEIGHT)
    np.testing.assert_array_equal(forces[..., :2], 0.0)


def test_straight_ramp_matches_the_closed_form_of_the_authors_code():
    accel, target = 0.5, 0.5
    ramp = VelocityRampReference(PANTHER, PlanarCommand(vx=target), accel_mps2=accel)
    contact = np.ones((6, 4), dtype=bool)
    for t in (0.0, 0.4, 0.95, 1.0, 1.7, 3.0):
        reference = ramp.horizon(t, contact, 0.08)
        times = t + 0.08 * np.arange(7)
        v_expected = np.minimum(accel * times, target)
        p_expected = np.where(
            times < target / accel, 0.5 * accel * times**2, target * times - target**2 / (2 * accel)
        )
        np.testing.assert_allclose(reference.v_com_world[:, 0], v_expected, atol=1e-9)
        np.testing.assert_allclose(reference.p_com_world[:, 0], p_expected, atol=2e-6)
        np.testing.assert_allclose(reference.p_com_world[:, 2], PANTHER.nominal_height_m)
        np.testing.assert_allclose(
            reference.R_world_from_body, np.broadcast_to(np.eye(3), (7, 3, 3)), atol=1e-15
        )


def test_turning_ramp_integrates_heading_frame_velocity_along_the_yaw():
    ramp = VelocityRampReference(
        PANTHER, PlanarCommand(vx=0.3, yaw_rate=0.5), accel_mps2=10.0, yaw_accel_radps2=100.0
    )
    contact = np.ones((10, 4), dtype=bool)
    ramp.horizon(2.0, contact, 0.1)
    reference = ramp.horizon(4.0, contact, 0.1)
    # On the steady circle of radius v / yaw_rate the speed is v and yaw advances at the yaw rate.
    speed = np.linalg.norm(reference.v_com_world[:, :2], axis=1)
    np.testing.assert_allclose(speed, 0.3, atol=1e-9)
    yaw = np.unwrap([np.arctan2(r[1, 0], r[0, 0]) for r in reference.R_world_from_body])
    np.testing.assert_allclose(np.diff(yaw), 0.05, atol=1e-3)
    np.testing.assert_allclose(reference.omega_body[:, 2], 0.5)
    chord = np.linalg.norm(reference.p_com_world[-1, :2] - reference.p_com_world[0, :2])
    radius, angle = 0.3 / 0.5, 0.5 * 1.0
    assert chord == pytest.approx(2 * radius * np.sin(angle / 2), rel=1e-4)


def test_ramp_rejects_time_going_backwards_and_bad_accelerations():
    ramp = VelocityRampReference(PANTHER, PlanarCommand(vx=0.5))
    ramp.horizon(1.0, np.ones((3, 4), bool), 0.05)
    with pytest.raises(ConfigError, match="backwards"):
        ramp.horizon(0.5, np.ones((3, 4), bool), 0.05)
    with pytest.raises(ConfigError):
        VelocityRampReference(PANTHER, PlanarCommand(), accel_mps2=0.0)
    with pytest.raises(ConfigError):
        PlanarCommand(vx=np.nan)


def test_pose_reference_holds_a_pose_with_zero_velocity():
    rotation = so3.rot_y(0.4)
    reference = pose_reference([0.1, 0.0, 0.25], rotation, np.ones((5, 4), bool), PANTHER)
    assert reference.horizon == 5
    np.testing.assert_allclose(reference.R_world_from_body[3], rotation)
    np.testing.assert_array_equal(reference.v_com_world, 0.0)
    np.testing.assert_allclose(reference.forces_world.sum(axis=1)[:, 2], WEIGHT)


def test_straight_ramp_positions_are_exact():
    """Without turning the ramp integrates exactly: x = a t^2 / 2 until the command is reached, then
    linear (here 0.5 m/s^2 to 0.5 m/s: the kink at t = 1 s falls inside the horizon of the update
    at 0.9 s)."""
    ramp = VelocityRampReference(PANTHER, PlanarCommand(vx=0.5), accel_mps2=0.5)
    contact = np.ones((6, 4), dtype=bool)
    for t in (0.0, 0.33, 0.9, 1.7):
        reference = ramp.horizon(t, contact, 0.08)
        times = t + 0.08 * np.arange(7)
        expected = np.where(times < 1.0, 0.25 * times**2, 0.25 + 0.5 * (times - 1.0))
        np.testing.assert_allclose(reference.p_com_world[:, 0], expected, atol=1e-12)
        np.testing.assert_allclose(reference.v_com_world[:, 0], np.minimum(0.5 * times, 0.5), atol=1e-12)
