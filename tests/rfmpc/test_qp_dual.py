"""The compiled Goldfarb-Idnani solver against quadprog on MPC and random QPs, and its failure modes."""

from dataclasses import replace

import numpy as np
import pytest
import quadprog

from rfmpc import qp_dual
from rfmpc.bench import trot_operating_points
from rfmpc.config import SIM_TROT_WALK
from rfmpc.errors import ConfigError
from rfmpc.mpc import RFMPC
from rfmpc.qp import INFINITE_BOUND, CondensedQP
from rfmpc.solvers import DualActiveSetSolver, QPStatus, QuadprogSolver, make_solver


def solve(H, g, C, lower, upper, max_iter=1000):
    return qp_dual.solve_dual_active_set(H, g, C, lower, upper, max_iter)


def quadprog_reference(H, g, C, lower, upper):
    has_upper, has_lower = upper < INFINITE_BOUND, lower > -INFINITE_BOUND
    constraints = np.vstack([-C[has_upper], C[has_lower]]).T
    bounds = np.concatenate([-upper[has_upper], lower[has_lower]])
    return quadprog.solve_qp(H, -g, constraints, bounds, 0)[0]


@pytest.mark.parametrize("horizon", [6, 10])
def test_it_finds_quadprogs_optimum_on_the_benchmark_trot(horizon):
    config = replace(SIM_TROT_WALK, horizon=horizon)
    mpc = RFMPC(config, solver="quadprog")
    solver = DualActiveSetSolver()
    steps = []
    for point in trot_operating_points(config, 300):
        mpc.reset(point.u_op)
        qp, _ = mpc._build(point.state, point.p_feet_world, point.reference)
        result = solver.solve(qp)
        assert result.status is QPStatus.SOLVED
        np.testing.assert_allclose(result.x, QuadprogSolver().solve(qp).x, rtol=0.0, atol=1e-9)  # [N]
        steps.append(result.iterations)
    assert max(steps) >= 3  # the trot's QPs do end with active constraints


def random_problem(rng, n, m):
    """A strictly convex QP with two-sided, one-sided and absent bounds around a feasible point."""
    a = rng.normal(size=(n, n))
    H = a @ a.T + 0.1 * np.eye(n)
    g = rng.normal(size=n) * 10
    C = rng.normal(size=(m, n))
    feasible = C @ rng.normal(size=n)
    lower = feasible - rng.uniform(0.0, 1.0, size=m)
    upper = feasible + rng.uniform(0.0, 1.0, size=m)
    lower[rng.random(m) < 0.3] = -INFINITE_BOUND
    upper[rng.random(m) < 0.3] = INFINITE_BOUND
    return H, g, C, lower, upper


@pytest.mark.parametrize("seed", range(20))
def test_it_finds_quadprogs_optimum_on_random_problems(seed):
    rng = np.random.default_rng(seed)
    problem = random_problem(rng, n=int(rng.integers(2, 30)), m=int(rng.integers(1, 60)))
    x, status, _ = solve(*problem)
    assert status == qp_dual.SOLVED
    np.testing.assert_allclose(x, quadprog_reference(*problem), rtol=1e-8, atol=1e-8)
    _, _, C, lower, upper = problem
    assert (C @ x >= lower - 1e-8).all() and (C @ x <= upper + 1e-8).all()


def test_duplicated_and_dependent_constraints_do_not_trouble_it():
    rng = np.random.default_rng(7)
    H, g, C, lower, upper = random_problem(rng, n=6, m=8)
    C = np.vstack([C, C[:3], 2.0 * C[:3]])  # the same constraints again, and scaled
    lower, upper = (
        np.concatenate([lower, lower[:3], 2 * lower[:3]]),
        np.concatenate([upper, upper[:3], 2 * upper[:3]]),
    )
    x, status, _ = solve(H, g, C, lower, upper)
    assert status == qp_dual.SOLVED
    np.testing.assert_allclose(x, quadprog_reference(H, g, C[:8], lower[:8], upper[:8]), atol=1e-8)


