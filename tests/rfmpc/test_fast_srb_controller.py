"""The compiled kernels of the controller's per-tick bookkeeping against their numpy oracles: the
gait's stance grid, the straight ramp's horizon, the touchdown footholds and the swing feet."""

import numpy as np
import pytest

from rfmpc import jit, so3
from rfmpc.errors import ConfigError
from rfmpc.foothold import MAX_STEP_M, capture_point_footholds, shoulder_motion, touchdown_footholds
from rfmpc.gait import GAIT_PRESETS, GaitSchedule
from rfmpc.reference import PlanarCommand, VelocityRampReference
from rfmpc.robot import GRAVITY_MPS2, PANTHER
from rfmpc.srb import BodyState
from rfmpc.swing import swing_feet, swing_foot_point


def schedules(params, t0_s):
    with jit.kernels("numpy"):
        oracle = GaitSchedule(params, t0_s)
    with jit.kernels("numba"):
        compiled = GaitSchedule(params, t0_s)
    return oracle, compiled


@pytest.mark.parametrize("name", sorted(GAIT_PRESETS))
def test_the_stance_grid_is_the_numpy_stance_at_every_time(name):
    """Exactly: on the physics grid (where the switching instants fall), between it and before t0."""
    oracle, compiled = schedules(GAIT_PRESETS[name], 0.05)
    rng = np.random.default_rng(1)
    times = np.concatenate([1e-3 * np.arange(3000), rng.uniform(-0.5, 3.0, 3000)])
    np.testing.assert_array_equal(compiled.in_stance(times), oracle.in_stance(times))
    for t in times[::10].tolist():
        np.testing.assert_array_equal(
            compiled.contact_schedule(t, 10, 0.03), oracle.contact_schedule(t, 10, 0.03)
        )


def test_a_retimed_schedule_keeps_its_kernels_and_a_non_finite_time_raises():
    oracle, compiled = schedules(GAIT_PRESETS["walking_trot"], 0.0)
    params = GAIT_PRESETS["running_trot"]
    retimed_oracle, retimed = oracle.retimed(params, 1.0), compiled.retimed(params, 1.0)
    assert (retimed_oracle._compiled, retimed._compiled) == (False, True)
    times = 1.0 + 1e-3 * np.arange(500)
    np.testing.assert_array_equal(retimed.in_stance(times), retimed_oracle.in_stance(times))
    with pytest.raises(ConfigError):
        compiled.in_stance(np.array([0.1, np.nan]))


@pytest.mark.parametrize("command", [(0.5, 0.0), (0.3, -0.2), (-0.4, 0.1)])
def test_the_straight_ramp_horizon_is_the_numpy_one(command):
    with jit.kernels("numpy"):
        oracle = VelocityRampReference(
            PANTHER, PlanarCommand(*command), yaw0_rad=0.4, p0_world=[0.1, -0.2, 0]
        )
    with jit.kernels("numba"):
        compiled = VelocityRampReference(
            PANTHER, PlanarCommand(*command), yaw0_rad=0.4, p0_world=[0.1, -0.2, 0]
        )
    gait = GaitSchedule(GAIT_PRESETS["walking_trot"])
    for k in range(300):  # through the ramp and past the command
        t = 0.01 * k
        contact = gait.contact_schedule(t, 10, 0.03)
        expected, actual = oracle.horizon(t, contact, 0.03), compiled.horizon(t, contact, 0.03)
        for field in ("p_com_world", "v_com_world", "R_world_from_body", "omega_body", "forces_world"):
            np.testing.assert_allclose(getattr(actual, field), getattr(expected, field), rtol=0, atol=1e-14)
        np.testing.assert_array_equal(actual.contact, expected.contact)


def footholds_oracle(state, v_des, omega_des, stance_s, gain, progress, rate, offsets):
    """Eq. 50 footholds, each shoulder moved ahead by the reference motion until its leg's
    touchdown, plus the offsets: the numpy path of LocomotionController._plan_footholds."""
    footholds = capture_point_footholds(state, v_des, stance_s, PANTHER, gain)
    for leg, (_, (vx, vy, _)) in enumerate(
        shoulder_motion(state.R_world_from_body, v_des, omega_des, PANTHER)
    ):
        to_touchdown = (1.0 - progress[leg]) / rate[leg] if rate[leg] > 0.0 else 0.0
        footholds[leg] += (to_touchdown * vx, to_touchdown * vy, 0.0)
    return footholds + offsets


def test_touchdown_footholds_are_the_python_footholds():
    rng = np.random.default_rng(2)
    stance_s, gain = 0.3, 0.5
    for _ in range(300):
        state = BodyState(
            rng.normal(0.0, 0.3, 3),
            rng.normal(0.0, 0.8, 3),
            so3.exp(rng.normal(0.0, 0.3, 3)),
            rng.normal(0.0, 2.0, 3),
        )
        v_des, omega_des = rng.normal(0.0, 0.5, 3), rng.normal(0.0, 0.5, 3)
        progress, rate = rng.uniform(0.0, 1.0, 4), np.where(rng.random(4) < 0.5, 1.0 / 0.15, 0.0)
        offsets = rng.normal(0.0, 0.03, (4, 3))
        actual = touchdown_footholds(
            state.p_com_world, state.v_com_world, state.R_world_from_body, state.omega_body, v_des,
            omega_des, PANTHER.shoulder_positions_body, gain * stance_s,
            np.sqrt(PANTHER.nominal_height_m / GRAVITY_MPS2), MAX_STEP_M, progress, rate, offsets,
        )  # fmt: skip
        expected = footholds_oracle(state, v_des, omega_des, stance_s, gain, progress, rate, offsets)
        np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-14)


def test_swing_feet_are_the_python_swing_curves():
    """Swing legs on their curves, each with its own apex height (late ones lowered), stance legs at
    rest at their feet."""
    rng = np.random.default_rng(3)
    depth, late_m = 0.002, 0.01
    for _ in range(300):
        feet, liftoff, footholds = (rng.normal(0.0, 0.2, (4, 3)) for _ in range(3))
        swinging, lowered = rng.random(4) < 0.6, rng.random(4) < 0.3
        progress, rate = rng.uniform(-0.1, 1.1, 4), rng.uniform(0.0, 8.0, 4)
        heights = rng.uniform(0.0, 0.1, 4)
        actual = swing_feet(
            feet, liftoff, footholds, swinging, lowered, progress, rate, heights, depth, late_m
        )
        for leg in range(4):
            if not swinging[leg]:
                np.testing.assert_array_equal(actual[:, leg], [feet[leg], np.zeros(3), np.zeros(3)])
                continue
            p, v, a = swing_foot_point(
                liftoff[leg].tolist(), footholds[leg].tolist(), progress[leg], rate[leg], heights[leg], depth
            )
            p = (p[0], p[1], p[2] - late_m) if lowered[leg] else p
            np.testing.assert_allclose(actual[:, leg], [p, v, a], rtol=0, atol=1e-12)
