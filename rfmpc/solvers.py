"""QP backends for the condensed MPC problem: the package's own dual active-set method, daqp, proxsuite,
quadprog, or any qpsolvers solver.

All take a :class:`rfmpc.qp.CondensedQP` and return a :class:`SolverOutput`; neither raises for
an infeasible or failed problem. The status says what happened and ``x`` is finite or ``None``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from enum import StrEnum

import daqp
import numpy as np
import proxsuite
import quadprog

from rfmpc import qp_dual
from rfmpc.errors import ConfigError
from rfmpc.qp import INFINITE_BOUND, CondensedQP


class QPStatus(StrEnum):
    """Outcome of one MPC solve."""

    SOLVED = "solved"
    MAX_ITER = "max_iter"
    INFEASIBLE = "infeasible"
    FAILED = "failed"
    INVALID_INPUT = "invalid_input"
    ILL_CONDITIONED = "ill_conditioned"
    """H's estimated condition number is above :data:`rfmpc.qp_dual.CONDITION_LIMIT`; not solved."""
    LATE = "late"
    """Solved, but after the MPC's time budget (:attr:`rfmpc.mpc.ConvexMPC.time_budget_s`): discarded."""


@dataclass(frozen=True)
class SolverOutput:
    """Solution (n,) or ``None``, status, iterations (-1 where unknown) and wall time [s]."""

    x: np.ndarray | None
    status: QPStatus
    iterations: int
    solve_time_s: float


_PROXSUITE_STATUS = {
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED: QPStatus.SOLVED,
    proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: QPStatus.MAX_ITER,
    proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: QPStatus.INFEASIBLE,
    proxsuite.proxqp.QPSolverOutput.PROXQP_DUAL_INFEASIBLE: QPStatus.INFEASIBLE,
}


def _one_sided(qp: CondensedQP) -> tuple[np.ndarray, np.ndarray]:
    """The constraints l <= C U <= u as G U <= h, finite bounds only: G (k, n), h (k,)."""
    has_upper = qp.u < INFINITE_BOUND
    has_lower = qp.l > -INFINITE_BOUND
    return np.vstack([qp.C[has_upper], -qp.C[has_lower]]), np.concatenate([qp.u[has_upper], -qp.l[has_lower]])