def test_infeasible_problems_are_reported():
    H, g = np.eye(2), np.zeros(2)
    crossed = solve(H, g, np.eye(2), np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    contradictory = solve(H, g, np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([1.0, -INFINITE_BOUND]),
                          np.array([INFINITE_BOUND, 0.0]))  # fmt: skip
    assert crossed[1] == qp_dual.INFEASIBLE and contradictory[1] == qp_dual.INFEASIBLE
    qp_error = DualActiveSetSolver().solve(
        _condensed(H, g, np.eye(2), np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    )
    assert qp_error.status is QPStatus.INFEASIBLE and qp_error.x is None


def test_a_non_convex_problem_and_the_step_cap_are_reported():
    indefinite = solve(np.diag([1.0, -1.0]), np.zeros(2), np.eye(2), -np.ones(2), np.ones(2))
    assert indefinite[1] == qp_dual.NOT_CONVEX
    rng = np.random.default_rng(3)
    problem = random_problem(rng, n=10, m=40)
    _, status, steps = solve(*problem)
    assert status == qp_dual.SOLVED and steps > 1
    capped = solve(*problem, max_iter=steps - 1)
    assert capped[1] == qp_dual.MAX_ITER
    assert DualActiveSetSolver(max_iter=steps - 1).solve(_condensed(*problem)).status is QPStatus.MAX_ITER


def test_the_same_data_give_the_same_bits_wherever_they_lie():
    rng = np.random.default_rng(11)
    H, g, C, lower, upper = random_problem(rng, n=40, m=80)
    first = solve(H, g, C, lower, upper)[0]
    for offset in range(1, 4):
        moved = [np.concatenate([np.zeros(offset), a.ravel()])[offset:].reshape(a.shape) for a in (H, g, C)]
        assert np.array_equal(solve(*moved, lower, upper)[0], first)


def test_make_solver_builds_it_and_checks_its_option():
    assert isinstance(make_solver("dual-active-set"), DualActiveSetSolver)
    with pytest.raises(ConfigError, match="max_iter"):
        make_solver("dual-active-set", max_iter=0)


def _condensed(H, g, C, lower, upper):
    n = H.shape[0]
    return CondensedQP(H, g, C, lower, upper, np.arange(n), np.zeros((0, n)), np.zeros(0), n // 3)


def test_the_condition_estimate_is_close_below_the_true_one_and_flags_ill_conditioned_problems():
    rng = np.random.default_rng(5)
    n = 30
    rotation, _ = np.linalg.qr(rng.standard_normal((n, n)))
    for exponent in (0, 4, 8, 10, 13, 14):
        H = rotation @ np.diag(np.logspace(0, exponent, n)) @ rotation.T
        H = 0.5 * (H + H.T)
        exact = np.linalg.cond(H, 1)
        estimate = qp_dual.condition_estimate(H)
        if exponent <= 10:
            assert exact / 3.0 <= estimate <= exact * (1.0 + 1e-6)
            assert qp_dual.hessian_check(H) == qp_dual.SOLVED
        else:  # flagged, and nothing is solved: no step is taken
            assert qp_dual.hessian_check(H) in (qp_dual.ILL_CONDITIONED, qp_dual.NOT_CONVEX)
            _, status, steps = solve(H, np.ones(n), np.eye(n), -np.ones(n), np.ones(n))
            assert status in (qp_dual.ILL_CONDITIONED, qp_dual.NOT_CONVEX) and steps == 0
    singular = np.diag([1.0, 1.0, 0.0])
    assert qp_dual.hessian_check(singular) == qp_dual.NOT_CONVEX
    assert qp_dual.condition_estimate(singular) == np.inf
    ill = np.diag([1.0, 1e-13])
    assert qp_dual.hessian_check(ill) == qp_dual.ILL_CONDITIONED
    output = DualActiveSetSolver().solve(_condensed(ill, np.zeros(2), np.eye(2), -np.ones(2), np.ones(2)))
    assert output.status is QPStatus.ILL_CONDITIONED and output.x is None


def test_a_problem_without_variables_is_solved_and_well_conditioned():
    empty = np.zeros((0, 0))
    assert qp_dual.hessian_check(empty) == qp_dual.SOLVED and qp_dual.condition_estimate(empty) == 1.0
    x, status, steps = solve(empty, np.zeros(0), np.zeros((0, 0)), np.zeros(0), np.zeros(0))
    assert status == qp_dual.SOLVED and x.shape == (0,) and steps == 0
