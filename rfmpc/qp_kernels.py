"""Compiled RF-MPC update about the operating point: eq. 26's model and the condensed QP in one call.

:func:`operating_point_qp` does in one numba call what :class:`rfmpc.linearize.AffineModelWorkspace`,
the orientation targets of eq. 32 and :meth:`rfmpc.qp.CondensedQPBuilder.build` do in numpy for
scheme 2 (one LTI model over the horizon). Those stay the oracle (tests compare the two).

Condensing exploits the block-Toeplitz structure of the LTI prediction matrix instead of forming
S^T Q S densely. With P_m = A^m B and the stage weights Q_k of x_{k+1} (k = 0..N-1),

    H_st = sum_{k >= max(s, t)} P_{k-s}^T Q_k P_{k-t} = P_{t-s}^T W_t B      (s <= t),
    W_{N-1} = Q_{N-1},   W_t = Q_t + A^T W_{t+1} A,

and the gradient's state part is B^T lambda_s with lambda_{N-1} = Q_{N-1} e_{N-1},
lambda_s = Q_s e_s + A^T lambda_{s+1}, e_k the free response minus the target. The cost is O(N)
12 x 12 products plus one 12-long dot product per Hessian entry, rather than a (12N)^2 n product.
"""

from __future__ import annotations

import math

import numpy as np
from numba import literal_unroll

from rfmpc import qp_dual
from rfmpc.jit import njit
from rfmpc.qp import ZERO_FORCE_N
from rfmpc.so3 import AXIS_FROM_SKEW_MIN_SIN, SMALL_ANGLE_RAD


@njit(reassociate=True)
def all_finite(*arrays) -> bool:
    """True when every entry of every array is finite."""
    for array in literal_unroll(arrays):  # arrays of different dimensions
        for value in array.flat:
            if not math.isfinite(value):
                return False
    return True


@njit(reassociate=True)
def rotation_log(r: np.ndarray, out: np.ndarray) -> None:
    """(3, 3) rotation -> (3,) rotation vector into ``out``; the same branches as :func:`rfmpc.so3.log`."""
    cos_angle = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    sx, sy, sz = r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]
    sin_angle = 0.5 * math.sqrt(sx * sx + sy * sy + sz * sz)
    angle = math.atan2(sin_angle, cos_angle)
    if angle < SMALL_ANGLE_RAD:
        out[0], out[1], out[2] = 0.5 * sx, 0.5 * sy, 0.5 * sz
        return
    if cos_angle > 0.0 or sin_angle > AXIS_FROM_SKEW_MIN_SIN:
        scale = angle / (2.0 * sin_angle)
        out[0], out[1], out[2] = scale * sx, scale * sy, scale * sz
        return
    # Near pi: the axis is the best-conditioned column of the symmetric part, signed by the skew part.
    column, best = 0, -np.inf
    for i in range(3):
        diagonal = r[i, i] - cos_angle
        if diagonal > best:
            column, best = i, diagonal
    axis = np.empty(3)
    for i in range(3):
        axis[i] = 0.5 * (r[i, column] + r[column, i]) - (cos_angle if i == column else 0.0)
    norm = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    sign = 1.0 if axis[0] * sx + axis[1] * sy + axis[2] * sz >= 0.0 else -1.0
    for i in range(3):
        out[i] = sign * angle * axis[i] / norm


@njit(reassociate=True)
def _hat(v: np.ndarray) -> np.ndarray:
    m = np.zeros((3, 3))
    m[0, 1], m[0, 2] = -v[2], v[1]
    m[1, 0], m[1, 2] = v[2], -v[0]
    m[2, 0], m[2, 1] = -v[1], v[0]
    return m