class ProxsuiteSolver:
    """Dense proxsuite (ProxQP) solvers kept alive across ticks, one per problem size.

    The number of variables changes with the contact schedule (swing legs are eliminated), so a
    small dictionary holds one solver per number of stance leg-steps; the constraint matrix depends
    only on that number, so each tick only updates H, g, l, u. Each solve is warm-started from the
    primal and dual solution that solver found last (``InitialGuess.WARM_START`` with explicit
    x, z: measured on the trot benchmark, proxsuite's own WARM_START_WITH_PREVIOUS_RESULT reported
    false infeasibility on 4 % of ticks, the explicit warm start on none). A warm-started solve that
    fails is retried once cold before a failure is reported.

    Ruiz preconditioning is off by default: building a solver then costs ~0.06 ms instead of ~0.9 ms
    (so a new contact pattern costs no spike), and on the trot benchmark the solves were as fast
    and the forces within 2e-4 N of a 1e-10-tolerance solution at ``eps_abs=1e-8``.

    The iteration caps bound the worst case (an infeasible problem) to at most
    ``max_iter * max_iter_inner`` inner iterations (an infeasible N = 7 pose problem: 930 iterations,
    28 ms on this project's 2-core machine, instead of 22 s with proxsuite's defaults); on the
    trot benchmark a solve takes at most 10 outer and 19 inner iterations.

    Args:
        eps_abs: absolute tolerance on the primal and dual residuals.
        max_iter: cap on proxsuite's outer (augmented-Lagrangian) iterations.
        max_iter_inner: cap on its inner iterations per outer one; either cap is reported as
            :attr:`QPStatus.MAX_ITER`.
        precondition: compute proxsuite's Ruiz equilibration when a solver is built.
    """

    name = "proxsuite"

    def __init__(
        self, eps_abs: float = 1e-8, max_iter: int = 30, max_iter_inner: int = 30, precondition: bool = False
    ) -> None:
        if not eps_abs > 0.0 or max_iter < 1 or max_iter_inner < 1:
            raise ConfigError(
                f"ProxsuiteSolver needs eps_abs > 0 and iteration caps >= 1, got {eps_abs}, {max_iter}, "
                f"{max_iter_inner}"
            )
        self.eps_abs = float(eps_abs)
        self.max_iter = int(max_iter)
        self.max_iter_inner = int(max_iter_inner)
        self.precondition = bool(precondition)
        self._solvers: dict[int, proxsuite.proxqp.dense.QP] = {}

    def _new_solver(self, qp: CondensedQP) -> proxsuite.proxqp.dense.QP:
        n, m = qp.H.shape[0], qp.C.shape[0]
        solver = proxsuite.proxqp.dense.QP(n, 0, m)
        solver.settings.eps_abs = self.eps_abs
        solver.settings.eps_rel = 0.0
        solver.settings.max_iter = self.max_iter
        solver.settings.max_iter_in = self.max_iter_inner
        solver.settings.verbose = False
        solver.init(qp.H, qp.g, None, None, qp.C, qp.l, qp.u, compute_preconditioner=self.precondition)
        return solver

    def solve(self, qp: CondensedQP) -> SolverOutput:
        """Solve ``qp``; never raises for numerical trouble."""
        start = time.perf_counter()
        if qp.H.shape[0] == 0:
            return SolverOutput(np.zeros(0), QPStatus.SOLVED, 0, time.perf_counter() - start)
        solver = self._solvers.get(qp.n_stance)
        if solver is None:
            # Cold: seeding a new solver with a primal guess and no duals (tried: the previous
            # tick's plan) left proxsuite 0.8 slow on every later warm start, 0.7 ms instead of 0.2.
            solver = self._new_solver(qp)
            solver.solve()
        else:
            x_prev, z_prev = solver.results.x.copy(), solver.results.z.copy()
            solver.update(H=qp.H, g=qp.g, l=qp.l, u=qp.u, update_preconditioner=False)
            solver.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START
            solver.solve(x_prev, None, z_prev)
            if solver.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
                solver.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
                solver.solve()
        results = solver.results
        status = _PROXSUITE_STATUS.get(results.info.status, QPStatus.FAILED)
        x = np.array(results.x)
        if status is QPStatus.SOLVED and not np.isfinite(x).all():
            status = QPStatus.FAILED
        if status is QPStatus.SOLVED:
            self._solvers[qp.n_stance] = solver
        else:
            # A failed solve must not seed the next warm start.
            self._solvers.pop(qp.n_stance, None)
            x = None
        return SolverOutput(x, status, int(results.info.iter), time.perf_counter() - start)


