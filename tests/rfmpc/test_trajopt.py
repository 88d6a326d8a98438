"""The twist-jump trajectory optimisation: geometry, constraints of the optimum, the reference."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rfmpc import so3
from rfmpc.euler import euler_rate_matrix, euler_zyx_from_rotation, inverse_condition_number
from rfmpc.robot import PANTHER
from rfmpc.trajopt import (
    LANDING_ROTATION,
    TwistJumpContacts,
    TwistJumpSpec,
    initial_configuration,
    reference_trajectory,
    solve_twist_jump,
    terrain_clearance,
)

CACHE = Path(__file__).parents[2] / "experiments" / "data" / "twist_jump_45deg.json"


def test_initial_configuration_stands_parallel_to_the_slope_with_feet_on_it():
    for degrees in (45.0, 53.6):
        spec = dataclasses.replace(TwistJumpSpec(), slope_rad=np.deg2rad(degrees))
        state, feet = initial_configuration(spec)
        np.testing.assert_allclose(terrain_clearance(feet, spec), 0.0, atol=1e-12)
        np.testing.assert_allclose(state.R_world_from_body[:, 2], spec.slope_normal, atol=1e-12)
        assert terrain_clearance(state.p_com_world, spec)[0] == pytest.approx(PANTHER.nominal_height_m)
    # a different slope perturbs orientation and feet, not the CoM
    a, _ = initial_configuration(TwistJumpSpec())
    b, _ = initial_configuration(dataclasses.replace(TwistJumpSpec(), slope_rad=np.deg2rad(53.6)))
    np.testing.assert_allclose(a.p_com_world, b.p_com_world)


def test_contact_sequence_four_legs_then_hind_then_flight():
    contacts = TwistJumpContacts(TwistJumpSpec())
    np.testing.assert_array_equal(contacts.in_stance(0.05), [True, True, True, True])
    np.testing.assert_array_equal(contacts.in_stance(0.15), [False, False, True, True])
    np.testing.assert_array_equal(contacts.in_stance(0.3), [False, False, False, False])
    np.testing.assert_array_equal(contacts.contact_schedule(0.09, 3, 0.01)[:, 0], [True, False, False])


@pytest.fixture(scope="module")
def solution():
    return solve_twist_jump(TwistJumpSpec())


def test_optimum_respects_friction_and_force_bounds_in_the_slope_frame(solution):
    spec = TwistJumpSpec()
    assert solution.success
    forces = solution.forces_world
    normal = spec.slope_normal
    tangent = so3.rot_y(-spec.slope_rad) @ np.array([1.0, 0.0, 0.0])
    u_n = forces @ normal
    assert np.all(u_n >= -1e-6) and np.all(u_n <= spec.max_normal_force_N + 1e-6)
    assert np.all(np.abs(forces @ tangent) <= spec.mu * u_n + 1e-6)
    assert np.all(np.abs(forces[..., 1]) <= spec.mu * u_n + 1e-6)
    np.testing.assert_array_equal(forces[1, :2], 0.0)  # front legs are off the slope in phase 2


def test_optimum_matches_the_committed_cache(solution):
    cached = np.asarray(json.loads(CACHE.read_text())["forces_world"])
    np.testing.assert_allclose(solution.forces_world, cached, atol=0.05)


def test_reference_is_a_backflip_through_the_euler_singularity_that_lands_upright(solution):
    spec = TwistJumpSpec()
    reference = reference_trajectory(spec, solution.forces_world)
    kappa = [inverse_condition_number(euler_rate_matrix(euler_zyx_from_rotation(r))) for r in reference.R]
    assert min(kappa) < 0.1
    landing_error = np.linalg.norm(so3.log(LANDING_ROTATION.T @ reference.R[-1]))
    assert landing_error < 0.3
    assert terrain_clearance(reference.p, spec).min() > 0.05
    assert reference.p[-1, 0] < -0.1  # off the slope, over the level ground
