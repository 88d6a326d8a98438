import numpy as np
import pytest

from rfmpc.errors import ConfigError, ShapeError
from rfmpc.swing import swing_control_points, swing_foot_state

LIFTOFF = np.array([[0.10, 0.09, 0.0], [-0.2, -0.1, 0.01], [0.0, 0.0, -0.02]])
FOOTHOLD = np.array([[0.25, 0.12, 0.0], [-0.1, -0.1, 0.0], [0.05, -0.03, 0.01]])
DURATION_S = np.array([0.15, 0.2, 0.1])


def state(s, depth=0.0, height=0.06):
    s = np.broadcast_to(np.asarray(s, dtype=float), (3,))
    return swing_foot_state(LIFTOFF, FOOTHOLD, s, 1.0 / DURATION_S, height, depth)


def test_analytic_velocity_and_acceleration_match_finite_differences_in_time():
    dt = 1e-6
    for s in np.linspace(0.02, 0.98, 25):
        _, v, a = state(s, depth=0.003)
        ahead, v_ahead, _ = state(s + dt / DURATION_S, depth=0.003)
        behind, v_behind, _ = state(s - dt / DURATION_S, depth=0.003)
        np.testing.assert_allclose(v, (ahead - behind) / (2 * dt), atol=1e-6)
        np.testing.assert_allclose(a, (v_ahead - v_behind) / (2 * dt), atol=1e-4)


def test_swing_starts_at_rest_on_the_lift_off_point_and_lands_at_the_foothold():
    depth = 0.002
    p0, v0, a0 = state(0.0, depth)
    p1, v1, a1 = state(1.0, depth)
    np.testing.assert_allclose(p0, LIFTOFF, atol=1e-15)
    np.testing.assert_allclose(p1, FOOTHOLD - [0.0, 0.0, depth], atol=1e-15)
    np.testing.assert_allclose(v0, 0.0, atol=1e-15)  # lift-off: no slip, no vertical jump
    np.testing.assert_allclose(v1[:, :2], 0.0, atol=1e-15)  # touchdown: no horizontal slip
    np.testing.assert_allclose(v1[:, 2], -5.0 * depth / DURATION_S)  # and moving down onto the ground
    np.testing.assert_allclose(a0[:, :2], 0.0, atol=1e-12)  # minimum-jerk x-y: smooth at both ends
    np.testing.assert_allclose(a1[:, :2], 0.0, atol=1e-12)
    # beyond the phase interval the foot stays at the endpoints
    np.testing.assert_allclose(state(-0.5, depth)[0], p0)
    np.testing.assert_allclose(state(1.5, depth)[0], p1)


def test_apex_is_the_swing_height_above_the_chord_and_the_foot_stays_between_its_endpoints():
    height = 0.06
    p, _, _ = state(0.5, height=height)
    chord = 0.5 * (LIFTOFF + FOOTHOLD)
    np.testing.assert_allclose(p[:, :2], chord[:, :2], atol=1e-15)
    np.testing.assert_allclose(p[:, 2] - chord[:, 2], height, atol=1e-15)
    samples = np.stack([state(s, height=height)[0] for s in np.linspace(0.0, 1.0, 101)])
    low = np.minimum(LIFTOFF, FOOTHOLD) - 1e-12
    high = np.maximum(LIFTOFF, FOOTHOLD) + 1e-12
    assert np.all(samples[:, :, :2] >= low[:, :2]) and np.all(samples[:, :, :2] <= high[:, :2])
    assert np.all(samples[:, :, 2] >= low[:, 2])  # no dip below the lower endpoint
    assert samples[:, :, 2].max(axis=0) == pytest.approx(chord[:, 2] + height, abs=2e-3)


def test_a_zero_phase_rate_holds_the_foot_and_bad_inputs_are_refused():
    p, v, a = swing_foot_state(LIFTOFF, FOOTHOLD, np.full(3, 0.4), np.zeros(3), 0.06)
    assert np.isfinite(p).all() and not v.any() and not a.any()
    with pytest.raises(ShapeError):
        swing_control_points(LIFTOFF, FOOTHOLD[:2], 0.06)
    with pytest.raises(ShapeError):
        swing_foot_state(LIFTOFF, FOOTHOLD, np.zeros(2), np.zeros(2), 0.06)
    with pytest.raises(ConfigError, match="height_m"):
        swing_control_points(LIFTOFF, FOOTHOLD, -0.01)
    with pytest.raises(ConfigError, match="touchdown_depth_m"):
        swing_control_points(LIFTOFF, FOOTHOLD, 0.06, np.nan)


