"""RF-MPC end to end on the SRB model: standing, pose tracking, constraints, failure handling."""

import time
from dataclasses import replace

import numpy as np
import pytest
import qpsolvers

from rfmpc import so3
from rfmpc.config import SIM_POSE, SIM_TROT_WALK, ForceConstraint, Linearization
from rfmpc.errors import ShapeError
from rfmpc.mpc import RFMPC
from rfmpc.qp_sparse import first_step_forces, sparse_qp_at_operating_point
from rfmpc.reference import pose_reference
from rfmpc.robot import GRAVITY_MPS2, PANTHER
from rfmpc.solvers import QpsolversSolver, QPStatus, make_solver
from rfmpc.srb import BodyState, rk4_step

FEET = PANTHER.nominal_feet_world()
WEIGHT_N = PANTHER.mass_kg * GRAVITY_MPS2


def all_stance(config):
    return np.ones((config.horizon, 4), dtype=bool)


def simulate(mpc, state, reference, ticks, control_dt=0.01, physics_dt=0.001, feet=FEET):
    results = []
    for _ in range(ticks):
        result = mpc.update(state, feet, reference)
        results.append(result)
        for _ in range(round(control_dt / physics_dt)):
            state = rk4_step(state, result.forces_world, feet, PANTHER, physics_dt)
    return state, results


def test_standing_on_four_feet_carries_the_weight_and_stays_put():
    mpc = RFMPC(SIM_POSE)
    start = BodyState.standing(PANTHER)
    reference = pose_reference(start.p_com_world, np.eye(3), all_stance(SIM_POSE), PANTHER)
    first = mpc.update(start, FEET, reference)
    assert first.ok
    np.testing.assert_allclose(first.forces_world.sum(axis=0), [0.0, 0.0, WEIGHT_N], atol=1e-3)
    final, results = simulate(mpc, start, reference, ticks=100)  # 1 s
    assert all(r.ok for r in results)
    assert np.linalg.norm(final.p_com_world - start.p_com_world) < 1e-4
    assert np.linalg.norm(so3.log(final.R_world_from_body)) < 1e-4
    assert np.linalg.norm(final.v_com_world) < 1e-4


@pytest.mark.parametrize("linearization", [Linearization.OPERATING_POINT, Linearization.REFERENCE])
def test_pose_tracking_converges_to_a_large_commanded_pose(linearization):
    config = replace(SIM_POSE, linearization=linearization)
    mpc = RFMPC(config)
    start = BodyState.standing(PANTHER)
    target_R = so3.rot_z(0.3) @ so3.rot_y(0.4) @ so3.rot_x(-0.2)
    target_p = start.p_com_world + np.array([0.02, -0.01, 0.03])
    reference = pose_reference(target_p, target_R, all_stance(config), PANTHER)
    final, results = simulate(mpc, start, reference, ticks=150)
    assert all(r.ok for r in results)
    assert np.linalg.norm(so3.log(target_R.T @ final.R_world_from_body)) < 0.01
    assert np.linalg.norm(final.p_com_world - target_p) < 0.005


def test_forces_respect_the_friction_pyramid_and_normal_bounds():
    mpc = RFMPC(SIM_TROT_WALK)
    state = BodyState(
        p_com_world=np.array([0.0, 0.0, 0.19]),
        v_com_world=np.array([0.4, -0.3, 0.1]),
        R_world_from_body=so3.exp(np.array([0.1, -0.15, 0.3])),
        omega_body=np.array([1.0, -2.0, 0.5]),
    )
    contact = all_stance(SIM_TROT_WALK)
    contact[1:4, [0, 3]] = False  # FL and HR swing in the middle of the horizon
    reference = pose_reference([0.0, 0.0, 0.2], np.eye(3), contact, PANTHER)
    result = mpc.update(state, FEET, reference)
    assert result.ok
    plan = result.planned_forces_world
    mu = SIM_TROT_WALK.mu
    fz_max = SIM_TROT_WALK.fz_max_factor * reference.forces_world[:, :, 2]
    assert np.all(plan[~contact] == 0.0)
    tol = 1e-5
    assert np.all(np.abs(plan[..., 0]) <= mu * plan[..., 2] + tol)
    assert np.all(np.abs(plan[..., 1]) <= mu * plan[..., 2] + tol)
    assert np.all(plan[..., 2] >= -tol)
    assert np.all(plan[..., 2] <= fz_max + tol)


