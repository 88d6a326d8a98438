"""The QP backends on real MPC problems: exactness and bit-reproducibility of quadprog and daqp."""

from dataclasses import replace

import numpy as np
import pytest

from rfmpc.bench import trot_operating_points
from rfmpc.config import SIM_TROT_WALK
from rfmpc.errors import ConfigError
from rfmpc.mpc import RFMPC
from rfmpc.solvers import DaqpSolver, QpsolversSolver, QPStatus, QuadprogSolver, make_solver


class _Recorder:
    """A solver that keeps every QP it is given (and solves it with proxsuite)."""

    def __init__(self) -> None:
        self.problems = []
        self._solver = make_solver("proxsuite")

    def solve(self, qp):
        self.problems.append(qp)
        return self._solver.solve(qp)


@pytest.fixture(scope="module")
def trot_qps():
    """Condensed QPs of 40 closed-loop trot ticks (two- and four-leg stance)."""
    recorder = _Recorder()
    mpc = RFMPC(SIM_TROT_WALK, solver=recorder)
    for point in trot_operating_points(SIM_TROT_WALK, 40):
        mpc.reset(point.u_op)
        mpc.update(point.state, point.p_feet_world, point.reference)
    assert len({qp.n_stance for qp in recorder.problems}) >= 3  # several contact patterns
    return recorder.problems


def _moved(array: np.ndarray, offset_doubles: int) -> np.ndarray:
    """A copy of ``array`` starting ``offset_doubles`` doubles past a 64-byte boundary."""
    raw = np.empty(array.nbytes + 128, dtype=np.uint8)
    start = (-raw.ctypes.data) % 64 + 8 * offset_doubles
    moved = raw[start : start + array.nbytes].view(array.dtype).reshape(array.shape)
    moved[...] = array
    return moved


def test_quadprog_matches_a_tight_interior_point_solution(trot_qps):
    tight = QpsolversSolver("clarabel", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    for qp in trot_qps:
        exact, reference = QuadprogSolver().solve(qp), tight.solve(qp)
        assert exact.status is QPStatus.SOLVED and exact.iterations >= 1
        np.testing.assert_allclose(exact.x, reference.x, atol=1e-6)  # forces [N]
        constraint = qp.C @ exact.x
        assert (constraint >= qp.l - 1e-9).all() and (constraint <= qp.u + 1e-9).all()
        cost_exact, cost_reference = (0.5 * x @ qp.H @ x + qp.g @ x for x in (exact.x, reference.x))
        assert cost_exact <= cost_reference + 1e-9 * abs(cost_reference)


def test_quadprog_gives_the_same_bits_wherever_the_data_lie(trot_qps):
    solver = QuadprogSolver()
    for qp in trot_qps[:15]:
        first = solver.solve(qp).x
        for offset in range(1, 4):
            moved = replace(qp, H=_moved(qp.H, offset), g=_moved(qp.g, offset), C=_moved(qp.C, offset))
            assert np.array_equal(solver.solve(moved).x, first)


def test_make_solver_knows_quadprog_and_rejects_options():
    assert isinstance(make_solver("quadprog"), QuadprogSolver)
    with pytest.raises(ConfigError, match="no options"):
        make_solver("quadprog", eps_abs=1e-6)


def test_one_quadprog_solver_keeps_problems_with_different_constraints_apart(trot_qps):
    """Its cache of constraint matrices follows the matrix given, not just the problem size."""
    shared = QuadprogSolver()
    for qp in trot_qps[:10]:
        tighter = qp.C.copy()
        tighter[tighter < -0.1] *= 0.05  # friction pyramid rows: -mu -> -mu / 20
        for problem in (qp, replace(qp, C=tighter), qp):
            assert np.array_equal(shared.solve(problem).x, QuadprogSolver().solve(problem).x)
        assert not np.array_equal(shared.solve(replace(qp, C=tighter)).x, shared.solve(qp).x)


@pytest.mark.parametrize("warm_start", [False, True])
def test_daqp_matches_quadprog_on_the_trot(trot_qps, warm_start):
    solver = DaqpSolver(warm_start=warm_start)
    for qp in trot_qps:
        result = solver.solve(qp)
        assert result.status is QPStatus.SOLVED
        np.testing.assert_allclose(result.x, QuadprogSolver().solve(qp).x, atol=1e-9)  # forces [N]


def test_daqp_gives_the_same_bits_wherever_the_data_lie(trot_qps):
    first = [DaqpSolver(warm_start=False).solve(qp).x for qp in trot_qps[:15]]
    for offset in range(1, 4):
        moved = DaqpSolver(warm_start=False)
        for qp, expected in zip(trot_qps[:15], first):
            shifted = replace(qp, H=_moved(qp.H, offset), g=_moved(qp.g, offset), C=_moved(qp.C, offset))
            assert np.array_equal(moved.solve(shifted).x, expected)


def test_warm_started_daqp_repeats_itself_on_the_same_sequence(trot_qps):
    """The warm start depends on the history, so two solvers fed one sequence agree bit for bit."""
    first, second = DaqpSolver(), DaqpSolver()
    for qp in trot_qps:
        a, b = first.solve(qp), second.solve(qp)
        assert a.status is QPStatus.SOLVED and np.array_equal(a.x, b.x)


def test_daqp_reports_infeasible_problems(trot_qps):
    qp = trot_qps[0]
    crossed = qp.l.copy()
    crossed[4] = qp.u[4] + 1.0  # fz_min above fz_max on one leg-step
    assert DaqpSolver().solve(replace(qp, l=crossed)).status is QPStatus.INFEASIBLE
    pushed = qp.u.copy()
    pushed[4] = -1.0  # u_z <= -1 N with |u_x| <= mu u_z: no force satisfies both
    result = DaqpSolver().solve(replace(qp, u=pushed))
    assert result.status is QPStatus.INFEASIBLE and result.x is None


def test_make_solver_builds_daqp_with_its_options():
    solver = make_solver("daqp", warm_start=False, primal_tol=1e-8)
    assert isinstance(solver, DaqpSolver) and not solver.warm_start and solver.primal_tol == 1e-8
    with pytest.raises(ConfigError, match="primal_tol"):
        make_solver("daqp", primal_tol=0.0)
