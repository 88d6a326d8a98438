"""Tests of rfmpc.bezier: Bernstein-form evaluation, derivative and time integral (``bz_int``)."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

from rfmpc.bezier import bernstein_basis, bezier_derivative_coeffs, bezier_eval, bezier_integral_coeffs
from rfmpc.errors import ConfigError, ShapeError


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20210521)


def test_basis_is_partition_of_unity_and_matches_definition(rng: np.random.Generator) -> None:
    s = rng.uniform(0.0, 1.0, size=(4, 5))
    basis = bernstein_basis(6, s)
    assert basis.shape == (4, 5, 7)
    np.testing.assert_allclose(basis.sum(axis=-1), 1.0, atol=1e-14)
    k = 2
    np.testing.assert_allclose(basis[..., k], comb(6, k) * s**k * (1 - s) ** (6 - k), rtol=1e-13)


@pytest.mark.parametrize("degree", [0, 1, 3, 5, 7])
def test_eval_endpoints_equal_end_coefficients(rng: np.random.Generator, degree: int) -> None:
    c = rng.normal(size=degree + 1)
    assert bezier_eval(c, 0.0) == c[0]
    assert bezier_eval(c, 1.0) == c[-1]
    cv = rng.normal(size=(degree + 1, 3))
    np.testing.assert_array_equal(bezier_eval(cv, 0.0), cv[0])
    np.testing.assert_array_equal(bezier_eval(cv, 1.0), cv[-1])


def test_eval_shapes_and_vectorisation(rng: np.random.Generator) -> None:
    c = rng.normal(size=6)
    cv = rng.normal(size=(6, 2))
    s = rng.uniform(size=(3, 4))
    assert bezier_eval(c, 0.3).shape == ()
    assert bezier_eval(c, s).shape == (3, 4)
    assert bezier_eval(cv, s).shape == (3, 4, 2)
    looped = np.array([[bezier_eval(c, float(x)) for x in row] for row in s])
    np.testing.assert_allclose(bezier_eval(c, s), looped, rtol=1e-14)
    np.testing.assert_allclose(bezier_eval(cv, s)[..., 1], bezier_eval(cv[:, 1], s), rtol=1e-14)


def test_constant_and_linear_curves() -> None:
    np.testing.assert_allclose(bezier_eval([2.0, 2.0, 2.0, 2.0], np.linspace(0, 1, 7)), 2.0, rtol=1e-14)
    s = np.linspace(0, 1, 7)
    np.testing.assert_allclose(bezier_eval(np.linspace(1.0, 3.0, 5), s), 1.0 + 2.0 * s, rtol=1e-14)


@pytest.mark.parametrize("duration", [1.0, 0.1, 2.5])
def test_derivative_against_finite_differences(rng: np.random.Generator, duration: float) -> None:
    c = rng.normal(size=(6, 2))
    dc = bezier_derivative_coeffs(c, duration)
    assert dc.shape == (5, 2)
    s = np.linspace(0.05, 0.95, 19)
    h = 1e-6
    fd = (bezier_eval(c, s + h) - bezier_eval(c, s - h)) / (2 * h) / duration
    np.testing.assert_allclose(bezier_eval(dc, s), fd, rtol=1e-6, atol=1e-6)


def test_derivative_of_constant_is_zero() -> None:
    np.testing.assert_array_equal(bezier_derivative_coeffs([3.0]), [0.0])


@pytest.mark.parametrize("duration", [1.0, 0.1, 0.37])
def test_integral_against_quadrature(rng: np.random.Generator, duration: float) -> None:
    c = rng.normal(size=6)
    p0 = 0.7
    ic = bezier_integral_coeffs(c, duration, p0)
    assert ic.shape == (7,)
    assert ic[0] == p0
    # Composite Simpson in t over [0, s T] for several s.
    for s_end in (0.25, 0.6, 1.0):
        t = np.linspace(0.0, s_end * duration, 2001)
        f = bezier_eval(c, t / duration)
        h = t[1] - t[0]
        simpson = h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())
        assert bezier_eval(ic, s_end) == pytest.approx(p0 + simpson, rel=1e-10, abs=1e-12)


def test_integral_derivative_recovers_original(rng: np.random.Generator) -> None:
    c = rng.normal(size=(5, 3))
    duration = 0.23
    ic = bezier_integral_coeffs(c, duration, np.array([1.0, -2.0, 0.5]))
    assert ic.shape == (6, 3)
    np.testing.assert_allclose(ic[0], [1.0, -2.0, 0.5])
    np.testing.assert_allclose(bezier_derivative_coeffs(ic, duration), c, rtol=1e-13, atol=1e-13)
    # And d/dt of the integral at sample points equals the integrand (finite differences).
    s = np.linspace(0.1, 0.9, 9)
    h = 1e-6
    fd = (bezier_eval(ic, s + h) - bezier_eval(ic, s - h)) / (2 * h * duration)
    np.testing.assert_allclose(fd, bezier_eval(c, s), rtol=1e-6, atol=1e-6)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ShapeError):
        bezier_eval([], 0.5)
    with pytest.raises(ShapeError):
        bezier_eval(np.zeros((2, 2, 2)), 0.5)
    with pytest.raises(ShapeError):
        bezier_eval([0.0, np.nan], 0.5)
    with pytest.raises(ConfigError, match="-1"):
        bezier_integral_coeffs([1.0, 2.0], -1.0, 0.0)
    with pytest.raises(ConfigError, match=r"0\.0"):
        bezier_derivative_coeffs([1.0, 2.0], 0.0)
    with pytest.raises(ShapeError):
        bezier_integral_coeffs(np.zeros((3, 2)), 1.0, np.zeros(3))
