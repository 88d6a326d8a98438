"""The backflip plan: the cached solutions are solutions of the problem they claim to solve."""

import math

import numpy as np
import pytest

from rfmpc.backflip import (
    CACHED_STAGES_MM,
    BackflipSpec,
    cached_plan,
    hip_positions,
    initial_pose,
    pair_torque,
    plan_residual,
    sagittal_leg_angles,
)
from rfmpc.errors import ConfigError
from rfmpc.robot import GRAVITY_MPS2, PANTHER


@pytest.mark.parametrize("stage_mm", CACHED_STAGES_MM)
def test_every_cached_plan_satisfies_its_constraints(stage_mm):
    plan, spec = cached_plan(stage_mm), BackflipSpec(stage_m=stage_mm / 1000)
    assert plan.status == "Solve_Succeeded" and plan.variables == 10 * spec.n_knots + 3
    assert plan_residual(plan) < 1e-8  # the collocated dynamics hold
    p0, theta0, front, hind = initial_pose(spec.stage_m)
    np.testing.assert_allclose(plan.states[0], [*p0, theta0, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(plan.front_foot, front) and np.testing.assert_allclose(plan.hind_foot, hind)
    phase = spec.phase_of_knot()
    front_on = np.arange(spec.n_knots) < spec.knots[0] - 1
    hind_on = np.arange(spec.n_knots) < spec.knots[0] + spec.knots[1] - 2
    assert np.abs(plan.forces[~front_on, :2]).max() < 1e-9 and np.abs(plan.forces[~hind_on, 2:]).max() < 1e-9
    for on, columns, foot in (
        (front_on, slice(0, 2), plan.front_foot),
        (hind_on, slice(2, 4), plan.hind_foot),
    ):
        fx, fz = plan.forces[on, columns].T
        assert (fz >= -1e-7).all() and (fz <= spec.max_pair_force_N + 1e-6).all()
        assert (np.abs(fx) <= spec.friction * fz + 1e-6).all()
        for state in plan.states[on]:
            hip = hip_positions(state[:2], state[2])[0 if foot is plan.front_foot else 1]
            assert spec.reach_m[0] - 1e-6 <= np.linalg.norm(hip - foot) <= spec.reach_m[1] + 1e-6
    end = plan.states[-1]
    assert abs(end[2] + math.pi) <= spec.landing_pitch_tolerance_rad + 1e-6  # upside down
    assert spec.landing_height_m[0] - 1e-6 <= end[1] <= spec.landing_height_m[1] + 1e-6
    assert phase[-1] == 2 and plan.phase_end_s[-1] == pytest.approx(plan.t[-1])


def test_the_80_mm_plan_passes_upright_in_the_hind_stance():
    plan = cached_plan(80)
    t = np.linspace(0.0, plan.t[-1], 2001)
    theta = plan.sample(t)[0][:, 2]
    upright = t[np.argmax(theta <= -0.5 * math.pi)]
    assert plan.phase_end_s[0] < upright < plan.phase_end_s[1]  # measured 0.44 s (paper: about 0.3 s)
    # the pitch turns one way (log(R)_y monotonic), but for a 4e-6 rad nose-down wobble in the first
    # 20 ms (measured)
    assert np.all(np.diff(theta) <= 1e-5) and np.all(np.diff(theta[t > 0.05]) < 0.0)


def test_sampling_reproduces_the_knots_and_the_dynamics_between_them():
    plan = cached_plan(80)
    states, forces = plan.sample(plan.t)
    np.testing.assert_allclose(states, plan.states, atol=1e-12)
    np.testing.assert_allclose(forces, plan.forces, atol=1e-12)
    # between knots: the velocity is the derivative of the sampled position (the quadratic)
    t = np.linspace(0.01, plan.t[-1] - 0.01, 200)
    h = 1e-6
    ahead, behind = plan.sample(t + h)[0], plan.sample(t - h)[0]
    np.testing.assert_allclose((ahead[:, :3] - behind[:, :3]) / (2 * h), plan.sample(t)[0][:, 3:], atol=1e-6)


def test_pair_torque_is_r_cross_f_about_y():
    r = np.array([0.1, -0.2])  # foot relative to CoM (x, z)
    f = np.array([3.0, 5.0])
    expected = np.cross(np.array([r[0], 0.0, r[1]]), np.array([f[0], 0.0, f[1]]))[1]
    assert pair_torque(np.zeros(2), r, f[None])[0] == pytest.approx(expected)


def test_a_fresh_solve_reproduces_the_cache():
    pytest.importorskip("casadi")
    from rfmpc.backflip_trajopt import solve_backflip

    plan = solve_backflip(BackflipSpec(stage_m=0.08))
    cached = cached_plan(80)
    assert plan.status == "Solve_Succeeded"
    np.testing.assert_allclose(plan.states, cached.states, atol=1e-6)
    np.testing.assert_allclose(plan.forces, cached.forces, atol=1e-4)


def test_uncached_heights_and_bad_specs_are_refused():
    with pytest.raises(ConfigError, match="no cached backflip plan"):
        cached_plan(90)
    with pytest.raises(ConfigError, match="stage_m"):
        BackflipSpec(stage_m=0.5)
    with pytest.raises(ConfigError, match="knots"):
        BackflipSpec(knots=(1, 10, 10))


def test_the_initial_pose_stands_both_pairs_at_the_nominal_hip_height():
    p, theta, front, hind = initial_pose(0.08)
    front_hip, hind_hip = hip_positions(p, theta)
    assert front_hip[1] - front[1] == pytest.approx(PANTHER.nominal_height_m)
    assert hind_hip[1] - hind[1] == pytest.approx(PANTHER.nominal_height_m)
    assert front_hip[0] == pytest.approx(front[0]) and GRAVITY_MPS2 > 0


def test_the_contact_plan_and_the_reference_follow_the_plan():
    from rfmpc.backflip import BackflipContacts, BackflipReference, body_state_at, feet_world

    plan = cached_plan(80)
    contacts, reference = BackflipContacts(plan), BackflipReference(plan)
    front_off, hind_off, touchdown = plan.phase_end_s
    np.testing.assert_array_equal(contacts.in_stance(0.5 * front_off), [True] * 4)
    np.testing.assert_array_equal(
        contacts.in_stance(0.5 * (front_off + hind_off)), [False, False, True, True]
    )
    np.testing.assert_array_equal(contacts.in_stance(hind_off + 0.01), [False] * 4)
    assert contacts.in_stance(np.array([0.0, touchdown])).shape == (2, 4)
    assert contacts.swing_progress(0.5 * (hind_off + touchdown))[0] > 0.5
    schedule = contacts.contact_schedule(0.1, 6, 0.02)
    horizon = reference.horizon(0.1, schedule, 0.02, body_state_at(plan, 0.1), feet_world(plan))
    states, pair = plan.sample(0.1 + 0.02 * np.arange(7))
    np.testing.assert_allclose(horizon.p_com_world[:, [0, 2]], states[:, :2], atol=1e-12)
    np.testing.assert_allclose(horizon.omega_body[:, 1], states[:, 5], atol=1e-12)
    legs = np.where(schedule[:, :, None], horizon.forces_world, 0.0)
    np.testing.assert_allclose(
        legs[:, 0, [0, 2]] + legs[:, 1, [0, 2]], np.where(schedule[:, :1], pair[:-1, :2], 0.0)
    )
    assert not horizon.forces_world[:, :, 1].any()  # sagittal: no lateral force
    assert feet_world(plan)[0, 1] == pytest.approx(-feet_world(plan)[1, 1])


def test_the_sagittal_leg_angles_put_the_foot_where_it_is():
    """Forward kinematics (rfmpc.leg) of the angles reproduce the foot, past +-pi/2 too."""
    from rfmpc.leg import foot_position_leg
    from rfmpc.so3 import rot_y

    rng = np.random.default_rng(0)
    for _ in range(100):
        theta, a, distance = rng.uniform(-3.0, 0.5), rng.uniform(-2.8, 2.8), rng.uniform(0.09, 0.25)
        hip = np.array([rng.uniform(-0.1, 0.1), 0.3])
        centre = hip + distance * np.array([math.sin(a), -math.cos(a)])
        q_hip, q_knee = sagittal_leg_angles(theta, hip, centre - [0.0, PANTHER.foot_radius_m])
        foot_leg = foot_position_leg(0, np.array([0.0, q_hip, q_knee]), PANTHER)  # {B}, from the hip
        foot_world = np.array([hip[0], 0.0, hip[1]]) + rot_y(theta) @ [foot_leg[0], 0.0, foot_leg[2]]
        np.testing.assert_allclose(foot_world[[0, 2]], centre, atol=1e-9)
