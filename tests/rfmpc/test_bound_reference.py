"""Tests of rfmpc.bound_reference against independently computed values of the authors' bound reference."""

from __future__ import annotations

from dataclasses import FrozenInstanceError

import numpy as np
import pytest

from rfmpc.bound_reference import FLIGHT, FRONT_PAIR, HIND_PAIR, BoundingPlan, split_pair_wrench
from rfmpc.errors import ConfigError
from rfmpc.robot import GRAVITY_MPS2, PANTHER
from rfmpc.so3 import rot_y

# Values computed independently from the authors' formulas (``fcn_bound_ref_traj.m``), rounded as
# written: (T_st, T_sw) -> value strings (their decimals set the tolerance).
NOTES_TABLE: dict[tuple[float, float], dict[str, str]] = {
    (0.1, 0.18): {
        "t_air": "0.04",
        "alpha_z": "125.9",
        "peak_fz": "110.2",
        "zdot0": "-0.196",
        "z_min": "0.191",
        "z_max": "0.200",
        "theta0": "0.084",
        "theta_dot0": "4.2",
        "alpha_theta": "15.68",
    },
    (0.1, 0.16): {
        "t_air": "0.03",
        "alpha_z": "116.9",
        "peak_fz": "102.3",
        "zdot0": "-0.147",
        "z_min": "0.193",
        "z_max": "0.200",
        "theta0": "0.063",
        "theta_dot0": "4.2",
        "alpha_theta": "15.68",
    },
}
TIMINGS = list(NOTES_TABLE)


def _close_to_printed(value: float, printed: str) -> bool:
    """|value - table| <= max(1e-3 |table|, half a unit of the table's last printed digit).

    The table is rounded (e.g. zdot0 = -0.1962 m/s is printed -0.196, off by 1.0e-3 relative), so a pure
    1e-3 relative test would fail on the table's own rounding; allowing half a unit of the last printed
    digit accepts exactly the values that round to the printed number, and the 1e-3 relative bound
    applies wherever the table prints more digits than that.
    """
    table = float(printed)
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    half_unit = 0.5 * 10.0 ** (-decimals)
    return abs(value - table) <= max(1e-3 * abs(table), half_unit) + 1e-12


def _grid(plan: BoundingPlan, n: int = 40001) -> np.ndarray:
    return np.linspace(0.0, plan.period_s, n, endpoint=False)


@pytest.mark.parametrize("timing", TIMINGS)
def test_reproduces_notes_table(timing: tuple[float, float]) -> None:
    plan = BoundingPlan.from_timing(*timing)
    table = NOTES_TABLE[timing]
    f_z_mid, _ = plan.pair_wrench(0.5 * plan.stance_s)
    # The table's "z range" is the range over a stance (touchdown/liftoff at z0 = 0.200 m and the dip
    # at mid-stance); the flight apex above z0 is checked separately below.
    z_stance, _ = plan.vertical(np.linspace(0.0, plan.stance_s, 10001, endpoint=False))
    measured = {
        "t_air": plan.t_air,
        "alpha_z": plan.alpha_z,
        "peak_fz": float(f_z_mid),
        "zdot0": plan.zdot0,
        "z_min": float(z_stance.min()),
        "z_max": float(z_stance.max()),
        "theta0": plan.theta0,
        "theta_dot0": plan.theta_dot0,
        "alpha_theta": plan.alpha_theta,
    }
    for key, printed in table.items():
        assert _close_to_printed(measured[key], printed), f"{key}: {measured[key]!r} vs table {printed}"


