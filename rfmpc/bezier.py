"""Bézier polynomials in Bernstein form over the phase s in [0, 1].

A degree-M Bézier with coefficients c_0..c_M (scalar or d-dimensional) is

    B(s) = sum_k C(M, k) s^k (1 - s)^(M - k) c_k,        s in [0, 1].

It starts at c_0 and ends at c_M. Trajectories over a phase of length ``duration`` use
s = t / duration. :func:`bezier_integral_coeffs` is the operator ``bz_int`` of the authors' bounding
reference (paper Sec. III-F3; see docs/theory.md): it integrates with respect to the time t, not the
phase s.

Coefficient arrays have shape (M+1,) for scalar curves or (M+1, d) for d-dimensional curves; the first
axis always indexes the control points.
"""

from __future__ import annotations

from functools import lru_cache
from math import comb

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rfmpc.errors import ConfigError, ShapeError

FloatArray = NDArray[np.float64]


def _as_coeffs(coeffs: ArrayLike) -> FloatArray:
    """Validate a coefficient array: (M+1,) or (M+1, d), non-empty, finite."""
    arr = np.asarray(coeffs, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[0] == 0:
        raise ShapeError(f"Bézier coefficients must have shape (M+1,) or (M+1, d), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"Bézier coefficients must be finite, got {arr!r}")
    return arr


def _check_duration(duration_s: float) -> float:
    value = float(duration_s)
    if not np.isfinite(value) or value <= 0.0:
        raise ConfigError(f"duration_s must be positive and finite, got {duration_s!r}")
    return value


def bernstein_basis(degree: int, s: ArrayLike) -> FloatArray:
    """Bernstein basis of the given degree M at phases s.

    Args:
        degree: M >= 0.
        s: phase, scalar or any array shape S (values outside [0, 1] extrapolate the polynomial).

    Returns:
        Array of shape S + (M+1,) with entry k equal to C(M, k) s^k (1 - s)^(M - k).
    """
    if degree < 0:
        raise ConfigError(f"Bernstein degree must be non-negative, got {degree!r}")
    s_arr = np.asarray(s, dtype=float)[..., np.newaxis]
    k, binom = _binomials(degree)
    # np.power(0.0, 0) == 1.0, so the endpoints evaluate exactly.
    return binom * np.power(s_arr, k) * np.power(1.0 - s_arr, degree - k)


@lru_cache(maxsize=16)
def _binomials(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """(k = 0..M, C(M, k)) as arrays (cached: the swing servo asks every step)."""
    k = np.arange(degree + 1)
    binom = np.array([comb(degree, int(i)) for i in k], dtype=float)
    k.flags.writeable = binom.flags.writeable = False
    return k, binom


def bezier_eval(coeffs: ArrayLike, s: ArrayLike) -> FloatArray:
    """Evaluate a Bézier polynomial.

    Args:
        coeffs: (M+1,) or (M+1, d) control points.
        s: phase, scalar or array of shape S.

    Returns:
        Values of shape S (scalar curve) or S + (d,) (vector curve); a 0-d array for a scalar s and
        scalar curve. B(0) = coeffs[0] and B(1) = coeffs[-1] exactly.
    """
    c = _as_coeffs(coeffs)
    basis = bernstein_basis(c.shape[0] - 1, s)
    return np.tensordot(basis, c, axes=([-1], [0]))


def bezier_derivative_coeffs(coeffs: ArrayLike, duration_s: float = 1.0) -> FloatArray:
    """Coefficients of the derivative of a Bézier polynomial.

    The derivative of a degree-M Bézier is a degree-(M-1) Bézier with control points
    M (c_{k+1} - c_k) / duration. With the default ``duration_s = 1`` this is dB/ds; with the phase
    length T it is dB/dt for t = s T.

    Args:
        coeffs: (M+1,) or (M+1, d) control points.
        duration_s: length T of the phase [s], positive.

    Returns:
        (M,) or (M, d) control points; for a constant curve (M = 0) a single zero control point,
        shape (1,) or (1, d).
    """
    c = _as_coeffs(coeffs)
    duration = _check_duration(duration_s)
    degree = c.shape[0] - 1
    if degree == 0:
        return np.zeros_like(c)
    return degree * np.diff(c, axis=0) / duration


def bezier_integral_coeffs(coeffs: ArrayLike, duration_s: float, initial_value: ArrayLike) -> FloatArray:
    """Coefficients of the time integral of a Bézier polynomial (the authors' ``bz_int``).

    Returns the degree-(M+1) Bézier P with dP/dt = B(t / T) for t = s T in [0, T] and
    P(0) = initial_value:

        p_0 = initial_value,   p_{k+1} = p_k + T c_k / (M + 1),   k = 0..M.

    Args:
        coeffs: (M+1,) or (M+1, d) control points of the integrand B.
        duration_s: phase length T [s], positive.
        initial_value: P(0); scalar, or (d,) (broadcast) for a vector curve.

    Returns:
        (M+2,) or (M+2, d) control points of P. Its last entry is P(T) = initial_value + integral.
    """
    c = _as_coeffs(coeffs)
    duration = _check_duration(duration_s)
    try:
        p0 = np.broadcast_to(np.asarray(initial_value, dtype=float), c.shape[1:])
    except ValueError as exc:
        raise ShapeError(
            f"initial_value must broadcast to {c.shape[1:]}, got shape {np.shape(initial_value)}"
        ) from exc
    if not np.all(np.isfinite(p0)):
        raise ConfigError(f"initial_value must be finite, got {initial_value!r}")
    steps = np.cumsum(c, axis=0) * (duration / c.shape[0])
    return np.concatenate([p0[np.newaxis], p0 + steps], axis=0)
