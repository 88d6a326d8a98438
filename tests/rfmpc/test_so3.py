import numpy as np
import pytest

from rfmpc import so3


def random_rotation_vectors(rng: np.random.Generator, count: int) -> np.ndarray:
    axes = rng.normal(size=(count, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [
            rng.uniform(0.0, np.pi, count // 3),
            10.0 ** rng.uniform(-12, -2, count // 3),  # near the identity
            np.pi - 10.0 ** rng.uniform(-12, -2, count - 2 * (count // 3)),  # near pi
        ]
    )
    return axes * angles[:, None]


def test_hat_is_cross_product_and_vee_inverts_it():
    rng = np.random.default_rng(0)
    for _ in range(100):
        v, w = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(so3.hat(v) @ w, np.cross(v, w), atol=1e-14)
        np.testing.assert_allclose(so3.hat(v).T, -so3.hat(v))
        np.testing.assert_array_equal(so3.vee(so3.hat(v)), v)


def test_exp_gives_rotations_and_log_inverts_it_everywhere():
    rng = np.random.default_rng(1)
    for v in random_rotation_vectors(rng, 3000):
        rotation = so3.exp(v)
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-13)
        assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-13)
        np.testing.assert_allclose(so3.log(rotation), v, atol=1e-9)


def test_log_at_exactly_pi_returns_an_angle_pi_rotation_with_the_right_axis():
    for axis in (
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.6, 0.8]),
        np.array([1.0, 1.0, 1.0]) / np.sqrt(3),
    ):
        rotation = 2.0 * np.outer(axis, axis) - np.eye(3)  # rotation by pi about axis
        v = so3.log(rotation)
        assert np.linalg.norm(v) == pytest.approx(np.pi, abs=1e-12)
        assert abs(abs(v @ axis) - np.pi) < 1e-9
        np.testing.assert_allclose(so3.exp(v), rotation, atol=1e-12)


def test_exp_matches_scipy_matrix_exponential():
    from scipy.linalg import expm

    rng = np.random.default_rng(2)
    for v in rng.normal(size=(50, 3)) * 2.0:
        np.testing.assert_allclose(so3.exp(v), expm(so3.hat(v)), atol=1e-12)


def test_n_matrix_vectorises_hat_column_major_and_its_pseudo_inverse():
    rng = np.random.default_rng(3)
    for v in rng.normal(size=(50, 3)):
        np.testing.assert_array_equal(so3.N_HAT @ v, so3.hat(v).flatten(order="F"))
        np.testing.assert_array_equal(so3.vec(so3.hat(v)), so3.N_HAT @ v)
    np.testing.assert_allclose(so3.N_HAT_PINV, np.linalg.pinv(so3.N_HAT), atol=1e-15)
    np.testing.assert_allclose(so3.N_HAT_PINV @ so3.N_HAT, np.eye(3), atol=1e-15)
    m = rng.normal(size=(3, 3))
    np.testing.assert_allclose(so3.N_HAT_PINV @ so3.vec(m), so3.vee(0.5 * (m - m.T)), atol=1e-15)


def test_project_to_so3_returns_the_nearest_rotation():
    rng = np.random.default_rng(4)
    rotation = so3.exp(rng.normal(size=3))
    perturbed = rotation + 1e-3 * rng.normal(size=(3, 3))
    projected = so3.project_to_so3(perturbed)
    np.testing.assert_allclose(projected.T @ projected, np.eye(3), atol=1e-13)
    assert np.linalg.norm(projected - rotation) < 3e-3


def test_elementary_rotations_match_exp():
    for angle in (-2.0, 0.3, 1.5):
        np.testing.assert_allclose(so3.rot_x(angle), so3.exp(np.array([angle, 0.0, 0.0])), atol=1e-14)
        np.testing.assert_allclose(so3.rot_y(angle), so3.exp(np.array([0.0, angle, 0.0])), atol=1e-14)
        np.testing.assert_allclose(so3.rot_z(angle), so3.exp(np.array([0.0, 0.0, angle])), atol=1e-14)


def test_cross_equals_numpy_cross_and_hat():
    rng = np.random.default_rng(11)
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(so3.cross(a, b), np.cross(a, b), atol=1e-15)
        np.testing.assert_allclose(so3.cross(a, b), so3.hat(a) @ b, atol=1e-15)


def test_cross_broadcasts_over_rows_like_numpy():
    rng = np.random.default_rng(12)
    rows, vector = rng.normal(size=(5, 3)), rng.normal(size=3)
    np.testing.assert_allclose(so3.cross(rows, vector), np.cross(rows, vector), atol=1e-15)
    np.testing.assert_allclose(so3.cross(vector, rows), np.cross(vector, rows), atol=1e-15)
    np.testing.assert_allclose(so3.cross(rows, rows[::-1]), np.cross(rows, rows[::-1]), atol=1e-15)
