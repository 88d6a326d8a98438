"""The backflip's controller pieces: landing and start postures, static forces, plan blends, the
stack's backflip preset and its inputs."""

import math

import numpy as np
import pytest

from rfmpc.backflip import CACHED_STAGES_MM, cached_plan, interpolated_plan, plan_residual
from rfmpc.backflip_control import landing_posture, start_posture, static_forces
from rfmpc.config import EXP_BACKFLIP_PITCH
from rfmpc.errors import ConfigError
from rfmpc.leg import feet_position_body
from rfmpc.robot import GRAVITY_MPS2, JOINT_LIMITS_RAD, PANTHER
from rfmpc.stack import FlipSpec, LocomotionStack, StackInputs, preset

LOW = np.tile([JOINT_LIMITS_RAD[j][0] for j in ("abad", "hip", "knee")], 4)
HIGH = np.tile([JOINT_LIMITS_RAD[j][1] for j in ("abad", "hip", "knee")], 4)


@pytest.mark.parametrize("height", [0.17, 0.2, 0.21])
def test_the_landing_posture_puts_every_foot_the_height_beyond_its_hip(height):
    q = landing_posture(PANTHER, height)
    assert ((q >= LOW) & (q <= HIGH)).all()
    feet = feet_position_body(q, PANTHER) - PANTHER.hip_positions_body
    np.testing.assert_allclose(feet[:, 2], height, atol=1e-12)  # +z_B points down once upside down
    # the hind thighs swing over the back: the same shape in the body as the front legs, 2 pi on
    np.testing.assert_allclose(feet[2:, 0], feet[:2, 0], atol=1e-12)
    assert q[7] == pytest.approx(q[1] + 2.0 * math.pi)


def test_an_unreachable_landing_height_is_refused():
    with pytest.raises(ConfigError, match="no knee reaches"):
        landing_posture(PANTHER, 0.25)
    with pytest.raises(ConfigError, match="no knee reaches"):
        FlipSpec(landing_height_m=0.3)


@pytest.mark.parametrize(("stage_mm", "pitch", "x"), [(80, 0.0, 0.0), (130, 0.02, -0.005)])
def test_the_start_posture_keeps_the_feet_on_the_stage_and_the_ground(stage_mm, pitch, x):
    plan = cached_plan(80)
    body, q, feet = start_posture(plan, stage_mm / 1000.0, pitch, x)
    kinematic = body.p_com_world + feet_position_body(q, PANTHER) @ body.R_world_from_body.T
    np.testing.assert_allclose(kinematic - [0.0, 0.0, PANTHER.foot_radius_m], feet, atol=1e-9)
    np.testing.assert_allclose(feet[:2, 2], stage_mm / 1000.0)
    np.testing.assert_allclose(feet[2:, 2], 0.0)
    assert ((q >= LOW) & (q <= HIGH)).all()


def test_the_static_forces_hold_the_body_at_rest():
    body, _, feet = start_posture(cached_plan(80), 0.08)
    forces = static_forces(body, feet, PANTHER)
    assert forces[:, 2].sum() == pytest.approx(PANTHER.mass_kg * GRAVITY_MPS2)
    moment = np.cross(feet - body.p_com_world, forces).sum(axis=0)
    assert abs(moment[1]) < 1e-9
    assert (forces[:, 2] > 0.0).all()


def test_plans_between_the_cached_heights_are_blends_close_to_solutions():
    assert interpolated_plan(80) is cached_plan(80)
    low, high, blend = cached_plan(100), cached_plan(130), interpolated_plan(115)
    assert blend.stage_m == pytest.approx(0.115)
    np.testing.assert_allclose(blend.states, 0.5 * (low.states + high.states))
    assert plan_residual(blend) < 2e-3  # measured 7e-4 (1.0e-3 at 65 mm): nearly a solution
    for bad in (CACHED_STAGES_MM[0] - 1, CACHED_STAGES_MM[-1] + 1, math.nan):
        with pytest.raises(ConfigError, match="a backflip plan needs a stage"):
            interpolated_plan(bad)
    with pytest.raises(ValueError):
        cached_plan(80).states[0, 0] = 1.0  # the cache is shared: read-only


def test_the_backflip_preset_tracks_the_pitch_and_trusts_the_kinematics_for_the_height():
    config = preset("backflip")
    assert config.mpc is EXP_BACKFLIP_PITCH and config.mpc.rate_hz == 200.0
    assert config.estimator.ground_height_m is None and isinstance(config.reference, FlipSpec)
    with pytest.raises(ConfigError, match="plan_stage_mm"):
        FlipSpec(plan_stage_mm=30.0)
    with pytest.raises(ConfigError, match="mpc_variant"):
        preset("backflip", mpc_variant="nmpc")


def test_the_flip_holds_then_follows_the_plans_contact_sequence():
    stack = LocomotionStack.from_config(preset("backflip"))
    flip, plan = stack.controller, stack.controller.plan
    start = flip.start_s
    assert flip.in_stance(0.0).all() and flip.phase(0.0) == -1
    ends = start + plan.phase_end_s
    assert flip.in_stance(ends[0] - 1e-3).all()
    np.testing.assert_array_equal(flip.in_stance(ends[0] + 1e-3), [False, False, True, True])
    assert not flip.in_stance(ends[1] + 1e-3).any() and flip.phase(ends[2] + 1e-3) == 3
    np.testing.assert_array_equal(flip.in_stance(np.array([0.0, ends[1] + 1e-3])), [[True] * 4, [False] * 4])


def test_flip_inputs_choose_the_plan_only_before_the_start_and_scale_the_forces():
    stack = LocomotionStack.from_config(preset("backflip"))
    flip = stack.controller
    stack.set_inputs(StackInputs(flip_plan_stage_mm=130.0, landing_height_m=0.18), 0.0)
    assert flip.plan.stage_m == pytest.approx(0.13)
    assert flip.touchdown_s == pytest.approx(flip.start_s + cached_plan(130).phase_end_s[2])
    np.testing.assert_allclose(flip.landing_q, landing_posture(PANTHER, 0.18))
    stack.set_inputs(StackInputs(flip_plan_stage_mm=50.0), flip.start_s + 0.01)
    assert flip.plan.stage_m == pytest.approx(0.13)  # the flip has started: the plan stays
    reference = stack._reference
    contact = np.ones((6, 4), dtype=bool)
    body, _, feet = start_posture(flip.plan, 0.13)
    nominal = reference.horizon(0.05, contact, 0.02, body, feet).forces_world
    stack.set_inputs(StackInputs(flip_force_scale=1.1), flip.start_s + 0.02)
    np.testing.assert_allclose(reference.horizon(0.05, contact, 0.02, body, feet).forces_world, 1.1 * nominal)