def test_the_controller_servoes_each_swing_from_its_lift_off_to_a_foothold_held_between_ticks():
    from rfmpc.config import EXP_TROT_WALK
    from rfmpc.gait import WALKING_TROT, GaitSchedule
    from rfmpc.locomotion import LocomotionController
    from rfmpc.mpc import RFMPC
    from rfmpc.reference import PlanarCommand, VelocityRampReference
    from rfmpc.reference_sources import RampReference
    from rfmpc.robot import PANTHER
    from rfmpc.srb import BodyState

    ramp = VelocityRampReference(PANTHER, PlanarCommand(vx=0.5), accel_mps2=0.5)
    gait = GaitSchedule(WALKING_TROT)  # FL and HR swing over [0.3, 0.45) s
    controller = LocomotionController(RFMPC(EXP_TROT_WALK), gait, RampReference(ramp), PANTHER)
    state, feet = BodyState.standing(PANTHER), PANTHER.nominal_feet_world()
    controller.update(0.0, state, feet)
    command = controller.update(0.3, state, feet)
    swinging = [0, 3]
    np.testing.assert_allclose(command.swing_feet_world, feet, atol=1e-15)  # lift-off: at the feet
    np.testing.assert_allclose(controller.swing_targets(0.3)[1], 0.0, atol=1e-12)  # and at rest
    # between ticks the curve is evaluated at the gait's phase; its velocity is the true rate
    dt = 1e-6
    for t in (0.3 + 1e-4, 0.33, 0.4, 0.45 - 1e-4):
        _, v, a = controller.swing_targets(t)
        ahead, v_ahead, _ = controller.swing_targets(t + dt)
        behind, v_behind, _ = controller.swing_targets(t - dt)
        np.testing.assert_allclose(v[swinging], (ahead - behind)[swinging] / (2 * dt), atol=1e-5)
        np.testing.assert_allclose(a[swinging], (v_ahead - v_behind)[swinging] / (2 * dt), atol=1e-3)
        assert not v[[1, 2]].any() and not a[[1, 2]].any()  # stance legs stay put
    # the foothold is eq. 50's with the shoulder where the reference moves it by touchdown
    end = controller.swing_targets(0.45 - 1e-6)[0]
    shoulders = PANTHER.nominal_feet_world()
    advance = end[swinging, 0] - shoulders[swinging, 0]
    assert np.all(advance > 0.0) and np.all(advance < 0.15)
    np.testing.assert_allclose(end[swinging, 2], -controller.touchdown_depth_m, atol=1e-6)


def test_closed_form_equals_the_bezier_curve_of_the_control_points():
    from rfmpc.bezier import bernstein_basis

    depth, height = 0.003, 0.06
    points = swing_control_points(LIFTOFF, FOOTHOLD, height, depth)
    for s in np.linspace(0.0, 1.0, 11):
        p, v, a = state(s, depth, height)
        phase = np.full(3, s)
        first, second = 5.0 * np.diff(points, axis=1), 20.0 * np.diff(points, n=2, axis=1)
        np.testing.assert_allclose(p, np.einsum("kj,kjd->kd", bernstein_basis(5, phase), points), atol=1e-14)
        rate = (1.0 / DURATION_S)[:, None]
        np.testing.assert_allclose(
            v, np.einsum("kj,kjd->kd", bernstein_basis(4, phase), first) * rate, atol=1e-12
        )
        np.testing.assert_allclose(
            a, np.einsum("kj,kjd->kd", bernstein_basis(3, phase), second) * rate**2, atol=1e-9
        )


def test_a_plan_without_swing_duration_gets_the_same_swing_targets():
    """The gaits give T_sw directly; other plans get the finite-difference phase rate: same result."""
    from rfmpc.config import EXP_TROT_WALK
    from rfmpc.gait import WALKING_TROT, GaitSchedule
    from rfmpc.locomotion import LocomotionController
    from rfmpc.mpc import RFMPC
    from rfmpc.reference import PlanarCommand, VelocityRampReference
    from rfmpc.reference_sources import RampReference
    from rfmpc.robot import PANTHER
    from rfmpc.srb import BodyState

    class PlainPlan:  # a GaitSchedule seen through the ContactPlan protocol only
        def __init__(self, schedule):
            self.schedule = schedule
            self.stance_duration_s = schedule.stance_duration_s
            self.in_stance, self.swing_progress = schedule.in_stance, schedule.swing_progress
            self.contact_schedule = schedule.contact_schedule

    def controller(plan):
        ramp = VelocityRampReference(PANTHER, PlanarCommand(vx=0.5), accel_mps2=0.5)
        return LocomotionController(RFMPC(EXP_TROT_WALK), plan, RampReference(ramp), PANTHER)

    gait = GaitSchedule(WALKING_TROT)
    direct, plain = controller(gait), controller(PlainPlan(gait))
    state, feet = BodyState.standing(PANTHER), PANTHER.nominal_feet_world()
    for c in (direct, plain):
        c.update(0.0, state, feet)
        c.update(0.3, state, feet)
    for t in (0.3, 0.31, 0.4, 0.449):
        for a, b in zip(direct.swing_targets(t), plain.swing_targets(t)):
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)