class QpsolversSolver:
    """Any solver known to qpsolvers, by name (a fresh solve every call, as qpsolvers works).

    Args:
        name: a name in ``qpsolvers.available_solvers`` (e.g. "clarabel", "osqp", "quadprog").
        options: keyword options passed to that solver (e.g. tolerances).
    """

    def __init__(self, name: str, **options: float) -> None:
        import qpsolvers  # here, not at the top: it costs a quarter of a second of every import

        if name not in qpsolvers.available_solvers:
            raise ConfigError(
                f"QP solver {name!r} is not installed; available: {sorted(qpsolvers.available_solvers)}"
            )
        self.name = name
        self.options = options
        self._qpsolvers = qpsolvers

    def solve(self, qp: CondensedQP) -> SolverOutput:
        """Solve ``qp``; any solver error becomes a failed status."""
        start = time.perf_counter()
        if qp.H.shape[0] == 0:
            return SolverOutput(np.zeros(0), QPStatus.SOLVED, 0, time.perf_counter() - start)
        hessian = qp.H
        inequalities, upper_bounds = _one_sided(qp)
        qpsolvers = self._qpsolvers
        if self.name in qpsolvers.sparse_solvers and self.name not in qpsolvers.dense_solvers:
            import scipy.sparse  # only the sparse-only backends need it

            hessian, inequalities = scipy.sparse.csc_matrix(hessian), scipy.sparse.csc_matrix(inequalities)
        problem = qpsolvers.Problem(hessian, qp.g, G=inequalities, h=upper_bounds)
        try:
            # The backend's own warnings (e.g. "terminated with status PrimalInfeasible") would be
            # printed from inside the control loop; the returned status carries that information.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                solution = qpsolvers.solve_problem(problem, solver=self.name, **self.options)
        except Exception:  # any backend's exception is a failed status, never a crash of the loop
            return SolverOutput(None, QPStatus.FAILED, -1, time.perf_counter() - start)
        x = solution.x
        if not solution.found or x is None or not np.isfinite(x).all():
            return SolverOutput(None, QPStatus.FAILED, -1, time.perf_counter() - start)
        return SolverOutput(np.asarray(x, dtype=float), QPStatus.SOLVED, -1, time.perf_counter() - start)


_MAX_CACHED_CONSTRAINTS = 64
"""Bound of :class:`QuadprogSolver`'s constraint cache (a gait's builder has a handful of patterns)."""


class QuadprogSolver:
    """The Goldfarb-Idnani dual active-set method of ``quadprog``, called directly: exact, bit-reproducible.

    It finds the exact optimum of the strictly convex QP (the force weight alpha I makes H positive
    definite) in a finite number of active-set steps, and its Fortran kernels give the same bits
    for the same data wherever the arrays lie in memory. proxsuite 0.8 does not: identical problems
    given to freshly built solvers came back up to 1.5e-13 N apart (presumably its vectorised Eigen
    reductions follow the alignment of its workspace), which is enough to make two same-seed
    contact-rich simulations drift apart. The environments therefore use this solver. Every solve is
    cold (no warm start exists); on the condensed N = 6 trot QPs of ``rfmpc.bench`` it measured a p50
    of 66 us against proxsuite's 159 us warm-started (2-core VM, one run). Zero-width bounds, which
    break active-set methods, never occur: swing legs are eliminated from the QP.
    """

    name = "quadprog"

    def __init__(self) -> None:
        self._constraints: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def _constraint_matrix(self, qp: CondensedQP, has_upper: np.ndarray, has_lower: np.ndarray) -> np.ndarray:
        """quadprog's C = -G^T for G = [C_upper; -C_lower]: kept per constraint matrix (the builder
        reuses one per contact pattern, so the same object comes back tick after tick; it is held
        here, so its identity stays valid) and finite-bound pattern."""
        key = (id(qp.C), has_upper.tobytes(), has_lower.tobytes())
        cached = self._constraints.get(key)
        if cached is None or cached[0] is not qp.C:
            if len(self._constraints) >= _MAX_CACHED_CONSTRAINTS:  # QPs not from one builder
                self._constraints.clear()
            cached = (qp.C, -np.vstack([qp.C[has_upper], -qp.C[has_lower]]).T)
            self._constraints[key] = cached
        return cached[1]

    def solve(self, qp: CondensedQP) -> SolverOutput:
        """Solve ``qp``; inconsistent constraints give :attr:`QPStatus.INFEASIBLE`, never an exception."""
        start = time.perf_counter()
        if qp.H.shape[0] == 0:
            return SolverOutput(np.zeros(0), QPStatus.SOLVED, 0, time.perf_counter() - start)
        has_upper, has_lower = qp.u < INFINITE_BOUND, qp.l > -INFINITE_BOUND
        constraints = self._constraint_matrix(qp, has_upper, has_lower)
        bounds = np.concatenate([-qp.u[has_upper], qp.l[has_lower]])
        try:  # quadprog: min 1/2 x^T G x - a^T x  s.t.  C^T x >= b
            x, _, _, iterations, _, _ = quadprog.solve_qp(qp.H, -qp.g, constraints, bounds, 0)
        except ValueError as error:
            status = QPStatus.INFEASIBLE if "inconsistent" in str(error) else QPStatus.FAILED
            return SolverOutput(None, status, -1, time.perf_counter() - start)
        if not np.isfinite(x).all():
            return SolverOutput(None, QPStatus.FAILED, int(iterations[0]), time.perf_counter() - start)
        return SolverOutput(x, QPStatus.SOLVED, int(iterations[0]), time.perf_counter() - start)


