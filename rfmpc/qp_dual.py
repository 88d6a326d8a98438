"""A compiled dual active-set QP solver (Goldfarb-Idnani) for the condensed MPC problem.

Solves min 1/2 x^T H x + g^T x  s.t.  l <= C x <= u for a symmetric positive definite H, the method
of D. Goldfarb and A. Idnani (Math. Programming 27, 1983) that quadprog also implements: start at
the unconstrained minimum, add the most violated constraint, and keep the active set's
multipliers non-negative by dropping constraints on the way, with the factorisation
J = L^-T Q (H = L L^T, L^-1 N_A = Q [R; 0]) updated by a Householder reflection when a constraint
is added and by Givens rotations when one is dropped. Each step costs O(n^2), the start one
Cholesky factorisation and one triangular inverse, O(n^3 / 2) together.

Compiled with numba as one call, it avoids the per-call costs of a general-purpose solver's
Python interface, and it exploits what the MPC's QPs look like: most ticks end with a handful of
active friction or normal-force constraints out of several dozen. It is exact (an active-set method
ends at the optimum of its final active set) and deterministic (the same data give the same bits).
"""

from __future__ import annotations

import math

import numpy as np

from rfmpc.jit import njit

SOLVED, INFEASIBLE, MAX_ITER, NOT_CONVEX, ILL_CONDITIONED = 0, 1, 2, 3, 4
"""Status codes of :func:`solve_dual_active_set`."""

CONDITION_LIMIT = 1e12
"""Largest accepted estimate of cond_1(H); above it the QP is refused as :data:`ILL_CONDITIONED`
(its solution would carry about ``cond * 1e-16`` relative error, a force error of 1e-4 or more)."""

_NO_BOUND = 1e20  # |bound| at or above this is absent (rfmpc.qp.INFINITE_BOUND)
_VIOLATION_TOL = 1e-10  # a constraint counts as violated below -tol (1 + |bound|)
_ZERO_STEP = 1e-14  # a primal direction with z^T n at or below this (relative) is zero


@njit(reassociate=True)
def _cholesky_inverse(H: np.ndarray) -> tuple[np.ndarray, bool]:
    """L^-1 for H = L L^T (lower triangular (n, n)); False when H is not positive definite.

    L^-1 is J^T for the method's J = L^-T: its rows are J's columns, the vectors the Givens
    rotations act on.
    """
    n = H.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        total = H[j, j]
        for k in range(j):
            total -= L[j, k] * L[j, k]
        if not total > 0.0:
            return L, False
        diagonal = math.sqrt(total)
        L[j, j] = diagonal
        for i in range(j + 1, n):
            total = H[i, j]
            for k in range(j):
                total -= L[i, k] * L[j, k]
            L[i, j] = total / diagonal
    # Forward substitution L M = I row by row (axpy on contiguous row prefixes): M lower triangular.
    M = np.zeros((n, n))
    for i in range(n):
        M[i, i] = 1.0
        for k in range(i):
            factor = L[i, k]
            for col in range(k + 1):
                M[i, col] -= factor * M[k, col]
        inverse_diagonal = 1.0 / L[i, i]
        for col in range(i + 1):
            M[i, col] *= inverse_diagonal
    return M, True