@pytest.mark.parametrize("timing", TIMINGS)
def test_closed_forms(timing: tuple[float, float]) -> None:
    t_st, t_sw = timing
    plan = BoundingPlan.from_timing(t_st, t_sw)
    m, g, i_yy = PANTHER.mass_kg, GRAVITY_MPS2, PANTHER.inertia_body[1]
    assert plan.t_air == pytest.approx(0.5 * (t_sw - t_st))
    assert plan.alpha_z == pytest.approx(m * g * (t_st + t_sw) / (2 * 0.6 * t_st))
    # Bz(b, 1/2) = (5*0.8 + 10 + 10 + 5*0.8) / 32 = 0.875 for the default shape.
    assert float(plan.pair_wrench(0.5 * t_st)[0]) == pytest.approx(0.875 * plan.alpha_z)
    assert plan.alpha_theta == pytest.approx(140.0 * i_yy)
    assert plan.theta_dot0 == pytest.approx(0.5 * 140.0 * 0.6 * t_st)
    assert plan.theta0 == pytest.approx(plan.theta_dot0 * plan.t_air / 2)  # authors' formula
    # Over the whole cycle z peaks at the flight apex z0 + zdot0^2 / (2 g) (liftoff speed = -zdot0).
    z, _ = plan.vertical(_grid(plan))
    assert z.max() == pytest.approx(plan.z0 + plan.zdot0**2 / (2 * g), abs=1e-8)
    stance = plan.stance_pair(_grid(plan)) != FLIGHT
    assert z.min() == z[stance].min() < plan.z0  # the dip is mid-stance; flight stays above z0
    assert plan.z_coeffs.shape == (8,) and plan.zdot_coeffs.shape == (7,)
    assert plan.theta_coeffs.shape == (8,) and plan.theta_dot_coeffs.shape == (7,)


@pytest.mark.parametrize("timing", TIMINGS)
def test_phase_sequence(timing: tuple[float, float]) -> None:
    plan = BoundingPlan.from_timing(*timing)
    t_st, t_air = plan.stance_s, plan.t_air
    eps = 1e-9
    times = np.array(
        [0.0, t_st - eps, t_st + eps, t_st + t_air + eps, 2 * t_st + t_air + eps, plan.period_s - eps]
    )
    expected = [FRONT_PAIR, FRONT_PAIR, FLIGHT, HIND_PAIR, FLIGHT, FLIGHT]
    np.testing.assert_array_equal(plan.stance_pair(times), expected)
    # Times are wrapped modulo the period.
    np.testing.assert_array_equal(plan.stance_pair(times + 3 * plan.period_s), expected)
    np.testing.assert_array_equal(plan.stance_pair(times - plan.period_s), expected)
    f_z, tau_y = plan.pair_wrench(times)
    assert np.all(f_z[[2, 4, 5]] == 0.0) and np.all(tau_y[[2, 4, 5]] == 0.0)


@pytest.mark.parametrize("timing", TIMINGS)
def test_vertical_continuous_and_periodic(timing: tuple[float, float]) -> None:
    plan = BoundingPlan.from_timing(*timing)
    t = _grid(plan)
    dt = t[1] - t[0]
    z, zdot = plan.vertical(t)
    # Continuity (including wrap-around back to the front stance): steps bounded by the slopes.
    z_loop = np.append(z, plan.vertical(plan.period_s)[0])
    zdot_loop = np.append(zdot, plan.vertical(plan.period_s)[1])
    assert np.max(np.abs(np.diff(z_loop))) < 1.01 * dt * np.max(np.abs(zdot)) + 1e-12
    zddot_max = plan.alpha_z / plan.mass_kg + plan.gravity_mps2
    assert np.max(np.abs(np.diff(zdot_loop))) < 1.01 * dt * zddot_max
    # At each phase boundary, left and right limits agree.
    t_st, t_air = plan.stance_s, plan.t_air
    for boundary in (t_st, t_st + t_air, 2 * t_st + t_air, plan.period_s):
        left = plan.vertical(boundary - 1e-12)
        right = plan.vertical(boundary)
        assert left[0] == pytest.approx(right[0], abs=1e-9)
        assert left[1] == pytest.approx(right[1], abs=1e-9)
    # Touchdown state repeats: z0 and zdot0 at both touchdowns.
    for touchdown in (0.0, t_st + t_air, plan.period_s):
        z_td, zdot_td = plan.vertical(touchdown)
        assert float(z_td) == pytest.approx(plan.z0, abs=1e-12)
        assert float(zdot_td) == pytest.approx(plan.zdot0, abs=1e-12)
    # Dynamics: zdot' = F_z / M - g everywhere (central differences).
    h = 1e-7
    tm = t[(t > h) & (t < plan.period_s - h)]
    fd = (plan.vertical(tm + h)[1] - plan.vertical(tm - h)[1]) / (2 * h)
    expected = plan.pair_wrench(tm)[0] / plan.mass_kg - plan.gravity_mps2
    boundaries = np.array([t_st, t_st + t_air, 2 * t_st + t_air])
    near_boundary = np.min(np.abs(tm[:, None] - boundaries), axis=1) < 2 * h
    np.testing.assert_allclose(fd[~near_boundary], expected[~near_boundary], atol=1e-4)