def random_trot_states(count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        state = BodyState(
            p_com_world=np.array([0.0, 0.0, 0.2]) + 0.02 * rng.normal(size=3),
            v_com_world=0.3 * rng.normal(size=3),
            R_world_from_body=so3.exp(0.2 * rng.normal(size=3)),
            omega_body=rng.normal(size=3),
        )
        contact = all_stance(SIM_TROT_WALK)
        swing_start = rng.integers(0, SIM_TROT_WALK.horizon)
        contact[swing_start : swing_start + 2, [0, 3]] = False
        u_op = np.abs(rng.normal(size=(4, 3))) * np.array([2.0, 2.0, 12.0])
        yield state, contact, u_op


def test_condensed_qp_agrees_with_the_authors_sparse_formulation():
    """Our eliminated, condensed QP and the sparse 24N-variable QP have the same optimum."""
    config = SIM_TROT_WALK
    mpc = RFMPC(config)
    for state, contact, u_op in random_trot_states(10, seed=3):
        reference = pose_reference([0.0, 0.0, 0.2], so3.rot_z(0.1), contact, PANTHER)
        mpc.reset(u_op)
        ours = mpc.update(state, FEET, reference)
        assert ours.ok
        problem = sparse_qp_at_operating_point(config, PANTHER, state, FEET, reference, u_op)
        z = qpsolvers.solve_problem(
            problem, solver="clarabel", tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11
        ).x
        np.testing.assert_allclose(ours.forces_world, first_step_forces(z, u_op.reshape(-1)), atol=1e-3)


@pytest.mark.parametrize("name", ["clarabel", "osqp"])
def test_qpsolvers_backends_give_the_same_forces_as_proxsuite(name):
    if name not in qpsolvers.available_solvers:
        pytest.skip(f"{name} is not installed")
    options = (
        {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
        if name == "clarabel"
        else {"eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": True, "max_iter": 100000}
    )
    proxsuite_mpc = RFMPC(SIM_TROT_WALK)
    other = RFMPC(SIM_TROT_WALK, solver=QpsolversSolver(name, **options))
    for state, contact, u_op in random_trot_states(5, seed=4):
        reference = pose_reference([0.0, 0.0, 0.2], np.eye(3), contact, PANTHER)
        proxsuite_mpc.reset(u_op)
        other.reset(u_op)
        a = proxsuite_mpc.update(state, FEET, reference)
        b = other.update(state, FEET, reference)
        assert a.ok and b.ok
        np.testing.assert_allclose(a.forces_world, b.forces_world, atol=1e-3)


def test_schemes_coincide_when_the_state_is_on_the_reference():
    """At x = x_d and u_op = u_d the two linearization points are the same point."""
    contact = all_stance(SIM_POSE)
    reference = pose_reference([0.0, 0.0, 0.2], so3.rot_y(0.3), contact, PANTHER)
    state = BodyState(np.array([0.0, 0.0, 0.2]), np.zeros(3), so3.rot_y(0.3), np.zeros(3))
    results = []
    for linearization in Linearization:
        mpc = RFMPC(replace(SIM_POSE, linearization=linearization))
        mpc.reset(reference.forces_world[0])
        results.append(mpc.update(state, FEET, reference))
    np.testing.assert_allclose(results[0].forces_world, results[1].forces_world, atol=1e-6)


def test_infeasible_problem_reports_failure_keeps_u_op_and_returns_finite_forces():
    # A minimum normal force above the maximum (3 u_d,z = 40.5 N on four legs) cannot be met.
    config = replace(SIM_POSE, fz_min_N=50.0)
    for solver in ("proxsuite", "quadprog", "clarabel", "dual-active-set"):
        mpc = RFMPC(config, solver=solver)
        u_op_before = mpc.u_op
        reference = pose_reference([0.0, 0.0, 0.2], np.eye(3), all_stance(config), PANTHER)
        result = mpc.update(BodyState.standing(PANTHER), FEET, reference)
        assert not result.ok
        assert result.status in (QPStatus.INFEASIBLE, QPStatus.FAILED, QPStatus.MAX_ITER)
        assert np.isfinite(result.forces_world).all()
        assert np.isfinite(result.planned_forces_world).all()
        np.testing.assert_array_equal(mpc.u_op, u_op_before)
        np.testing.assert_array_equal(result.forces_world, u_op_before)  # documented fallback: hold u_op


def test_zero_friction_with_a_lateral_reference_is_feasible_and_uses_no_lateral_force():
    """The pyramid with mu = 0 still admits u = (0, 0, u_z): feasible, but no lateral push."""
    config = replace(SIM_POSE, mu=0.0)
    mpc = RFMPC(config)
    reference = pose_reference([0.0, 0.1, 0.2], np.eye(3), all_stance(config), PANTHER)
    result = mpc.update(BodyState.standing(PANTHER), FEET, reference)
    assert result.ok
    assert np.abs(result.planned_forces_world[..., :2]).max() < 1e-5


def test_non_finite_state_is_an_invalid_input_not_a_crash():
    mpc = RFMPC(SIM_POSE)
    reference = pose_reference([0.0, 0.0, 0.2], np.eye(3), all_stance(SIM_POSE), PANTHER)
    bad = BodyState(np.array([0.0, np.nan, 0.2]), np.zeros(3), np.eye(3), np.zeros(3))
    before = mpc.u_op
    result = mpc.update(bad, FEET, reference)
    assert result.status is QPStatus.INVALID_INPUT
    assert np.isfinite(result.forces_world).all()
    np.testing.assert_array_equal(mpc.u_op, before)


def test_fallback_zeroes_swing_legs_and_gives_new_stance_legs_their_reference_force():
    mpc = RFMPC(SIM_POSE)
    mpc.reset(np.array([[0, 0, 20.0], [0, 0, 0.0], [0, 0, 20.0], [0, 0, 0.0]]))
    contact = all_stance(SIM_POSE)
    contact[:, 2] = False  # HL swings now
    reference = pose_reference([0.0, 0.0, 0.2], np.eye(3), contact, PANTHER)
    bad = BodyState(np.array([np.inf, 0.0, 0.2]), np.zeros(3), np.eye(3), np.zeros(3))
    forces = mpc.update(bad, FEET, reference).forces_world
    np.testing.assert_array_equal(forces[0], [0, 0, 20.0])  # held
    np.testing.assert_array_equal(forces[2], [0, 0, 0])  # swing
    np.testing.assert_allclose(forces[1], reference.forces_world[0, 1])  # no held force: reference


def test_wrong_shapes_raise_a_clear_error():
    mpc = RFMPC(SIM_POSE)
    reference = pose_reference([0.0, 0.0, 0.2], np.eye(3), all_stance(SIM_POSE), PANTHER)
    with pytest.raises(ShapeError, match="p_feet_world"):
        mpc.update(BodyState.standing(PANTHER), FEET[:3], reference)
    short = pose_reference([0.0, 0.0, 0.2], np.eye(3), np.ones((3, 4), bool), PANTHER)
    with pytest.raises(ShapeError, match="reference"):
        mpc.update(BodyState.standing(PANTHER), FEET, short)


def test_box_constraint_mode_allows_pulling_within_the_box():
    config = replace(SIM_POSE, force_constraint=ForceConstraint.BOX, force_box_N=50.0)
    mpc = RFMPC(config)
    state = BodyState(np.array([0.0, 0.0, 0.2]), np.zeros(3), np.eye(3), np.array([0.0, 6.0, 0.0]))
    reference = pose_reference([0.0, 0.0, 0.2], np.eye(3), all_stance(config), PANTHER)
    result = mpc.update(state, FEET, reference)
    assert result.ok
    assert np.abs(result.planned_forces_world).max() <= 50.0 + 1e-5
    assert result.planned_forces_world[..., 2].min() < 0.0  # a fast spin is braked by pulling


def test_predicted_states_follow_the_linear_model():
    mpc = RFMPC(SIM_POSE)
    state = BodyState(np.array([0.0, 0.0, 0.21]), np.array([0.1, 0, 0]), so3.rot_x(0.1), np.zeros(3))
    reference = pose_reference([0.0, 0.0, 0.2], np.eye(3), all_stance(SIM_POSE), PANTHER)
    result = mpc.update(state, FEET, reference)
    predicted = result.predicted_states
    assert predicted.shape == (SIM_POSE.horizon, 12)
    # xi_1 of the first step: (I - dt/2 hat(omega_op)) 0 + dt omega_0 = 0 since omega_0 = 0
    np.testing.assert_allclose(predicted[0, 6:9], 0.0, atol=1e-12)
    rotations = result.predicted_rotations()
    assert rotations.shape == (SIM_POSE.horizon, 3, 3)
    # the prediction moves toward the reference
    assert np.linalg.norm(so3.log(so3.project_to_so3(rotations[-1]))) < np.linalg.norm(
        so3.log(so3.rot_x(0.1))
    )


@pytest.mark.parametrize("solver", ["quadprog", "proxsuite", "dual-active-set"])
def test_a_problem_that_overflows_is_reported_failed_and_leaves_u_op(solver):
    """Weights of 1e300 overflow H: whatever the solver returns, the tick is not "solved"."""
    config = replace(SIM_POSE, q=(1e300,) * 12, q_terminal=(1e300,) * 12)
    mpc = RFMPC(config, solver=solver)
    before = mpc.u_op.copy()
    reference = pose_reference([0, 0, 0.25], np.eye(3), np.ones((config.horizon, 4), bool), PANTHER)
    result = mpc.update(BodyState.standing(PANTHER), PANTHER.nominal_feet_world(), reference)
    assert not result.ok and np.isfinite(result.forces_world).all()
    np.testing.assert_array_equal(mpc.u_op, before)


def _pose_problem(config):
    reference = pose_reference([0, 0, 0.25], so3.rot_y(0.1), all_stance(config), PANTHER)
    return BodyState.standing(PANTHER), FEET, reference


@pytest.mark.parametrize("solver", ["dual-active-set", "proxsuite", "daqp"])
def test_an_ill_conditioned_hessian_is_flagged_before_the_solve_and_leaves_u_op(solver):
    """Force weights 1e-9 of Table II's give cond(H) of about 1e13: refused, the fallback held."""
    config = replace(SIM_POSE, r=tuple(1e-9 * r for r in SIM_POSE.r))
    mpc = RFMPC(config, solver=solver)
    u_op = np.array([[0.0, 0.0, 12.0], [0.0, 0.0, 14.0], [0.0, 0.0, 13.0], [0.0, 0.0, 15.0]])
    mpc.reset(u_op)
    result = mpc.update(*_pose_problem(config))
    assert result.status is QPStatus.ILL_CONDITIONED and not result.ok
    np.testing.assert_array_equal(mpc.u_op, u_op)
    np.testing.assert_array_equal(result.forces_world, u_op)  # all legs in stance: u_op held
    well_posed = RFMPC(SIM_POSE, solver=solver)
    assert well_posed.update(*_pose_problem(SIM_POSE)).ok


class _SlowSolver:
    """A solver that takes ``delay_s`` longer than proxsuite (an injected stall)."""

    name = "slow"

    def __init__(self, delay_s: float) -> None:
        self.delay_s, self._inner = delay_s, make_solver("proxsuite")

    def solve(self, qp):
        time.sleep(self.delay_s)
        return self._inner.solve(qp)


def test_a_solution_found_after_the_time_budget_is_discarded_and_leaves_u_op():
    slow = RFMPC(SIM_POSE, solver=_SlowSolver(0.005))
    slow.time_budget_s = 0.002
    before = slow.u_op
    late = slow.update(*_pose_problem(SIM_POSE))
    assert late.status is QPStatus.LATE and late.total_time_s > 0.005
    np.testing.assert_array_equal(slow.u_op, before)
    np.testing.assert_array_equal(late.forces_world, before)
    slow.time_budget_s = None  # no budget: the same slow solve counts
    assert slow.update(*_pose_problem(SIM_POSE)).ok and not np.array_equal(slow.u_op, before)
    fused = RFMPC(SIM_POSE)  # one compiled call: its own time is compared
    assert fused.fused
    fused.time_budget_s = 1e-9
    before = fused.u_op
    result = fused.update(*_pose_problem(SIM_POSE))
    assert result.status is QPStatus.LATE
    np.testing.assert_array_equal(fused.u_op, before)
    fused.time_budget_s = 1.0
    assert fused.update(*_pose_problem(SIM_POSE)).ok