_DAQP_SOLVED = (1, 2)  # optimal; optimal with a soft constraint (none here) relaxed
_DAQP_INFEASIBLE = -1
_DAQP_ACTIVE_UPPER, _DAQP_ACTIVE_LOWER = 1, 3  # daqp's sense bits: ACTIVE, ACTIVE | LOWER
_DAQP_ITERATION_LIMIT = -4


class DaqpSolver:
    """The dual active-set method of DAQP, warm-started from the active set of the last solve.

    Like quadprog it finds the exact optimum of the strictly convex QP in a finite number of
    active-set steps, and its results do not depend on where the arrays lie in memory (checked on
    the 300 trot QPs of ``rfmpc.bench`` at six memory offsets: identical bits), so same-seed
    simulations stay bit-identical. Each solve starts from the constraints that were active at the
    last solve of a problem of the same size (the contact schedule repeats, so that is usually the
    same contact pattern one tick earlier): on the N = 6 trot benchmark this cut the active-set
    iterations from 4.5 to 3.2 on average. A warm-started solve that does not end optimal is
    retried cold once.

    Args:
        warm_start: start from the last active set of a problem of the same size.
        primal_tol: DAQP's tolerance on constraint violation (in the units of C U: N).
        iter_limit: cap on active-set iterations, reported as :attr:`QPStatus.MAX_ITER`.
    """

    name = "daqp"

    def __init__(self, warm_start: bool = True, primal_tol: float = 1e-9, iter_limit: int = 1000) -> None:
        if not primal_tol > 0.0 or iter_limit < 1:
            raise ConfigError(
                f"DaqpSolver needs primal_tol > 0 and iter_limit >= 1, got {primal_tol}, {iter_limit}"
            )
        self.warm_start = bool(warm_start)
        self.primal_tol = float(primal_tol)
        self.iter_limit = int(iter_limit)
        self._active: dict[int, np.ndarray] = {}

    def _solve(self, qp: CondensedQP, lower: np.ndarray, sense: np.ndarray):
        return daqp.solve(
            qp.H, qp.g, qp.C, qp.u, lower, sense, primal_tol=self.primal_tol, iter_limit=self.iter_limit
        )

    def solve(self, qp: CondensedQP) -> SolverOutput:
        """Solve ``qp``; infeasible or failed problems give a status, never an exception."""
        start = time.perf_counter()
        n_rows = qp.C.shape[0]
        if qp.H.shape[0] == 0:
            return SolverOutput(np.zeros(0), QPStatus.SOLVED, 0, time.perf_counter() - start)
        if (qp.l > qp.u).any():  # DAQP would enforce one side of a crossed pair and report success
            return SolverOutput(None, QPStatus.INFEASIBLE, 0, time.perf_counter() - start)
        lower = qp.l  # INFINITE_BOUND (1e20) is below any force bound: never active, as no bound
        warm = self._active.get(n_rows) if self.warm_start else None
        cold = np.zeros(n_rows, dtype=np.int32)
        x, _, flag, info = self._solve(qp, lower, cold if warm is None else warm.copy())
        iterations = int(info["iterations"])
        if flag not in _DAQP_SOLVED and warm is not None:
            x, _, flag, info = self._solve(qp, lower, cold)
            iterations += int(info["iterations"])
        x = np.asarray(x)
        if flag in _DAQP_SOLVED and np.isfinite(x).all():
            if self.warm_start:
                lam = info["lam"]
                sense = (lam != 0.0).astype(np.int32) * _DAQP_ACTIVE_UPPER
                sense[lam < 0.0] = _DAQP_ACTIVE_LOWER
                self._active[n_rows] = sense
            return SolverOutput(x, QPStatus.SOLVED, iterations, time.perf_counter() - start)
        self._active.pop(n_rows, None)  # a failed solve must not seed the next warm start
        status = QPStatus.INFEASIBLE if flag == _DAQP_INFEASIBLE else QPStatus.FAILED
        if flag == _DAQP_ITERATION_LIMIT:
            status = QPStatus.MAX_ITER
        return SolverOutput(None, status, iterations, time.perf_counter() - start)