@njit(reassociate=True)
def _apply_inverse(M: np.ndarray, v: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """out = H^-1 v = M^T (M v) for M = L^-1 lower triangular (n, n); ``w`` an (n,) workspace."""
    n = M.shape[0]
    for i in range(n):
        total = 0.0
        for k in range(i + 1):
            total += M[i, k] * v[k]
        w[i] = total
    out[:] = 0.0
    for i in range(n):
        factor = w[i]
        for k in range(i + 1):
            out[k] += M[i, k] * factor


@njit(reassociate=True)
def _condition_one_norm(H: np.ndarray, M: np.ndarray) -> float:
    """An estimate of cond_1(H) = ||H||_1 ||H^-1||_1 from M = L^-1 (H = L L^T), in O(n^2).

    ||H^-1||_1 by Hager's method (W. W. Hager, SIAM J. Sci. Stat. Comput. 5, 1984) with Higham's
    alternating-sign safeguard (as LAPACK's condition estimators use it): a lower bound that is
    exact or within a small factor in practice, so a result above :data:`CONDITION_LIMIT` means H
    is at least that ill-conditioned.
    """
    n = H.shape[0]
    if n == 0:  # no variables (every leg in swing): nothing to condition
        return 1.0
    h_norm = 0.0
    for j in range(n):
        column = 0.0
        for i in range(n):
            column += abs(H[i, j])
        h_norm = max(h_norm, column)
    x = np.full(n, 1.0 / n)
    y, z, w = np.empty(n), np.empty(n), np.empty(n)
    estimate = 0.0
    last = -1
    for _ in range(5):
        _apply_inverse(M, x, w, y)
        estimate = 0.0
        for i in range(n):
            estimate += abs(y[i])
        for i in range(n):
            x[i] = 1.0 if y[i] >= 0.0 else -1.0
        _apply_inverse(M, x, w, z)  # H^-1 symmetric: its own transpose
        j = 0
        for i in range(n):
            if abs(z[i]) > abs(z[j]):
                j = i
        if j == last:
            break
        x[:] = 0.0
        x[j] = 1.0
        last = j
    for i in range(n):  # Higham's safeguard: a vector of alternating signs and growing size
        x[i] = (-1.0) ** i * (1.0 + i / max(n - 1, 1))
    _apply_inverse(M, x, w, y)
    alternating = 0.0
    for i in range(n):
        alternating += abs(y[i])
    estimate = max(estimate, 2.0 * alternating / (3.0 * n))
    return h_norm * estimate


@njit(reassociate=True)
def condition_estimate(H: np.ndarray) -> float:
    """The estimate of cond_1(H) that :func:`hessian_check` compares with :data:`CONDITION_LIMIT`
    (a lower bound, usually within a factor of 2); inf when H (n, n) is not positive definite."""
    M, positive_definite = _cholesky_inverse(H)
    return _condition_one_norm(H, M) if positive_definite else np.inf


@njit(reassociate=True)
def hessian_check(H: np.ndarray) -> int:
    """:data:`SOLVED` when H (n, n) is positive definite with cond_1(H) at most
    :data:`CONDITION_LIMIT` (estimated), else :data:`NOT_CONVEX` or :data:`ILL_CONDITIONED`: the
    check :func:`solve_dual_active_set` makes before it solves, for any other solver's QP."""
    if H.shape[0] == 0:
        return SOLVED
    M, positive_definite = _cholesky_inverse(H)
    if not positive_definite:
        return NOT_CONVEX
    if not _condition_one_norm(H, M) <= CONDITION_LIMIT:
        return ILL_CONDITIONED
    return SOLVED


@njit(reassociate=True)
def _rotate_rows(Jt: np.ndarray, a: int, b: int, c: float, s: float) -> None:
    """Columns a, b of J = Jt^T: Jt[a], Jt[b] <- c Jt[a] + s Jt[b], -s Jt[a] + c Jt[b]."""
    for i in range(Jt.shape[1]):
        left, right = Jt[a, i], Jt[b, i]
        Jt[a, i] = c * left + s * right
        Jt[b, i] = -s * left + c * right


@njit(reassociate=True)
def _reflect_onto_first(Jt: np.ndarray, d: np.ndarray, q: int, w: np.ndarray) -> None:
    """Householder reflection of J's columns q.. (rows of Jt) that maps d[q:] onto d[q] e_q.

    d = J^T n becomes (d[:q], ||d[q:]||, 0, ...): the sign is chosen so that R's new diagonal is
    positive. ``w`` is an (n,) workspace. d[q:] must not be zero.
    """
    n = d.shape[0]
    norm = 0.0
    for j in range(q, n):
        norm += d[j] * d[j]
    norm = math.sqrt(norm)
    alpha = -norm if d[q] >= 0.0 else norm  # H d2 = alpha e_q, with no cancellation in v_q
    v_q = d[q] - alpha
    beta = 1.0 / (alpha * (alpha - d[q]))  # 2 / (v^T v)
    # Jt2 <- (I - beta v v^T) Jt2: w = v^T Jt2, then Jt[j] -= beta v_j w (rows with v_j != 0 only).
    for k in range(n):
        w[k] = v_q * Jt[q, k]
    for j in range(q + 1, n):
        vj = d[j]
        if vj != 0.0:
            for k in range(n):
                w[k] += vj * Jt[j, k]
    scale = beta * v_q
    for k in range(n):
        Jt[q, k] -= scale * w[k]
    for j in range(q + 1, n):
        vj = d[j]
        if vj != 0.0:
            scale = beta * vj
            for k in range(n):
                Jt[j, k] -= scale * w[k]
            d[j] = 0.0
    if alpha < 0.0:  # flip J's column q so that R[q, q] = ||d[q:]|| > 0
        for k in range(n):
            Jt[q, k] = -Jt[q, k]
    d[q] = norm


@njit(reassociate=True)
def solve_dual_active_set(
    H: np.ndarray, g: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray, max_iter: int
) -> tuple[np.ndarray, int, int]:
    """Minimise 1/2 x^T H x + g^T x subject to lower <= C x <= upper.

    Args:
        H: (n, n) symmetric positive definite; g: (n,).
        C: (m, n); lower, upper: (m,), with |bound| >= 1e20 meaning no bound on that side.
        max_iter: cap on active-set steps (adding or dropping one constraint each).

    Returns:
        x (n,), status (:data:`SOLVED`, :data:`INFEASIBLE`, :data:`MAX_ITER`, :data:`NOT_CONVEX` or
        :data:`ILL_CONDITIONED`, the last two found before any step; x is meaningful only when
        solved) and the number of active-set steps.
    """
    n, m = H.shape[0], C.shape[0]
    # C's nonzeros by row (the MPC's rows touch one leg-step's three forces).
    row_start = np.zeros(m + 1, dtype=np.int64)
    columns = np.empty(m * n, dtype=np.int64)
    values = np.empty(m * n)
    count = 0
    for i in range(m):
        for k in range(n):
            if C[i, k] != 0.0:
                columns[count], values[count] = k, C[i, k]
                count += 1
        row_start[i + 1] = count
    return solve_sparse_rows(H, g, row_start, columns, values, lower, upper, max_iter)


@njit(reassociate=True)
def solve_sparse_rows(
    H: np.ndarray,
    g: np.ndarray,
    row_start: np.ndarray,
    columns: np.ndarray,
    values: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iter: int,
) -> tuple[np.ndarray, int, int]:
    """:func:`solve_dual_active_set` with C given by rows: row i's nonzeros are
    ``values[row_start[i]:row_start[i + 1]]`` in ``columns[...]`` (compressed sparse rows, (m + 1,),
    (nnz,), (nnz,))."""
    n, m = H.shape[0], lower.shape[0]
    x = np.zeros(n)
    for i in range(m):
        if lower[i] > upper[i]:
            return x, INFEASIBLE, 0
    # One-sided rows sign * C[row] x >= bound.
    rows = np.empty(2 * m, dtype=np.int64)
    signs = np.empty(2 * m)
    bounds = np.empty(2 * m)
    n_constraints = 0
    for i in range(m):
        if upper[i] < _NO_BOUND:
            rows[n_constraints], signs[n_constraints], bounds[n_constraints] = i, -1.0, -upper[i]
            n_constraints += 1
        if lower[i] > -_NO_BOUND:
            rows[n_constraints], signs[n_constraints], bounds[n_constraints] = i, 1.0, lower[i]
            n_constraints += 1
    Jt, positive_definite = _cholesky_inverse(H)  # J^T: J's columns as contiguous rows
    if not positive_definite:
        return x, NOT_CONVEX, 0
    if not _condition_one_norm(H, Jt) <= CONDITION_LIMIT:
        return x, ILL_CONDITIONED, 0
    # Unconstrained minimum x = -J J^T g.
    jt_g = np.zeros(n)
    for j in range(n):
        total = 0.0
        for k in range(j + 1):  # J^T lower triangular
            total += Jt[j, k] * g[k]
        jt_g[j] = total
    for j in range(n):
        factor = jt_g[j]
        for i in range(j + 1):
            x[i] -= Jt[j, i] * factor
    R = np.zeros((n, n))
    active = np.empty(n, dtype=np.int64)
    is_active = np.zeros(n_constraints, dtype=np.bool_)
    multipliers = np.zeros(n + 1)
    normal = np.empty(n)
    d = np.empty(n)
    z = np.empty(n)
    r = np.empty(n)
    w = np.empty(n)
    q = 0
    steps = 0
    while True:
        # Most violated inactive constraint.
        worst, p = 0.0, -1
        for c in range(n_constraints):
            if is_active[c]:
                continue
            row = rows[c]
            total = 0.0
            for e in range(row_start[row], row_start[row + 1]):
                total += values[e] * x[columns[e]]
            slack = signs[c] * total - bounds[c]
            if slack < -_VIOLATION_TOL * (1.0 + abs(bounds[c])) and slack < worst:
                worst, p = slack, c
        if p < 0:
            return x, SOLVED, steps
        normal[:] = 0.0
        for e in range(row_start[rows[p]], row_start[rows[p] + 1]):
            normal[columns[e]] = signs[p] * values[e]
        multipliers[q] = 0.0
        while True:  # step toward satisfying constraint p
            steps += 1
            if steps > max_iter:
                return x, MAX_ITER, steps
            normal_norm = 0.0
            for k in range(n):
                normal_norm += normal[k] * normal[k]
            for j in range(n):  # d = J^T n over the row's nonzeros
                total = 0.0
                for e in range(row_start[rows[p]], row_start[rows[p] + 1]):
                    total += Jt[j, columns[e]] * normal[columns[e]]
                d[j] = total
            z[:] = 0.0
            for j in range(q, n):  # z = J2 d2, the primal direction
                dj = d[j]
                if dj != 0.0:
                    for k in range(n):
                        z[k] += dj * Jt[j, k]
            for i in range(q - 1, -1, -1):  # r = R^-1 d[:q]
                total = d[i]
                for k in range(i + 1, q):
                    total -= R[i, k] * r[k]
                r[i] = total / R[i, i]
            partial, drop = np.inf, -1
            for i in range(q):
                if r[i] > 0.0:
                    ratio = multipliers[i] / r[i]
                    if ratio < partial:
                        partial, drop = ratio, i
            z_normal = 0.0
            slack = -bounds[p]
            for k in range(n):
                z_normal += z[k] * normal[k]
                slack += normal[k] * x[k]
            full = np.inf
            if z_normal > _ZERO_STEP * normal_norm:
                full = -slack / z_normal
            if partial == np.inf and full == np.inf:
                return x, INFEASIBLE, steps
            step = min(partial, full)
            if full < np.inf:
                for k in range(n):
                    x[k] += step * z[k]
            for i in range(q):
                multipliers[i] -= step * r[i]
            multipliers[q] += step
            if full <= partial:  # add p: reflect d[q:] onto d[q], then R's new column is d[:q+1]
                _reflect_onto_first(Jt, d, q, w)
                for i in range(q + 1):
                    R[i, q] = d[i]
                active[q] = p
                is_active[p] = True
                q += 1
                break
            # Drop constraint `drop`: remove its column of R and multiplier, restore R's triangle.
            is_active[active[drop]] = False
            for i in range(drop, q):
                active[i] = active[i + 1] if i + 1 < q else active[i]
                multipliers[i] = multipliers[i + 1]
                for k in range(q):
                    R[k, i] = R[k, i + 1] if i + 1 < q else 0.0
            q -= 1
            for j in range(drop, q):
                h = math.hypot(R[j, j], R[j + 1, j])
                c, s = R[j, j] / h, R[j + 1, j] / h
                for col in range(j, q):
                    top, bottom = R[j, col], R[j + 1, col]
                    R[j, col] = c * top + s * bottom
                    R[j + 1, col] = -s * top + c * bottom
                R[j + 1, j] = 0.0
                _rotate_rows(Jt, j, j + 1, c, s)
            for k in range(q + 1):
                R[q, k] = 0.0
