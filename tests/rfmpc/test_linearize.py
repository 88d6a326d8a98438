"""The affine model of eq. 26 against finite differences of the nonlinear one-step map."""

import numpy as np
import pytest

from rfmpc import so3
from rfmpc.linearize import AffineModelWorkspace, discrete_affine
from rfmpc.robot import PANTHER

MASS = PANTHER.mass_kg
INERTIA = PANTHER.inertia_matrix
GRAVITY = np.array([0.0, 0.0, -9.81])


def one_step(x, du, R_op, u_op, p_feet, dt):
    """Forward-Euler step of eq. 4 in the chart R = R_op exp(hat(xi)), xi+ projected with N^+ (eq. 20)."""
    p, v, xi, omega = x[0:3], x[3:6], x[6:9], x[9:12]
    rotation = R_op @ so3.exp(xi)
    u = u_op + du.reshape(4, 3)
    torque = np.cross(p_feet - p, u).sum(axis=0)
    omega_dot = np.linalg.solve(INERTIA, rotation.T @ torque - np.cross(omega, INERTIA @ omega))
    rotation_next = rotation + dt * rotation @ so3.hat(omega)
    xi_next = so3.N_HAT_PINV @ so3.vec(R_op.T @ rotation_next - np.eye(3))
    return np.concatenate(
        [p + dt * v, v + dt * (u.sum(axis=0) / MASS + GRAVITY), xi_next, omega + dt * omega_dot]
    )


def central_jacobian(f, x0, step=1e-6):
    columns = []
    for j in range(x0.size):
        e = np.zeros_like(x0)
        e[j] = step
        columns.append((f(x0 + e) - f(x0 - e)) / (2 * step))
    return np.stack(columns, axis=1)


def random_operating_point(rng):
    R_op = so3.exp(rng.normal(size=3) * 1.5)
    omega_op = rng.normal(size=3)
    omega_op *= rng.uniform(2.0, 5.0) / np.linalg.norm(omega_op)  # several rad/s
    p_op = np.array([0.1, -0.05, 0.2]) + 0.05 * rng.normal(size=3)
    p_feet = PANTHER.nominal_feet_world() + 0.03 * rng.normal(size=(4, 3))
    u_op = np.abs(rng.normal(size=(4, 3))) * np.array([3.0, 3.0, 15.0])
    return R_op, omega_op, p_op, u_op, p_feet


@pytest.mark.parametrize("seed", range(8))
def test_affine_model_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    R_op, omega_op, p_op, u_op, p_feet = random_operating_point(rng)
    dt = 0.04
    A, B, d = discrete_affine(R_op, omega_op, p_op, u_op, p_feet, MASS, INERTIA, dt)
    x_op = np.concatenate([p_op, rng.normal(size=3), np.zeros(3), omega_op])

    fd_a = central_jacobian(lambda x: one_step(x, np.zeros(12), R_op, u_op, p_feet, dt), x_op)
    fd_b = central_jacobian(lambda du: one_step(x_op, du, R_op, u_op, p_feet, dt), np.zeros(12))
    np.testing.assert_allclose(B, fd_b, atol=1e-7)

    # The documented model difference (docs/theory.md, section 2.2): the omega-xi block carries the
    # extra -G hat(omega_op) of the paper's transported-variation linearization.
    spin = so3.hat(INERTIA @ omega_op) - so3.hat(omega_op) @ INERTIA
    expected = fd_a.copy()
    expected[9:12, 6:9] += -dt * np.linalg.solve(INERTIA, spin @ so3.hat(omega_op))
    np.testing.assert_allclose(A, expected, atol=1e-6)
    # and the paper's hat(tau_op) (world frame) would be wrong by far more than the tolerance
    tau_op = np.cross(p_feet - p_op, u_op).sum(axis=0)
    paper = dt * np.linalg.solve(INERTIA, so3.hat(tau_op) - spin @ so3.hat(omega_op))
    assert np.abs(paper - A[9:12, 6:9]).max() > 1e-3

    # Affine offset: the model reproduces the nonlinear step at the operating point itself.
    np.testing.assert_allclose(A @ x_op + d, one_step(x_op, np.zeros(12), R_op, u_op, p_feet, dt), atol=1e-12)


def test_kronecker_form_of_eq_21_equals_the_closed_form():
    rng = np.random.default_rng(10)
    eye3 = np.eye(3)
    for _ in range(20):
        R_op, omega_op, p_op, u_op, p_feet = random_operating_point(rng)
        dt = rng.uniform(0.005, 0.1)
        w_hat = so3.hat(omega_op)
        n_mat, n_pinv = so3.N_HAT, so3.N_HAT_PINV
        c_c = so3.vec(R_op @ w_hat) - np.kron(eye3, R_op) @ n_mat @ omega_op
        c_xixi = np.kron(eye3, R_op @ w_hat) @ n_mat - np.kron(eye3, R_op) @ n_mat @ w_hat
        c_xiw = np.kron(eye3, R_op) @ n_mat
        projector = dt * n_pinv @ np.kron(eye3, R_op.T)
        A, _, d = discrete_affine(R_op, omega_op, p_op, u_op, p_feet, MASS, INERTIA, dt)
        np.testing.assert_allclose(eye3 + projector @ c_xixi, A[6:9, 6:9], atol=1e-13)
        np.testing.assert_allclose(projector @ c_xiw, A[6:9, 9:12], atol=1e-13)
        np.testing.assert_allclose(projector @ c_c, d[6:9], atol=1e-13)
        np.testing.assert_allclose(A[6:9, 6:9], eye3 - 0.5 * dt * w_hat, atol=1e-15)


def test_workspace_reuse_gives_the_same_model_as_fresh_arrays():
    rng = np.random.default_rng(11)
    workspace = AffineModelWorkspace(MASS, INERTIA, 0.02)
    for _ in range(5):
        point = random_operating_point(rng)
        fresh = discrete_affine(*point, MASS, INERTIA, 0.02)
        reused = workspace.update(*point)
        for a, b in zip(fresh, reused):
            np.testing.assert_array_equal(a, b)


def test_principal_moments_are_accepted_and_bad_shapes_rejected():
    rng = np.random.default_rng(12)
    point = random_operating_point(rng)
    full = discrete_affine(*point, MASS, INERTIA, 0.02)
    moments = discrete_affine(*point, MASS, np.diag(INERTIA), 0.02)
    for a, b in zip(full, moments):
        np.testing.assert_array_equal(a, b)
    from rfmpc.errors import ShapeError

    R_op, omega_op, p_op, u_op, p_feet = point
    with pytest.raises(ShapeError, match="p_feet"):
        discrete_affine(R_op, omega_op, p_op, u_op, p_feet[:3], MASS, INERTIA, 0.02)
    with pytest.raises(ShapeError, match="omega_op"):
        discrete_affine(R_op, np.array([np.nan, 0, 0]), p_op, u_op, p_feet, MASS, INERTIA, 0.02)
    with pytest.raises(ShapeError, match="dt"):
        discrete_affine(R_op, omega_op, p_op, u_op, p_feet, MASS, INERTIA, 0.0)