DUAL_ACTIVE_SET_STATUS = {
    qp_dual.SOLVED: QPStatus.SOLVED,
    qp_dual.INFEASIBLE: QPStatus.INFEASIBLE,
    qp_dual.MAX_ITER: QPStatus.MAX_ITER,
    qp_dual.NOT_CONVEX: QPStatus.FAILED,
    qp_dual.ILL_CONDITIONED: QPStatus.ILL_CONDITIONED,
}
""":class:`QPStatus` of each status code of :mod:`rfmpc.qp_dual`."""


class DualActiveSetSolver:
    """The package's own compiled Goldfarb-Idnani dual active-set method (:mod:`rfmpc.qp_dual`).

    Exact and deterministic like quadprog and daqp, and one compiled call with no interface
    overhead; every solve is cold (the method starts from the unconstrained optimum).

    Args:
        max_iter: cap on active-set steps, reported as :attr:`QPStatus.MAX_ITER`.
    """

    name = "dual-active-set"

    def __init__(self, max_iter: int = 1000) -> None:
        if max_iter < 1:
            raise ConfigError(f"DualActiveSetSolver needs max_iter >= 1, got {max_iter}")
        self.max_iter = int(max_iter)

    def solve(self, qp: CondensedQP) -> SolverOutput:
        """Solve ``qp``; infeasible or failed problems give a status, never an exception."""
        start = time.perf_counter()
        x, code, steps = qp_dual.solve_dual_active_set(qp.H, qp.g, qp.C, qp.l, qp.u, self.max_iter)
        status = DUAL_ACTIVE_SET_STATUS[code]
        if status is QPStatus.SOLVED and not np.isfinite(x).all():
            status = QPStatus.FAILED
        return SolverOutput(
            x if status is QPStatus.SOLVED else None, status, steps, time.perf_counter() - start
        )


QPSolver = DaqpSolver | DualActiveSetSolver | ProxsuiteSolver | QuadprogSolver | QpsolversSolver


DEFAULT_SOLVER = "dual-active-set"
"""The solver :class:`rfmpc.mpc.RFMPC`, the stack and the environments use unless told otherwise:
the fastest of those measured by ``python -m rfmpc.bench``, and exact and bit-reproducible."""


def make_solver(name: str = DEFAULT_SOLVER, **options: float) -> QPSolver:
    """ "dual-active-set" (compiled, exact, deterministic), "daqp" (exact, deterministic), "proxsuite"
    (persistent, warm-started), "quadprog" (direct, exact, deterministic) or any qpsolvers name."""
    if name == "dual-active-set":
        return DualActiveSetSolver(**options)
    if name == "daqp":
        return DaqpSolver(**options)
    if name == "proxsuite":
        return ProxsuiteSolver(**options)
    if name == "quadprog":
        if options:
            raise ConfigError(f"QuadprogSolver takes no options, got {sorted(options)}")
        return QuadprogSolver()
    return QpsolversSolver(name, **options)
