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