@njit(reassociate=True)
def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b by explicit loops (numba's @ calls BLAS, whose call overhead dominates at 3 x 3 and 12 x 12)."""
    rows, inner, cols = a.shape[0], a.shape[1], b.shape[1]
    out = np.zeros((rows, cols))
    for i in range(rows):
        for k in range(inner):
            aik = a[i, k]
            if aik != 0.0:
                for j in range(cols):
                    out[i, j] += aik * b[k, j]
    return out


@njit(reassociate=True)
def _matvec(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        total = 0.0
        for k in range(a.shape[1]):
            total += a[i, k] * x[k]
        out[i] = total
    return out


@njit(reassociate=True)
def affine_model(
    R: np.ndarray,
    omega: np.ndarray,
    p: np.ndarray,
    u_op: np.ndarray,
    p_feet: np.ndarray,
    mass: float,
    inertia: np.ndarray,
    dt_inv_inertia: np.ndarray,
    dt: float,
    gravity_dt: np.ndarray,
    A: np.ndarray,
    B: np.ndarray,
    d: np.ndarray,
) -> None:
    """Eq. 26 about (R, omega, p, u_op) into A, B, d (12, 12), (12, 12), (12,), as the numpy workspace.

    A and B must already hold the constant blocks of :class:`rfmpc.linearize.AffineModelWorkspace`
    (identity, dt couplings, dt / M force gain); only the operating-point blocks are written.
    """
    f_op = np.zeros(3)
    tau_op = np.zeros(3)
    levers = np.empty((4, 3))
    for i in range(4):
        for j in range(3):
            levers[i, j] = p_feet[i, j] - p[j]
            f_op[j] += u_op[i, j]
        tau_op[0] += levers[i, 1] * u_op[i, 2] - levers[i, 2] * u_op[i, 1]
        tau_op[1] += levers[i, 2] * u_op[i, 0] - levers[i, 0] * u_op[i, 2]
        tau_op[2] += levers[i, 0] * u_op[i, 1] - levers[i, 1] * u_op[i, 0]
    omega_hat = _hat(omega)
    inertia_omega = _matvec(inertia, omega)
    spin = _hat(inertia_omega) - _matmul(omega_hat, inertia)  # G of eqs. 22-23
    rt = np.ascontiguousarray(R.T)
    rt_f_hat = _matmul(rt, _hat(f_op))
    rt_tau = _matvec(rt, tau_op)
    a_xi = _matmul(dt_inv_inertia, _hat(rt_tau) - _matmul(spin, omega_hat))
    a_p = _matmul(dt_inv_inertia, rt_f_hat)
    a_omega = _matmul(dt_inv_inertia, spin)
    for i in range(3):
        for j in range(3):
            A[6 + i, 6 + j] = (1.0 if i == j else 0.0) - 0.5 * dt * omega_hat[i, j]
            A[9 + i, j] = a_p[i, j]
            A[9 + i, 6 + j] = a_xi[i, j]
            A[9 + i, 9 + j] = (1.0 if i == j else 0.0) + a_omega[i, j]
    for leg in range(4):
        b_leg = _matmul(dt_inv_inertia, _matmul(rt, _hat(levers[leg])))
        for i in range(3):
            for j in range(3):
                B[9 + i, 3 * leg + j] = b_leg[i, j]
    d_omega = _matvec(dt_inv_inertia, _matvec(omega_hat, inertia_omega) + rt_tau - _matvec(rt_f_hat, p))
    for i in range(3):
        d[3 + i] = (dt / mass) * f_op[i] + gravity_dt[i]
        d[9 + i] = d_omega[i]


@njit(reassociate=True)
def operating_point_targets(
    R: np.ndarray,
    omega: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    u_op: np.ndarray,
    B: np.ndarray,
    d: np.ndarray,
    R_ref: np.ndarray,
    p_ref: np.ndarray,
    v_ref: np.ndarray,
    omega_ref: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scheme 2's affine term c = d - B u_op (12,), x0 = [p, v, 0, omega] (12,) and targets (N, 12).

    The xi target of step k is -log(R_ref,k+1^T R) (eq. 32); the rest of x_ref is the reference's
    p, p_dot and omega at steps 1..N (arguments as :func:`operating_point_qp`).
    """
    n_steps = R_ref.shape[0] - 1
    c = d - _matvec(B, u_op.reshape(12))
    x0 = np.zeros(12)
    x0[0:3], x0[3:6], x0[9:12] = p, v, omega
    x_ref = np.empty((n_steps, 12))
    xi = np.empty(3)
    for k in range(n_steps):
        rotation_log(_matmul(np.ascontiguousarray(R_ref[k + 1].T), R), xi)
        for j in range(3):
            x_ref[k, j] = p_ref[k + 1, j]
            x_ref[k, 3 + j] = v_ref[k + 1, j]
            x_ref[k, 6 + j] = -xi[j]
            x_ref[k, 9 + j] = omega_ref[k + 1, j]
    return c, x0, x_ref


@njit(reassociate=True)
def condense_lti(
    A: np.ndarray,
    B: np.ndarray,
    c: np.ndarray,
    x0: np.ndarray,
    x_ref: np.ndarray,
    u_ref: np.ndarray,
    q_diag: np.ndarray,
    r_diag: np.ndarray,
    force_index: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The condensed QP of x_{k+1} = A x_k + B u_k + c over N steps (module docstring).

    Args:
        A, B, c, x0: (12, 12), (12, 12), (12,), (12,) the LTI model in total forces and x_0.
        x_ref: (N, 12) targets of x_1..x_N; u_ref: (N*12,) desired forces u_d [N].
        q_diag, r_diag: (12N,) stage weights gamma^k Q (terminal Q_f) and gamma^k R (eq. 39).
        force_index: (n,) positions of the variables in the (N*12,) force plan (stance leg-steps).

    Returns:
        H (n, n), g (n,), the prediction matrix S (12N, n) and the free response (12N,), as
        :meth:`rfmpc.qp.CondensedQPBuilder.build`.
    """
    n_steps, nx = x_ref.shape[0], 12
    free = np.empty((n_steps, nx))
    # P_m = A^m B, stored transposed (column c of P_m contiguous) for the Hessian's dot products.
    powers_t = np.empty((n_steps, nx, nx))
    power = B.copy()
    x = x0.copy()
    for k in range(n_steps):
        x = _matvec(A, x) + c
        free[k] = x
        if k > 0:
            power = _matmul(A, power)
        powers_t[k] = power.T
    # Backward recursions of W_t and lambda_t (module docstring); (W_t B)^T = B^T W_t, W_t symmetric.
    at = np.ascontiguousarray(A.T)
    bt = np.ascontiguousarray(B.T)
    weighted_b_t = np.empty((n_steps, nx, nx))
    lam = np.empty((n_steps, nx))
    w = np.zeros((nx, nx))
    lam_t = np.zeros(nx)
    for t in range(n_steps - 1, -1, -1):
        if t < n_steps - 1:
            w = _matmul(at, np.ascontiguousarray(_matmul(at, w).T))  # A^T (A^T W)^T = A^T W A
            lam_t = _matvec(at, lam_t)
        for i in range(nx):
            q = q_diag[nx * t + i]
            w[i, i] += q
            lam_t[i] += q * (free[t, i] - x_ref[t, i])
        weighted_b_t[t] = _matmul(bt, w)
        lam[t] = lam_t
    n = force_index.shape[0]
    steps = force_index // nx
    columns = force_index % nx
    # Variables are ordered by step: those of step t are first[t]:first[t + 1].
    first = np.zeros(n_steps + 1, dtype=np.int64)
    for j in range(n):
        first[steps[j] + 1] = j + 1
    for t in range(1, n_steps + 1):
        first[t] = max(first[t], first[t - 1])
    # gathered[t] = (W_t B)[:, columns of step t] as (12, n_t) rows, for contiguous axpy below.
    gathered = np.zeros((n_steps, nx, nx))
    for j in range(n):
        t, cj = steps[j], columns[j]
        for r in range(nx):
            gathered[t, r, j - first[t]] = weighted_b_t[t, cj, r]
    hessian = np.zeros((n, n))
    gradient = np.empty(n)
    for i in range(n):  # upper triangle, block (s, t >= s): P_{t-s}[:, c_i]^T (W_t B)[:, step t]
        s, ci = steps[i], columns[i]
        for t in range(s, n_steps):
            start, count = first[t], first[t + 1] - first[t]
            left = powers_t[t - s, ci]
            block = gathered[t]
            for r in range(nx):
                weight = left[r]
                for j in range(count):
                    hessian[i, start + j] += weight * block[r, j]
    for i in range(n):  # mirror the upper triangle; the diagonal block was filled in full
        for j in range(first[steps[i] + 1], n):
            hessian[j, i] = hessian[i, j]
        hessian[i, i] += r_diag[force_index[i]]
        s, ci = steps[i], columns[i]
        total = 0.0
        for r in range(nx):
            total += bt[ci, r] * lam[s, r]
        gradient[i] = total - r_diag[force_index[i]] * u_ref[force_index[i]]
    prediction = np.zeros((nx * n_steps, n))
    for j in range(n):
        s, cj = steps[j], columns[j]
        for k in range(s, n_steps):
            for r in range(nx):
                prediction[nx * k + r, j] = powers_t[k - s, cj, r]
    return hessian, gradient, prediction, free.reshape(nx * n_steps)


@njit(reassociate=True)
def operating_point_qp(
    R: np.ndarray,
    omega: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    u_op: np.ndarray,
    p_feet: np.ndarray,
    R_ref: np.ndarray,
    p_ref: np.ndarray,
    v_ref: np.ndarray,
    omega_ref: np.ndarray,
    u_ref: np.ndarray,
    mass: float,
    inertia: np.ndarray,
    dt_inv_inertia: np.ndarray,
    dt: float,
    gravity_dt: np.ndarray,
    contact: np.ndarray,
    fz_max_factor: float,
    pyramid: bool,
    q_diag: np.ndarray,
    r_diag: np.ndarray,
    A: np.ndarray,
    B: np.ndarray,
    d: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Scheme 2's condensed QP about the measured state, as :class:`rfmpc.mpc.RFMPC` builds it in numpy.

    Args:
        R, omega, p, v: the measured body state (operating point): (3, 3) body-to-world rotation,
            (3,) body angular velocity [rad/s], (3,) CoM position [m] and velocity [m/s] in {S}.
        u_op: (4, 3) operating-point forces in {S} [N]; p_feet: (4, 3) feet in {S} [m].
        R_ref, p_ref, v_ref, omega_ref: the reference (N+1, 3, 3), (N+1, 3) x 3 of
            :class:`rfmpc.reference.HorizonReference`; u_ref: (N*12,) desired forces u_d [N].
        mass, inertia, dt_inv_inertia, dt, gravity_dt: M [kg], I_B (3, 3), dt I_B^-1, step [s],
            dt g (3,).
        contact: (N, 4) bool contact schedule; fz_max_factor: u_z <= factor u_d,z (pyramid mode);
            pyramid: force variables only where that bound is positive (else: every stance leg-step,
            box mode), as :meth:`rfmpc.qp.CondensedQPBuilder.active_legs`.
        q_diag, r_diag: as :func:`condense_lti`.
        A, B, d: workspaces of eq. 26 holding its constant blocks (see :func:`affine_model`).

    Returns:
        H (n, n), g (n,), S (12N, n), free response (12N,), force_index (n,) of the variables in
        the (N*12,) force plan, and fz_upper (n / 3,) the normal-force bound of each variable leg-step.
    """
    n_steps = contact.shape[0]
    legs = np.empty(4 * n_steps, dtype=np.int64)
    fz_bounds = np.empty(4 * n_steps)
    n_stance = 0
    for k in range(n_steps):
        for leg in range(4):
            fz = fz_max_factor * u_ref[12 * k + 3 * leg + 2]
            if contact[k, leg] and (fz > ZERO_FORCE_N or not pyramid):
                legs[n_stance], fz_bounds[n_stance] = 4 * k + leg, fz
                n_stance += 1
    force_index = np.empty(3 * n_stance, dtype=np.int64)
    for i in range(n_stance):
        for j in range(3):
            force_index[3 * i + j] = 3 * legs[i] + j
    affine_model(R, omega, p, u_op, p_feet, mass, inertia, dt_inv_inertia, dt, gravity_dt, A, B, d)
    c, x0, x_ref = operating_point_targets(R, omega, p, v, u_op, B, d, R_ref, p_ref, v_ref, omega_ref)
    hessian, gradient, prediction, free = condense_lti(A, B, c, x0, x_ref, u_ref, q_diag, r_diag, force_index)
    return hessian, gradient, prediction, free, force_index, fz_bounds[:n_stance].copy()


UPDATE_SOLVED, UPDATE_INVALID_INPUT, UPDATE_NON_FINITE_QP = 0, -1, -2
"""Codes of :func:`operating_point_update` besides the solver's own (:mod:`rfmpc.qp_dual`)."""


@njit(reassociate=True)
def _leg_step_rows(
    n_stance: int, leg_rows: np.ndarray, fz_upper: np.ndarray, pyramid: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The constraints of ``n_stance`` leg-steps as compressed sparse rows, with their bounds.

    ``leg_rows`` (r, 5) holds one leg-step's rows: the coefficients of its force (3), then the
    lower and upper bound. In pyramid mode the last row is u_z <= bound, taken from ``fz_upper``.
    """
    per_leg = leg_rows.shape[0]
    m = per_leg * n_stance
    row_start = np.zeros(m + 1, dtype=np.int64)
    columns = np.empty(3 * m, dtype=np.int64)
    values = np.empty(3 * m)
    lower = np.empty(m)
    upper = np.empty(m)
    count = 0
    for i in range(n_stance):
        for r in range(per_leg):
            row = per_leg * i + r
            for j in range(3):
                if leg_rows[r, j] != 0.0:
                    columns[count], values[count] = 3 * i + j, leg_rows[r, j]
                    count += 1
            row_start[row + 1] = count
            lower[row] = leg_rows[r, 3]
            upper[row] = fz_upper[i] if pyramid and r == per_leg - 1 else leg_rows[r, 4]
    return row_start, columns, values, lower, upper


@njit(reassociate=True)
def operating_point_update(
    R: np.ndarray,
    omega: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    u_op: np.ndarray,
    p_feet: np.ndarray,
    R_ref: np.ndarray,
    p_ref: np.ndarray,
    v_ref: np.ndarray,
    omega_ref: np.ndarray,
    u_ref: np.ndarray,
    contact: np.ndarray,
    mass: float,
    inertia: np.ndarray,
    dt_inv_inertia: np.ndarray,
    dt: float,
    gravity_dt: np.ndarray,
    fz_max_factor: float,
    pyramid: bool,
    q_diag: np.ndarray,
    r_diag: np.ndarray,
    leg_rows: np.ndarray,
    max_iter: int,
    A: np.ndarray,
    B: np.ndarray,
    d: np.ndarray,
) -> tuple[int, int, np.ndarray, np.ndarray]:
    """One whole scheme-2 update: input check, :func:`operating_point_qp`, and the solve.

    The arguments are those of :func:`operating_point_qp` (``contact`` moved up), plus the
    constraints of one leg-step ``leg_rows`` (r, 5) (see :func:`_leg_step_rows`) and the solver's
    step cap. The QP is solved by :func:`rfmpc.qp_dual.solve_sparse_rows`.

    Returns:
        code: :data:`UPDATE_SOLVED`, :data:`UPDATE_INVALID_INPUT` (a non-finite input),
        :data:`UPDATE_NON_FINITE_QP`, or the solver's failure status (:mod:`rfmpc.qp_dual`);
        active-set steps; the (N*12,) force plan in {S} [N], zero on eliminated leg-steps; the
        (12N,) predicted states x_1..x_N. The last two are meaningful only when solved.
    """
    n_steps = contact.shape[0]
    plan = np.zeros(12 * n_steps)
    predicted = np.zeros(12 * n_steps)
    if not all_finite(R, omega, p, v, p_feet, R_ref, p_ref, v_ref, omega_ref, u_ref):
        return UPDATE_INVALID_INPUT, -1, plan, predicted
    hessian, gradient, prediction, free, force_index, fz_upper = operating_point_qp(
        R, omega, p, v, u_op, p_feet, R_ref, p_ref, v_ref, omega_ref, u_ref, mass, inertia,
        dt_inv_inertia, dt, gravity_dt, contact, fz_max_factor, pyramid, q_diag, r_diag, A, B, d,
    )  # fmt: skip
    if not all_finite(hessian, gradient, prediction, free):
        return UPDATE_NON_FINITE_QP, -1, plan, predicted
    rows = _leg_step_rows(fz_upper.shape[0], leg_rows, fz_upper, pyramid)
    x, status, steps = qp_dual.solve_sparse_rows(hessian, gradient, *rows, max_iter)
    if status != qp_dual.SOLVED:
        return status, steps, plan, predicted
    if not all_finite(x):
        return UPDATE_NON_FINITE_QP, steps, plan, predicted
    for j in range(force_index.shape[0]):
        plan[force_index[j]] = x[j]
    for i in range(predicted.shape[0]):
        total = free[i]
        for j in range(x.shape[0]):
            total += prediction[i, j] * x[j]
        predicted[i] = total
    return UPDATE_SOLVED, steps, plan, predicted