@pytest.mark.parametrize("timing", TIMINGS)
def test_pitch_flips_and_is_continuous(timing: tuple[float, float]) -> None:
    plan = BoundingPlan.from_timing(*timing)
    t_st, t_air = plan.stance_s, plan.t_air
    theta_td, theta_dot_td = plan.pitch(np.array([0.0, t_st + t_air, plan.period_s]))
    np.testing.assert_allclose(theta_td, [plan.theta0, -plan.theta0, plan.theta0], atol=1e-12)
    np.testing.assert_allclose(theta_dot_td, [plan.theta_dot0, -plan.theta_dot0, plan.theta_dot0], atol=1e-12)
    # Liftoff rates are the negated touchdown rates, and the pitch is unchanged over a stance.
    theta_lo, theta_dot_lo = plan.pitch(np.array([t_st - 1e-12, 2 * t_st + t_air - 1e-12]))
    np.testing.assert_allclose(theta_lo, [plan.theta0, -plan.theta0], atol=1e-9)
    np.testing.assert_allclose(theta_dot_lo, [-plan.theta_dot0, plan.theta_dot0], atol=1e-9)
    # Continuity over the whole loop.
    t = _grid(plan)
    dt = t[1] - t[0]
    theta, theta_dot = plan.pitch(t)
    theta_loop = np.append(theta, plan.pitch(plan.period_s)[0])
    theta_dot_loop = np.append(theta_dot, plan.pitch(plan.period_s)[1])
    assert np.max(np.abs(np.diff(theta_loop))) < 1.01 * dt * np.max(np.abs(theta_dot)) + 1e-12
    assert np.max(np.abs(np.diff(theta_dot_loop))) < 1.01 * dt * plan.alpha_theta / plan.inertia_yy
    # Flight phases keep a constant rate.
    flight = plan.stance_pair(t) == FLIGHT
    assert np.allclose(np.abs(theta_dot[flight]), plan.theta_dot0)
    # Dynamics: I_yy theta_ddot = tau_y (central differences inside the stances).
    h = 1e-7
    ts = t[(plan.stance_pair(t - h) != FLIGHT) & (plan.stance_pair(t + h) == plan.stance_pair(t - h))]
    ts = ts[(ts > h)]
    fd = (plan.pitch(ts + h)[1] - plan.pitch(ts - h)[1]) / (2 * h)
    np.testing.assert_allclose(plan.inertia_yy * fd, plan.pair_wrench(ts)[1], atol=1e-4)


