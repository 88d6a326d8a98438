"""The compiled RF-MPC update against its numpy oracle: logarithm, eq. 26's model, the condensed QP."""

from dataclasses import replace

import numpy as np
import pytest

from rfmpc import jit, qp_kernels, so3
from rfmpc.bench import trot_operating_points
from rfmpc.config import SIM_BOUND, SIM_TROT_WALK, ForceConstraint
from rfmpc.linearize import AffineModelWorkspace
from rfmpc.mpc import RFMPC
from rfmpc.robot import PANTHER


def random_rotation(rng, angle=None):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return so3.exp(axis * (rng.uniform(0.0, np.pi) if angle is None else angle))


@pytest.mark.parametrize(
    "angle", [None, 0.0, 1e-9, 1e-5, 0.5, np.pi - 1e-2, np.pi - 1e-4, np.pi - 1e-7, np.pi]
)
def test_rotation_log_follows_so3_log_on_every_branch(angle):
    rng = np.random.default_rng(3)
    out = np.empty(3)
    for _ in range(50):
        rotation = random_rotation(rng, angle)
        qp_kernels.rotation_log(rotation, out)
        np.testing.assert_allclose(out, so3.log(rotation), rtol=0.0, atol=1e-12)


def test_affine_model_equals_the_numpy_workspace():
    rng = np.random.default_rng(4)
    numpy_model = AffineModelWorkspace(PANTHER.mass_kg, PANTHER.inertia_matrix, 0.025)
    compiled = AffineModelWorkspace(PANTHER.mass_kg, PANTHER.inertia_matrix, 0.025)
    for _ in range(50):
        args = (random_rotation(rng), rng.normal(size=3), rng.normal(size=3), rng.normal(size=(4, 3)) * 20,
                rng.normal(size=(4, 3)))  # fmt: skip
        a, b, d = numpy_model.update(*args)
        qp_kernels.affine_model(*args, compiled.mass, compiled.inertia, compiled.dt_inertia_inv, compiled.dt,
                                compiled.gravity_dt, compiled.A, compiled.B, compiled.d)  # fmt: skip
        for expected, actual in ((a, compiled.A), (b, compiled.B), (d, compiled.d)):
            np.testing.assert_allclose(
                actual, expected, rtol=0.0, atol=1e-13 * max(1.0, np.abs(expected).max())
            )


def _pair(config, solver):
    with jit.kernels("numpy"):
        oracle = RFMPC(config, PANTHER, solver=solver)
    with jit.kernels("numba"):
        compiled = RFMPC(config, PANTHER, solver=solver)
    return oracle, compiled


@pytest.mark.parametrize("horizon", [6, 10])
@pytest.mark.parametrize("solver", ["daqp", "quadprog", "dual-active-set"])
def test_compiled_update_gives_the_oracles_forces_on_the_benchmark_trot(horizon, solver):
    """The 300 operating points of ``rfmpc.bench``: same QP to rounding, same forces within 1e-9 N.

    With the dual active-set solver the compiled update is one fused call (build and solve)."""
    config = replace(SIM_TROT_WALK, horizon=horizon)
    oracle, compiled = _pair(config, solver)
    assert compiled._fused == (solver == "dual-active-set") and not oracle._fused
    for point in trot_operating_points(config, 300):
        for mpc in (oracle, compiled):
            mpc.reset(point.u_op)
        expected, _ = oracle._build(point.state, point.p_feet_world, point.reference)
        actual, _ = compiled._build(point.state, point.p_feet_world, point.reference)
        np.testing.assert_array_equal(actual.force_index, expected.force_index)
        for name in ("H", "g", "prediction", "free_response", "l", "u"):
            want, got = getattr(expected, name), getattr(actual, name)
            np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12 * max(1.0, np.abs(want).max()))
        np.testing.assert_array_equal(actual.C, expected.C)
        results = [mpc.update(point.state, point.p_feet_world, point.reference) for mpc in (oracle, compiled)]
        assert all(result.ok for result in results)
        np.testing.assert_allclose(results[1].forces_world, results[0].forces_world, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(results[1].predicted_states, results[0].predicted_states, atol=1e-9)


@pytest.mark.parametrize("force_constraint", [ForceConstraint.PYRAMID, ForceConstraint.BOX])
def test_compiled_update_eliminates_the_same_leg_steps_in_a_bound(force_constraint):
    """Bounding stances start with a zero reference force: pyramid mode drops those leg-steps."""
    config = replace(SIM_BOUND, force_constraint=force_constraint)
    oracle, compiled = _pair(config, "quadprog")
    point = trot_operating_points(config, 1)[0]
    reference = point.reference
    forces = reference.forces_world.copy()
    forces[0, :2] = 0.0  # front pair: stance with no desired force yet
    contact = reference.contact.copy()
    contact[:, 2:] = False  # hind pair in flight
    reference = replace(reference, forces_world=forces, contact=contact)
    expected, _ = oracle._build(point.state, point.p_feet_world, reference)
    actual, _ = compiled._build(point.state, point.p_feet_world, reference)
    np.testing.assert_array_equal(actual.force_index, expected.force_index)
    np.testing.assert_allclose(actual.H, expected.H, rtol=0.0, atol=1e-12 * np.abs(expected.H).max())
    np.testing.assert_array_equal(actual.u, expected.u)
    if force_constraint is ForceConstraint.PYRAMID:
        assert actual.n_stance == 2 * config.horizon - 2
    else:
        assert actual.n_stance == 2 * config.horizon
    oracle, fused = _pair(config, "dual-active-set")
    results = []
    for mpc in (oracle, fused):
        mpc.reset(point.u_op)
        results.append(mpc.update(point.state, point.p_feet_world, reference))
    assert all(result.ok for result in results)
    np.testing.assert_allclose(results[1].planned_forces_world, results[0].planned_forces_world, atol=1e-9)
    np.testing.assert_allclose(results[1].predicted_states, results[0].predicted_states, atol=1e-9)
