"""The MPC quadratic program of eqs. 27-39 in condensed form, swing-leg forces eliminated.

Why condensed (measured on this project's 2-core machine, walking trot, 200-300 ticks): with the
states substituted out, the QP has only the stance-leg forces as variables (36-72 at N = 6 in a
trot, versus 144 variables and 72 equalities in the sparse form of eq. 38). The full update
(linearize + condense + dense proxsuite solve) takes 0.34-0.42 ms p50 at N = 6 and 1.2-1.5 ms at
N = 10 (``python -m rfmpc.bench``). The sparse form on one persistent, warm-started proxsuite
*sparse* solver needs 2.0-2.6 ms p50 (N = 6) and 7.5 ms (N = 10) for the solve alone, plus ~3 ms to
build it with scipy.sparse, and its zero-width swing boxes led it to forces up to 19 N off the
optimum (``python benchmarks/condensed_vs_sparse.py``). Condensing costs N small matrix products.

Why eliminate swing legs: a swing leg's normal force box 0 <= u_z <= 0 is degenerate and breaks
active-set solvers (quadprog reports "constraints are inconsistent"); without its variables every solver
sees a regular problem (docs/qp.md).

Decision variable: the total stance-leg forces U = [u_k,i for stance (k, i)] in {S} [N], ordered
by step then leg. The model is x_{k+1} = A_k x_k + B_k u_k + c_k, with the per-step affine models
of scheme 1 or 2 written for total forces (c_k = d_k - B_k u_lin,k).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfmpc.config import ForceConstraint, MPCConfig

ZERO_FORCE_N = 1e-9  # a normal-force bound at or below this pins the force at zero
NX = 12
NU = 12
INFINITE_BOUND = 1e20  # proxsuite and qpsolvers treat |bound| >= 1e20 as absent


@dataclass(frozen=True)
class CondensedQP:
    """min 1/2 U^T H U + g^T U  s.t.  l <= C U <= u, with the data to recover the plan.

    Attributes:
        H: (n, n) Hessian; g: (n,) gradient; C: (m, n); l, u: (m,) bounds.
        force_index: (n,) indices of the variables in the flattened (N*12,) force plan.
        prediction: (12N, n) matrix and ``free_response`` (12N,) with X = prediction U + free_response,
            X = [x_1; ...; x_N] the predicted MPC states.
        n_stance: number of stance leg-steps (n = 3 n_stance); the solver cache key.
    """

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    force_index: np.ndarray
    prediction: np.ndarray
    free_response: np.ndarray
    n_stance: int

    def plan(self, solution: np.ndarray, horizon: int) -> np.ndarray:
        """(n,) solution -> (N, 4, 3) force plan, zero on eliminated (swing) leg-steps."""
        forces = np.zeros(horizon * NU)
        forces[self.force_index] = solution
        return forces.reshape(horizon, 4, 3)

    def predicted_states(self, solution: np.ndarray) -> np.ndarray:
        """(n,) solution -> (N, 12) predicted MPC states x_1..x_N."""
        return (self.prediction @ solution + self.free_response).reshape(-1, NX)


@dataclass(frozen=True)
class _Pattern:
    """Index data that depend only on which leg-steps carry force variables."""

    force_index: np.ndarray  # (n,) positions in the (N*12,) flattened force plan
    gather: np.ndarray  # (12N, n) flat indices into the A^m B powers: the prediction matrix
    r_diag: np.ndarray  # (n,) force weights
    n_stance: int


class CondensedQPBuilder:
    """Builds :class:`CondensedQP` tick after tick, caching what depends only on the config.

    The stage weights gamma^k Q (terminal gamma^(N-1) Q_f) and gamma^k R (eq. 39) are fixed at
    construction; index arrays, constraint matrix and bound templates are cached per contact
    pattern (a gait visits a handful).
    """

    def __init__(self, config: MPCConfig) -> None:
        n = config.horizon
        self.config = config
        decay = config.decay ** np.arange(n)
        q = np.tile(config.q_array, (n, 1))
        q[-1] = config.q_terminal_array
        self._q_diag = (decay[:, None] * q).reshape(-1)
        self._r_diag = (decay[:, None] * np.tile(config.r_array, (n, 4))).reshape(-1)
        self._patterns: dict[bytes, _Pattern] = {}
        self._constraints: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._work = np.zeros((NX, NU * n + 1))
        self._prediction_full = np.zeros((NX * n, NU * n))
        # A^m B for m = 0..N-1, plus a zero block at index N for the causally empty entries.
        self._powers = np.zeros((n + 1, NX, NU))
        self._free = np.zeros((n, NX))
        if config.force_constraint is ForceConstraint.PYRAMID:
            mu = config.mu
            self._leg_rows = np.array(
                [[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu], [0.0, 0.0, 1.0]]
            )
        else:
            self._leg_rows = np.eye(3)

    def active_legs(self, contact: np.ndarray, fz_max: np.ndarray) -> np.ndarray:
        """(N, 4) bool of leg-steps that get force variables.

        Pyramid mode: stance leg-steps whose normal-force bound fz_max is positive; a bound of zero
        (swing, or a zero reference force as at the start of a bounding stance) pins the force at
        zero, which elimination does exactly. ``fz_min_N`` applies to the remaining leg-steps, so
        fz_min_N > fz_max there is a genuinely infeasible problem and is reported as such.
        """
        if self.config.force_constraint is ForceConstraint.BOX:
            return contact
        return contact & (fz_max > ZERO_FORCE_N)

    def pattern(self, active: np.ndarray) -> _Pattern:
        """Index data of the contact pattern ``active`` (N, 4) bool (cached per pattern)."""
        key = active.tobytes()
        pattern = self._patterns.get(key)
        if pattern is None:
            n = self.config.horizon
            legs = np.flatnonzero(active.reshape(-1))
            force_index = (3 * legs[:, None] + np.arange(3)).reshape(-1)
            step_of_column = force_index // NU
            lag = np.arange(n)[:, None] - step_of_column[None, :]
            lag[lag < 0] = n
            rows, columns = np.arange(NX)[None, :, None], (force_index % NU)[None, None, :]
            gather = np.ravel_multi_index((lag[:, None, :], rows, columns), self._powers.shape).reshape(
                NX * n, -1
            )
            pattern = _Pattern(force_index, gather, self._r_diag[force_index], legs.size)
            self._patterns[key] = pattern
        return pattern

    def _constraint_data(self, n_stance: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constraint matrix and lower/upper bound templates for ``n_stance`` stance leg-steps."""
        data = self._constraints.get(n_stance)
        if data is None:
            matrix = np.kron(np.eye(n_stance), self._leg_rows)
            if self.config.force_constraint is ForceConstraint.BOX:
                box = self.config.force_box_N
                lower, upper = np.full(3 * n_stance, -box), np.full(3 * n_stance, box)
            else:
                lower = np.full((n_stance, 5), -INFINITE_BOUND)
                lower[:, 4] = self.config.fz_min_N
                upper = np.zeros((n_stance, 5))
                lower, upper = lower.reshape(-1), upper.reshape(-1)
            data = (matrix, lower, upper)
            self._constraints[n_stance] = data
        return data

    def _propagate_ltv(self, A: np.ndarray, B: np.ndarray, c: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """Full (12N, 12N) prediction matrix of an LTV model; fills the free response."""
        work, prediction = self._work, self._prediction_full
        work[:] = 0.0
        work[:, -1] = x0
        for k in range(self.config.horizon):
            work[:] = A[k] @ work
            work[:, NU * k : NU * (k + 1)] = B[k]
            work[:, -1] += c[k]
            prediction[NX * k : NX * (k + 1)] = work[:, :-1]
            self._free[k] = work[:, -1]
        return prediction

    def build(
        self,
        A: np.ndarray,
        B: np.ndarray,
        c: np.ndarray,
        x0: np.ndarray,
        x_ref: np.ndarray,
        u_ref: np.ndarray,
        active: np.ndarray,
        fz_max: np.ndarray,
    ) -> CondensedQP:
        """Condense and assemble the QP.

        Args:
            A, B, c: (12, 12), (12, 12), (12,) for one LTI model (scheme 2), or stacked
                (N, 12, 12), (N, 12, 12), (N, 12) for an LTV model (scheme 1).
            x0: (12,) initial MPC state.
            x_ref: (N, 12) targets for x_1..x_N (orientation entries already hold the affine
                error offset, eq. 32).
            u_ref: (N, 12) desired forces u_d (eq. 34).
            active: (N, 4) bool from :meth:`active_legs`.
            fz_max: (N, 4) upper normal-force bound [N] (pyramid mode).
        """
        n = self.config.horizon
        pattern = self.pattern(active)
        if A.ndim == 3:
            s = self._propagate_ltv(A, B, c, x0)[:, pattern.force_index]
        else:
            # LTI: the prediction matrix is block Toeplitz in A^m B; gather its stance columns.
            powers, free = self._powers, self._free
            powers[0] = B
            x = A @ x0 + c
            free[0] = x
            for m in range(1, n):
                np.matmul(A, powers[m - 1], out=powers[m])
                x = A @ x + c
                free[m] = x
            s = powers.reshape(-1)[pattern.gather]
        free_flat = self._free.reshape(-1)
        weighted = s * self._q_diag[:, None]
        hessian = s.T @ weighted
        hessian.flat[:: hessian.shape[0] + 1] += pattern.r_diag
        gradient = (
            weighted.T @ (free_flat - x_ref.reshape(-1))
            - pattern.r_diag * u_ref.reshape(-1)[pattern.force_index]
        )
        return self.assemble(pattern.force_index, hessian, gradient, s, free_flat.copy(), fz_max[active])

    @property
    def leg_step_rows(self) -> np.ndarray:
        """(r, 5) one stance leg-step's constraint rows: force coefficients (3), lower and upper bound.

        Pyramid mode (r = 5): four friction rows, then u_z with lower bound ``fz_min_N`` and an
        upper bound that each leg-step takes from its reference force (the 0 here is a placeholder).
        Box mode (r = 3): |u_j| <= ``force_box_N``.
        """
        matrix, lower, upper = self._constraint_data(1)
        return np.column_stack([matrix, lower, upper])

    @property
    def stage_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(12N,) state weights gamma^k Q (terminal gamma^(N-1) Q_f) and (12N,) force weights gamma^k R."""
        return self._q_diag, self._r_diag

    def assemble(
        self,
        force_index: np.ndarray,
        hessian: np.ndarray,
        gradient: np.ndarray,
        prediction: np.ndarray,
        free_response: np.ndarray,
        fz_upper: np.ndarray,
    ) -> CondensedQP:
        """The :class:`CondensedQP` of a condensed cost and its constraints.

        Args:
            force_index: (n,) positions of the variables in the (N*12,) force plan.
            hessian, gradient: (n, n) H and (n,) g; prediction: (12N, n) S; free_response: (12N,).
            fz_upper: (n / 3,) upper normal-force bound of each stance leg-step [N] (pyramid mode).
        """
        n_stance = force_index.shape[0] // 3
        matrix, lower, upper = self._constraint_data(n_stance)
        if self.config.force_constraint is ForceConstraint.PYRAMID:
            upper = upper.copy()
            upper[self._leg_rows.shape[0] - 1 :: self._leg_rows.shape[0]] = fz_upper
        return CondensedQP(
            H=hessian,
            g=gradient,
            C=matrix,
            l=lower,
            u=upper,
            force_index=force_index,
            prediction=prediction,
            free_response=free_response,
            n_stance=n_stance,
        )