def test_pitch_sign_front_stance_lifts_nose() -> None:
    plan = BoundingPlan.from_timing(0.1, 0.18)
    assert plan.theta0 > 0.0 and plan.theta_dot0 > 0.0
    _, tau_front = plan.pair_wrench(0.05)
    _, tau_hind = plan.pair_wrench(plan.stance_s + plan.t_air + 0.05)
    assert tau_front < 0.0 < tau_hind
    # R = rot_y(theta): positive theta tilts the body x axis downward (nose down at front touchdown).
    rot = plan.body_rotation(np.array([0.0, 0.123]))
    assert rot.shape == (2, 3, 3)
    np.testing.assert_allclose(rot[0], rot_y(plan.theta0), atol=1e-15)
    np.testing.assert_allclose(rot[1], rot_y(float(plan.pitch(0.123)[0])), atol=1e-15)
    assert rot[0][2, 0] < 0.0


@pytest.mark.parametrize("timing", TIMINGS)
def test_impulse_balance(timing: tuple[float, float]) -> None:
    plan = BoundingPlan.from_timing(*timing)
    # Composite Simpson on each stance (F_z is a polynomial there, zero in flight).
    n = 2000
    total = 0.0
    for start in (0.0, plan.stance_s + plan.t_air):
        t = np.linspace(start, start + plan.stance_s, n + 1)
        t[-1] -= 1e-15  # stay inside the half-open stance interval
        f = plan.pair_wrench(t)[0]
        h = plan.stance_s / n
        total += h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())
    assert total == pytest.approx(plan.mass_kg * plan.gravity_mps2 * plan.period_s, rel=1e-9)
    # Net pitch impulse over the period is zero.
    t = _grid(plan, 200000)
    assert np.sum(plan.pair_wrench(t)[1]) * (t[1] - t[0]) == pytest.approx(0.0, abs=1e-6)


def _moment_about_com(forces: np.ndarray, feet: np.ndarray, com: np.ndarray) -> np.ndarray:
    return np.sum(np.cross(feet - com, forces), axis=0)


@pytest.mark.parametrize("timing", TIMINGS)
def test_leg_forces_produce_pair_wrench(timing: tuple[float, float]) -> None:
    plan = BoundingPlan.from_timing(*timing)
    half_w = 0.094
    t = _grid(plan, 97)
    com_x = 0.02 + 0.5 * t  # CoM moving forward
    feet_x = np.array([0.16, 0.15, -0.14, -0.15])  # FL, FR, HL, HR (unequal on purpose)
    forces = plan.leg_forces(t, com_x, feet_x)
    assert forces.shape == (t.size, 4, 3)
    pair = plan.stance_pair(t)
    f_z, tau_y = plan.pair_wrench(t)
    z_d = plan.vertical(t)[0]
    feet = np.column_stack([feet_x, [half_w, -half_w, half_w, -half_w], np.zeros(4)])  # on the ground
    for k in range(t.size):
        com = np.array([com_x[k], 0.0, z_d[k]])
        moment = _moment_about_com(forces[k], feet, com)
        assert moment[1] == pytest.approx(tau_y[k], abs=1e-9)
        np.testing.assert_allclose(moment[[0, 2]], 0.0, atol=1e-9)
        np.testing.assert_allclose(forces[k].sum(axis=0)[[1, 2]], [0.0, f_z[k]], atol=1e-9)
        unloaded = {FRONT_PAIR: [2, 3], HIND_PAIR: [0, 1], FLIGHT: [0, 1, 2, 3]}[int(pair[k])]
        assert np.all(forces[k, unloaded] == 0.0)
        if pair[k] != FLIGHT:
            legs = [0, 1] if pair[k] == FRONT_PAIR else [2, 3]
            np.testing.assert_array_equal(forces[k, legs[0]], forces[k, legs[1]])


