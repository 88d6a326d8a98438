import numpy as np
import pytest

from rfmpc.errors import ShapeError
from rfmpc.leg import SIDE, foot_jacobian, foot_position_leg, inverse_kinematics
from rfmpc.robot import PANTHER


def random_configurations(rng, count):
    for _ in range(count):
        q = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-1.2, 1.2), rng.uniform(-2.5, -0.2)])
        yield int(rng.integers(4)), q


def test_jacobian_matches_central_differences():
    rng = np.random.default_rng(0)
    for leg, q in random_configurations(rng, 200):

        def fk(x, leg=leg):
            return foot_position_leg(leg, x, PANTHER)

        numeric = np.stack([(fk(q + 1e-6 * e) - fk(q - 1e-6 * e)) / 2e-6 for e in np.eye(3)], axis=1)
        np.testing.assert_allclose(foot_jacobian(leg, q, PANTHER), numeric, atol=1e-8)


def test_inverse_kinematics_round_trips_for_feet_below_the_hip():
    rng = np.random.default_rng(1)
    checked = 0
    for leg, q in random_configurations(rng, 2000):
        p = foot_position_leg(leg, q, PANTHER)
        in_plane_height = -PANTHER.thigh_length_m * np.cos(q[1]) - PANTHER.shank_length_m * np.cos(
            q[1] + q[2]
        )
        if in_plane_height > -0.02:
            continue  # the foot above the hip is outside the branch the IK serves
        np.testing.assert_allclose(inverse_kinematics(leg, p, PANTHER), q, atol=1e-9)
        checked += 1
    assert checked > 1000


def test_nominal_stance_is_a_symmetric_bent_leg_and_unreachable_targets_stay_finite():
    for leg in range(4):
        q = inverse_kinematics(leg, np.array([0.0, SIDE[leg] * PANTHER.abad_offset_m, -0.2]), PANTHER)
        assert q[0] == pytest.approx(0.0, abs=1e-12)
        assert q[2] == pytest.approx(-2.0 * q[1])
        far = inverse_kinematics(leg, np.array([0.0, 0.0, -1.0]), PANTHER)
        assert np.isfinite(far).all()
    with pytest.raises(ShapeError):
        inverse_kinematics(0, np.array([0.0, np.nan, -0.2]), PANTHER)


def test_vectorised_kinematics_equal_the_per_leg_functions():
    from rfmpc.leg import feet_jacobian, feet_position_body, foot_jacobian, foot_position_body

    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, 12)
        positions, jacobians = feet_position_body(q, PANTHER), feet_jacobian(q, PANTHER)
        for leg in range(4):
            np.testing.assert_allclose(
                positions[leg], foot_position_body(leg, q[3 * leg : 3 * leg + 3], PANTHER), atol=1e-15
            )
            np.testing.assert_allclose(
                jacobians[leg], foot_jacobian(leg, q[3 * leg : 3 * leg + 3], PANTHER), atol=1e-15
            )


def test_float_kinematics_equal_the_array_functions():
    from rfmpc.leg import foot_kinematics, leg_geometry

    rng = np.random.default_rng(6)
    for leg, q in random_configurations(rng, 100):
        y0, hip = leg_geometry(PANTHER)[leg]
        trig, foot, jacobian = foot_kinematics(y0, PANTHER.thigh_length_m, PANTHER.shank_length_m, *q)
        np.testing.assert_allclose(
            np.array(hip) + foot,
            PANTHER.hip_positions_body[leg] + foot_position_leg(leg, q, PANTHER),
            atol=1e-15,
        )
        np.testing.assert_allclose(np.reshape(jacobian, (3, 3)), foot_jacobian(leg, q, PANTHER), atol=1e-15)
        np.testing.assert_allclose(trig, np.stack([np.cos(q), np.sin(q)], axis=1).reshape(-1), atol=1e-15)


def test_feet_world_puts_the_body_frame_feet_in_the_world_and_drops_the_foot_radius():
    from rfmpc import so3
    from rfmpc.leg import feet_position_body, feet_world

    rng = np.random.default_rng(7)
    for _ in range(20):
        q, rotation, p_com = rng.uniform(-1.5, 1.5, 12), so3.exp(rng.normal(size=3)), rng.normal(size=3)
        expected = p_com + feet_position_body(q, PANTHER) @ rotation.T - [0.0, 0.0, PANTHER.foot_radius_m]
        np.testing.assert_allclose(feet_world(p_com, rotation, q, PANTHER), expected, atol=1e-15)