def test_split_pair_wrench_formula_and_sign() -> None:
    # Front stance, CoM 0.15 m behind the front feet, 0.2 m high: F_x = (dx F_z - tau) / z_d.
    forces = split_pair_wrench(100.0, -10.0, FRONT_PAIR, -0.15, 0.2)
    f_x = (-0.15 * 100.0 + 10.0) / 0.2
    np.testing.assert_allclose(forces[0], [0.5 * f_x, 0.0, 50.0])
    np.testing.assert_allclose(forces[1], [0.5 * f_x, 0.0, 50.0])
    np.testing.assert_array_equal(forces[2:], 0.0)
    # r x F about +y with r = foot - CoM reproduces tau.
    r = np.array([0.15, 0.0, -0.2])
    assert np.cross(r, forces[0] + forces[1])[1] == pytest.approx(-10.0)
    np.testing.assert_array_equal(split_pair_wrench(100.0, 5.0, FLIGHT, 0.0, 0.0), np.zeros((4, 3)))
    with pytest.raises(ConfigError):
        split_pair_wrench(100.0, 5.0, HIND_PAIR, 0.1, 0.0)
    with pytest.raises(ConfigError):
        split_pair_wrench(100.0, 5.0, 2, 0.1, 0.2)


def test_vectorised_shapes() -> None:
    plan = BoundingPlan.from_timing(0.1, 0.18)
    t = np.linspace(0.0, 0.5, 12).reshape(3, 4)
    for out in (*plan.vertical(t), *plan.pitch(t), *plan.pair_wrench(t), plan.stance_pair(t)):
        assert out.shape == (3, 4)
    assert plan.body_rotation(t).shape == (3, 4, 3, 3)
    assert plan.leg_forces(t, 0.0, np.zeros(4)).shape == (3, 4, 4, 3)
    assert plan.vertical(0.01)[0].shape == ()
    flat = np.array([plan.vertical(float(x))[0] for x in t.ravel()]).reshape(3, 4)
    np.testing.assert_allclose(plan.vertical(t)[0], flat, rtol=1e-15)


def test_general_shape_stays_periodic() -> None:
    # A non-palindromic shape: theta0 is then not theta_dot0 T_air / 2, but the pitch still flips.
    plan = BoundingPlan.from_timing(0.12, 0.2, force_shape=(0.0, 1.0, 0.7, 0.2), alpha_theta_nm=10.0)
    t_st, t_air = plan.stance_s, plan.t_air
    theta, theta_dot = plan.pitch(np.array([0.0, t_st + t_air, plan.period_s]))
    np.testing.assert_allclose(theta, [plan.theta0, -plan.theta0, plan.theta0], atol=1e-12)
    np.testing.assert_allclose(theta_dot, [plan.theta_dot0, -plan.theta_dot0, plan.theta_dot0], atol=1e-12)
    assert abs(plan.theta0 - plan.theta_dot0 * t_air / 2) > 1e-3
    z, zdot = plan.vertical(np.array([t_st + t_air - 1e-12, plan.period_s - 1e-12]))
    np.testing.assert_allclose(z, plan.z0, atol=1e-9)
    np.testing.assert_allclose(zdot, plan.zdot0, atol=1e-9)


def test_plan_is_immutable() -> None:
    plan = BoundingPlan.from_timing(0.1, 0.18)
    with pytest.raises(FrozenInstanceError):
        plan.alpha_z = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        plan.z_coeffs[0] = 1.0


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"stance_s": 0.2, "swing_s": 0.1}, "0.1"),
        ({"stance_s": 0.0, "swing_s": 0.1}, "0.0"),
        ({"stance_s": -0.1, "swing_s": 0.2}, "-0.1"),
        ({"stance_s": 0.1, "swing_s": -0.2}, "-0.2"),
        ({"stance_s": float("nan"), "swing_s": 0.2}, "nan"),
        ({"stance_s": 0.1, "swing_s": 0.2, "force_shape": (0.0, 0.0)}, "force_shape"),
        ({"stance_s": 0.1, "swing_s": 0.2, "alpha_theta_nm": -1.0}, "-1.0"),
    ],
)
def test_bad_inputs_raise(kwargs: dict[str, object], fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        BoundingPlan.from_timing(**kwargs)  # type: ignore[arg-type]
