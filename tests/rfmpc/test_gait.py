"""Tests of rfmpc.gait against hand-computed gait schedules.

The expected swing intervals below were worked out by hand from the rules "all legs in stance at t0;
leg i's cycle starts at t0 + offset_i * T; stance T_st then swing T_sw" and the preset timings of the
authors' code (``fcns/get_params.m``, ``fcns/fcn_FSM.m``). They are written out literally, never
computed with the code under test. Every table covers three periods from t0 = 0 (all toggles are
multiples of 5 ms).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rfmpc.errors import ConfigError
from rfmpc.gait import (
    BOUND,
    CRAWL,
    GAIT_PRESETS,
    GALLOP,
    PACE,
    RUNNING_TROT,
    STAND,
    WALKING_TROT,
    GaitParams,
    GaitSchedule,
    gait_preset,
)

FL, FR, HL, HR = 0, 1, 2, 3

# name -> (period [s], per-leg swing intervals [lift-off, touchdown) for t0 = 0 over [0, 3T)).
EXPECTED_SWINGS: dict[str, tuple[float, tuple[tuple[tuple[float, float], ...], ...]]] = {
    "stand": (1.0, ((), (), (), ())),
    # T = 0.45; FR, HL cycles start at 0.225.
    "walking_trot": (
        0.45,
        (
            ((0.30, 0.45), (0.75, 0.90), (1.20, 1.35)),
            ((0.525, 0.675), (0.975, 1.125)),
            ((0.525, 0.675), (0.975, 1.125)),
            ((0.30, 0.45), (0.75, 0.90), (1.20, 1.35)),
        ),
    ),
    # T = 0.32; FR, HL cycles start at 0.16.
    "running_trot": (
        0.32,
        (
            ((0.12, 0.32), (0.44, 0.64), (0.76, 0.96)),
            ((0.28, 0.48), (0.60, 0.80), (0.92, 1.12)),
            ((0.28, 0.48), (0.60, 0.80), (0.92, 1.12)),
            ((0.12, 0.32), (0.44, 0.64), (0.76, 0.96)),
        ),
    ),
    # T = 0.28; hind cycles start at 0.14.
    "bound": (
        0.28,
        (
            ((0.10, 0.28), (0.38, 0.56), (0.66, 0.84)),
            ((0.10, 0.28), (0.38, 0.56), (0.66, 0.84)),
            ((0.24, 0.42), (0.52, 0.70), (0.80, 0.98)),
            ((0.24, 0.42), (0.52, 0.70), (0.80, 0.98)),
        ),
    ),
    # T = 0.24; FR, HR cycles start at 0.12.
    "pace": (
        0.24,
        (
            ((0.12, 0.24), (0.36, 0.48), (0.60, 0.72)),
            ((0.24, 0.36), (0.48, 0.60)),
            ((0.12, 0.24), (0.36, 0.48), (0.60, 0.72)),
            ((0.24, 0.36), (0.48, 0.60)),
        ),
    ),
    # T = 0.28; cycles start at 0, 0.05, 0.13, 0.18 s.
    "gallop": (
        0.28,
        (
            ((0.08, 0.28), (0.36, 0.56), (0.64, 0.84)),
            ((0.13, 0.33), (0.41, 0.61), (0.69, 0.89)),
            ((0.21, 0.41), (0.49, 0.69), (0.77, 0.97)),
            ((0.26, 0.46), (0.54, 0.74), (0.82, 1.02)),
        ),
    ),
    # T = 0.4; cycles start at 0, 0.1, 0.2, 0.3 s.
    "crawl": (
        0.40,
        (
            ((0.3, 0.4), (0.7, 0.8), (1.1, 1.2)),
            ((0.4, 0.5), (0.8, 0.9)),
            ((0.5, 0.6), (0.9, 1.0)),
            ((0.6, 0.7), (1.0, 1.1)),
        ),
    ),
}

T0_VALUES = (0.0, 0.7, 123.456)


def _oracle(name: str, t_rel: np.ndarray) -> np.ndarray:
    """(len(t_rel), 4) expected stance flags from the hand-written table (t_rel = t - t0)."""
    _, swings = EXPECTED_SWINGS[name]
    stance = np.ones((t_rel.size, 4), dtype=bool)
    for leg, intervals in enumerate(swings):
        for lo, hi in intervals:
            stance[(t_rel >= lo) & (t_rel < hi), leg] = False
    return stance


def _samples(name: str) -> np.ndarray:
    """Relative sample times over three periods, 0.5 ms apart, 0.25 ms away from every toggle."""
    period, _ = EXPECTED_SWINGS[name]
    return 0.00025 + 0.0005 * np.arange(round(3 * period / 0.0005))


def _stance_intervals(t_rel: np.ndarray, flags: np.ndarray) -> list[tuple[float, float]]:
    """Maximal runs of True in flags, as (first sample, last sample) times."""
    runs = []
    start = None
    for k, f in enumerate(flags):
        if f and start is None:
            start = t_rel[k]
        if not f and start is not None:
            runs.append((start, t_rel[k - 1]))
            start = None
    if start is not None:
        runs.append((start, t_rel[-1]))
    return runs


def _runs_between(t_rel: np.ndarray, flags: np.ndarray, lo: float, hi: float) -> list[tuple[float, float]]:
    """Runs of True fully inside (lo, hi), rounded to the nearest 5 ms toggle grid."""
    out = []
    for a, b in _stance_intervals(t_rel, flags):
        a0, b0 = round((a - 0.00025) / 0.005) * 0.005, round((b + 0.00025) / 0.005) * 0.005
        if a0 > lo and b0 < hi:
            out.append((round(a0, 6), round(b0, 6)))
    return out


def test_presets_registry() -> None:
    assert set(GAIT_PRESETS) == {"stand", "walking_trot", "running_trot", "bound", "pace", "gallop", "crawl"}
    assert set(EXPECTED_SWINGS) == set(GAIT_PRESETS)
    for name, params in GAIT_PRESETS.items():
        assert params.name == name
        assert gait_preset(name) is params
    assert gait_preset("stand") is STAND and gait_preset("walking_trot") is WALKING_TROT


def test_preset_timings() -> None:
    # (T_st, T_sw, offsets) written out by hand from the code's settings.
    expected = {
        "walking_trot": (0.3, 0.15, (0.0, 0.5, 0.5, 0.0)),
        "running_trot": (0.12, 0.2, (0.0, 0.5, 0.5, 0.0)),
        "bound": (0.1, 0.18, (0.0, 0.0, 0.5, 0.5)),
        "pace": (0.12, 0.12, (0.0, 0.5, 0.0, 0.5)),
        "gallop": (0.08, 0.2, (0.0, 0.05 / 0.28, 0.13 / 0.28, 0.18 / 0.28)),
        "crawl": (0.3, 0.1, (0.0, 0.25, 0.5, 0.75)),
    }
    for name, (t_st, t_sw, offsets) in expected.items():
        p = GAIT_PRESETS[name]
        assert not p.always_stance
        assert p.stance_s == pytest.approx(t_st) and p.swing_s == pytest.approx(t_sw)
        assert p.offsets == pytest.approx(offsets, abs=1e-12)
        assert p.period_s == pytest.approx(t_st + t_sw)
        assert p.duty_factor == pytest.approx(t_st / (t_st + t_sw))
    assert STAND.always_stance and STAND.duty_factor == 1.0
    assert WALKING_TROT.duty_factor == pytest.approx(2.0 / 3.0)
    assert PACE.duty_factor == pytest.approx(0.5)


@pytest.mark.parametrize("t0", T0_VALUES)
@pytest.mark.parametrize("name", sorted(EXPECTED_SWINGS))
def test_contact_sequence_matches_hand_table(name: str, t0: float) -> None:
    sched = GaitSchedule(gait_preset(name), t0_s=t0)
    t_rel = _samples(name)
    got = sched.in_stance(t0 + t_rel)
    assert got.shape == (t_rel.size, 4) and got.dtype == bool
    expected = _oracle(name, t_rel)
    bad = np.argwhere(got != expected)
    assert bad.size == 0, f"{name}: first mismatch at t-t0={t_rel[bad[0, 0]]:.5f}, leg {bad[0, 1]}"
    # Scalar calls agree with the vectorised one.
    for k in range(0, t_rel.size, 37):
        np.testing.assert_array_equal(sched.in_stance(t0 + float(t_rel[k])), expected[k])


@pytest.mark.parametrize("t0", T0_VALUES)
@pytest.mark.parametrize("name", sorted(EXPECTED_SWINGS))
def test_switching_times(name: str, t0: float) -> None:
    """Each leg's state changes exactly at the listed lift-off / touchdown times."""
    sched = GaitSchedule(gait_preset(name), t0_s=t0)
    t_rel = _samples(name)
    flags = sched.in_stance(t0 + t_rel)
    _, swings = EXPECTED_SWINGS[name]
    end = t_rel[-1]
    for leg in range(4):
        changes = np.nonzero(np.diff(flags[:, leg].astype(int)))[0]
        detected = [round(0.5 * (t_rel[k] + t_rel[k + 1]), 6) for k in changes]
        expected = sorted(x for iv in swings[leg] for x in iv if x < end)
        assert detected == pytest.approx(expected, abs=1e-9), f"{name} leg {leg}"
        # Left-closed intervals: at a lift-off the leg is in swing, at a touchdown in stance; a time a
        # hair before the instant (float round-off) counts as the instant, 1 us before does not.
        for lo, hi in swings[leg]:
            for t_sw, state_after in ((lo, False), (hi, True)):
                if t_sw >= end:
                    continue
                assert bool(sched.in_stance(t0 + t_sw)[leg]) is state_after, (name, leg, t_sw)
                assert bool(sched.in_stance(t0 + t_sw - 1e-12)[leg]) is state_after, (name, leg, t_sw)
                assert bool(sched.in_stance(t0 + t_sw + 1e-6)[leg]) is state_after, (name, leg, t_sw)
                assert bool(sched.in_stance(t0 + t_sw - 1e-6)[leg]) is (not state_after), (name, leg, t_sw)


def _legs_in_stance(sched: GaitSchedule, t: float) -> set[int]:
    return {int(i) for i in np.nonzero(sched.in_stance(t))[0]}


def test_walking_trot_windows() -> None:
    s = GaitSchedule(WALKING_TROT)
    assert _legs_in_stance(s, 0.1) == {FL, FR, HL, HR}
    assert _legs_in_stance(s, 0.35) == {FR, HL}
    assert _legs_in_stance(s, 0.49) == {FL, FR, HL, HR}  # 75 ms four-leg overlap 0.45-0.525
    assert _legs_in_stance(s, 0.6) == {FL, HR}
    assert _legs_in_stance(s, 0.7) == {FL, FR, HL, HR}  # overlap 0.675-0.75
    assert _legs_in_stance(s, 0.8) == {FR, HL}
    t_rel = _samples("walking_trot")
    all4 = s.in_stance(t_rel).all(axis=1)
    assert _runs_between(t_rel, all4, 0.3, 1.35) == [(0.45, 0.525), (0.675, 0.75), (0.9, 0.975), (1.125, 1.2)]
    # Never fewer than the two legs of one diagonal pair.
    assert s.in_stance(t_rel).sum(axis=1).min() == 2


def test_running_trot_flight_phases() -> None:
    s = GaitSchedule(RUNNING_TROT)
    t_rel = _samples("running_trot")
    st = s.in_stance(t_rel)
    flight = ~st.any(axis=1)
    flights = _runs_between(t_rel, flight, 0.0, 0.96)
    assert flights == [(0.28, 0.32), (0.44, 0.48), (0.60, 0.64), (0.76, 0.80)]
    assert all(b - a == pytest.approx(0.04) for a, b in flights)
    # Outside flights only diagonal pairs are on the ground.
    on = st[~flight]
    assert all(set(np.nonzero(r)[0]) in ({FL, HR}, {FR, HL}, {FL, FR, HL, HR}) for r in on)
    assert _legs_in_stance(s, 0.50) == {FR, HL} and _legs_in_stance(s, 0.34) == {FL, HR}


def test_bound_sequence() -> None:
    s = GaitSchedule(BOUND)
    t_rel = _samples("bound")
    st = s.in_stance(t_rel)
    flights = _runs_between(t_rel, ~st.any(axis=1), 0.0, 0.84)
    assert flights == [(0.24, 0.28), (0.38, 0.42), (0.52, 0.56), (0.66, 0.70)]
    t_air = (BOUND.swing_s - BOUND.stance_s) / 2.0
    assert all(b - a == pytest.approx(t_air) for a, b in flights)
    # Steady state: front stance, flight, hind stance, flight.
    assert _legs_in_stance(s, 0.33) == {FL, FR}
    assert _legs_in_stance(s, 0.40) == set()
    assert _legs_in_stance(s, 0.47) == {HL, HR}
    assert _legs_in_stance(s, 0.54) == set()
    assert _legs_in_stance(s, 0.61) == {FL, FR}
    np.testing.assert_array_equal(st[:, FL], st[:, FR])
    np.testing.assert_array_equal(st[:, HL], st[:, HR])


def test_pace_lateral_pairs() -> None:
    s = GaitSchedule(PACE)
    t_rel = _samples("pace")
    st = s.in_stance(t_rel)
    np.testing.assert_array_equal(st[:, FL], st[:, HL])
    np.testing.assert_array_equal(st[:, FR], st[:, HR])
    later = t_rel > 0.12
    # After the first lift-off, exactly one lateral pair is on the ground, alternating.
    np.testing.assert_array_equal(st[later, FL], ~st[later, FR])
    assert _legs_in_stance(s, 0.05) == {FL, FR, HL, HR}
    assert _legs_in_stance(s, 0.18) == {FR, HR}
    assert _legs_in_stance(s, 0.30) == {FL, HL}
    assert _legs_in_stance(s, 0.24) == {FL, HL}  # exact switching instant: touchdown / lift-off


def test_gallop_sequence() -> None:
    s = GaitSchedule(GALLOP)
    # Second period (0.28 - 0.56): FL; FL+FR; FR; HL; HL+HR; HR; flight.
    windows = [
        (0.30, {FL}),
        (0.345, {FL, FR}),
        (0.385, {FR}),
        (0.43, {HL}),
        (0.475, {HL, HR}),
        (0.52, {HR}),
        (0.55, set()),
        (0.58, {FL}),
    ]
    for t, legs in windows:
        assert _legs_in_stance(s, t) == legs, t
    t_rel = _samples("gallop")
    flights = _runs_between(t_rel, ~s.in_stance(t_rel).any(axis=1), 0.0, 0.84)
    # HR lifts off 0.26 (first period) / 0.54, FL touches down 0.28 / 0.56: 20 ms flights.
    assert flights == [(0.26, 0.28), (0.54, 0.56)]
    # Touchdown order in steady state: FL 0.28, FR 0.33, HL 0.41, HR 0.46.
    for leg, td in ((FL, 0.28), (FR, 0.33), (HL, 0.41), (HR, 0.46)):
        assert s.in_stance(td)[leg] and not s.in_stance(td - 1e-4)[leg]


def test_crawl_sequence() -> None:
    s = GaitSchedule(CRAWL)
    t_rel = _samples("crawl")
    st = s.in_stance(t_rel)
    later = t_rel > 0.3
    assert (st[later].sum(axis=1) == 3).all()
    assert (st[~later].all(axis=1)).all()
    order = [int(np.nonzero(~s.in_stance(t))[0][0]) for t in (0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.95)]
    assert order == [FL, FR, HL, HR, FL, FR, HL]


@pytest.mark.parametrize("t0", (0.0, 2.5))
def test_stand_is_all_stance(t0: float) -> None:
    s = GaitSchedule(STAND, t0_s=t0)
    t = t0 + np.linspace(-1.0, 50.0, 2001)
    assert s.in_stance(t).all()
    assert s.contact_schedule(t0 + 3.3, 10, 0.05).all()
    assert s.contact_schedule(t0 + 3.3, 10, 0.05).shape == (10, 4)
    np.testing.assert_array_equal(s.phase(1.0), np.zeros(4))
    np.testing.assert_array_equal(s.swing_progress(1.0), np.zeros(4))
    np.testing.assert_array_equal(s.time_to_touchdown(1.0), np.zeros(4))
    assert np.isinf(s.time_to_liftoff(1.0)).all()


@pytest.mark.parametrize("name", sorted(GAIT_PRESETS))
def test_contact_schedule_equals_sampled_in_stance(name: str) -> None:
    rng = np.random.default_rng(7)
    for t0 in (0.0, 0.37):
        s = GaitSchedule(gait_preset(name), t0_s=t0)
        for _ in range(40):
            t = float(rng.uniform(t0 - 0.2, t0 + 3.0))
            n = int(rng.integers(1, 15))
            dt = float(rng.choice([0.005, 0.01, 0.02, 0.03, 0.04, 0.08]))
            sched = s.contact_schedule(t, n, dt)
            assert sched.shape == (n, 4) and sched.dtype == bool
            expected = np.array([s.in_stance(t + k * dt) for k in range(n)])
            np.testing.assert_array_equal(sched, expected)


def test_contact_schedule_hand_values() -> None:
    # Walking trot horizon of the code: N = 6, T_pred = 0.08, from t = 0.26.
    s = GaitSchedule(WALKING_TROT)
    got = s.contact_schedule(0.26, 6, 0.08)
    # times 0.26, 0.34, 0.42, 0.50, 0.58, 0.66
    expected = np.array(
        [
            [1, 1, 1, 1],
            [0, 1, 1, 0],
            [0, 1, 1, 0],
            [1, 1, 1, 1],
            [1, 0, 0, 1],
            [1, 0, 0, 1],
        ],
        dtype=bool,
    )
    np.testing.assert_array_equal(got, expected)
    # Bound horizon of the code: N = 7, T_pred = 0.02, from t = 0.30 (times 0.30 .. 0.42).
    got = GaitSchedule(BOUND).contact_schedule(0.30, 7, 0.02)
    expected = np.array(
        [
            [1, 1, 0, 0],
            [1, 1, 0, 0],
            [1, 1, 0, 0],
            [1, 1, 0, 0],
            [0, 0, 0, 0],
            [0, 0, 0, 0],
            [0, 0, 1, 1],
        ],
        dtype=bool,
    )
    np.testing.assert_array_equal(got, expected)


def test_periodic_boundaries_robust_to_rounding() -> None:
    s = GaitSchedule(WALKING_TROT)
    for k in range(1, 30):
        for t in (k * 0.45, sum([0.45] * k), 0.45 * k - 1e-13, 0.45 * k + 1e-13):
            st = s.in_stance(t)
            assert st[FL] and st[HR], (k, t)  # FL, HR touch down exactly at multiples of T
            assert s.phase(t)[FL] == pytest.approx(0.0, abs=1e-8)
            assert s.stance_progress(t)[FL] == pytest.approx(0.0, abs=1e-8)
            assert s.time_to_liftoff(t)[FL] == pytest.approx(0.3, abs=1e-8)


def test_phase_and_progress_hand_values() -> None:
    s = GaitSchedule(WALKING_TROT, t0_s=1.0)
    # t - t0 = 0.375: FL/HR half-way through the first swing (0.30-0.45); FR/HL in the lengthened
    # first stance [0, 0.525) with cycle start 0.225.
    t = 1.375
    np.testing.assert_array_equal(s.in_stance(t), [False, True, True, False])
    np.testing.assert_allclose(s.phase(t), [0.375 / 0.45, 0.15 / 0.45, 0.15 / 0.45, 0.375 / 0.45], atol=1e-8)
    np.testing.assert_allclose(s.swing_progress(t), [0.5, 0.0, 0.0, 0.5], atol=1e-8)
    np.testing.assert_allclose(s.stance_progress(t), [0.0, 0.375 / 0.525, 0.375 / 0.525, 0.0], atol=1e-8)
    np.testing.assert_allclose(s.time_to_touchdown(t), [0.075, 0.0, 0.0, 0.075], atol=1e-8)
    np.testing.assert_allclose(s.time_to_liftoff(t), [0.0, 0.15, 0.15, 0.0], atol=1e-8)
    # Before FR/HL's cycle start the phase is 0.
    np.testing.assert_allclose(s.phase(1.1), [0.1 / 0.45, 0.0, 0.0, 0.1 / 0.45], atol=1e-8)
    # t - t0 = 0.6: FL/HR in their second stance (0.45-0.75), FR/HL in swing (0.525-0.675).
    t = 1.6
    np.testing.assert_allclose(s.phase(t), [0.15 / 0.45, 0.375 / 0.45, 0.375 / 0.45, 0.15 / 0.45], atol=1e-8)
    np.testing.assert_allclose(s.stance_progress(t), [0.5, 0.0, 0.0, 0.5], atol=1e-8)
    np.testing.assert_allclose(s.swing_progress(t), [0.0, 0.5, 0.5, 0.0], atol=1e-8)
    np.testing.assert_allclose(s.time_to_liftoff(t), [0.15, 0.0, 0.0, 0.15], atol=1e-8)
    np.testing.assert_allclose(s.time_to_touchdown(t), [0.0, 0.075, 0.075, 0.0], atol=1e-8)
    # Before t0 every leg stands; time to lift-off counts from t.
    np.testing.assert_array_equal(s.in_stance(0.5), [True] * 4)
    np.testing.assert_allclose(s.time_to_liftoff(0.5), [0.8, 1.025, 1.025, 0.8], atol=1e-8)
    np.testing.assert_allclose(s.stance_progress(0.5), np.zeros(4), atol=1e-12)
    np.testing.assert_allclose(s.cycle_start_s, [1.0, 1.225, 1.225, 1.0], atol=1e-12)
    # Gallop, t = 0.45: HR swinging since 0.26 (T_sw 0.2), HL in stance since 0.41 (T_st 0.08).
    g = GaitSchedule(GALLOP)
    np.testing.assert_allclose(g.swing_progress(0.45), [0.09 / 0.2, 0.04 / 0.2, 0.0, 0.19 / 0.2], atol=1e-8)
    np.testing.assert_allclose(g.stance_progress(0.45), [0.0, 0.0, 0.5, 0.0], atol=1e-8)
    np.testing.assert_allclose(g.time_to_touchdown(0.45), [0.11, 0.16, 0.0, 0.01], atol=1e-8)


@pytest.mark.parametrize("name", sorted(set(GAIT_PRESETS) - {"stand"}))
def test_progress_ranges_and_consistency(name: str) -> None:
    p = gait_preset(name)
    s = GaitSchedule(p, t0_s=0.2)
    t = 0.2 + np.linspace(-0.3, 3.0, 6607)
    st = s.in_stance(t)
    ph, sw, sp = s.phase(t), s.swing_progress(t), s.stance_progress(t)
    ttl, ttd = s.time_to_liftoff(t), s.time_to_touchdown(t)
    assert ((ph >= 0.0) & (ph < 1.0)).all()
    assert ((sw >= 0.0) & (sw <= 1.0)).all() and ((sp >= 0.0) & (sp <= 1.0)).all()
    assert (sw[st] == 0.0).all() and (sp[~st] == 0.0).all()
    assert (ttd[st] == 0.0).all() and (ttl[~st] == 0.0).all()
    assert (ttl[st] > 0.0).all() and (ttd[~st] > 0.0).all()
    # In swing, elapsed + remaining = T_sw.
    np.testing.assert_allclose((sw * p.swing_s + ttd)[~st], p.swing_s, atol=1e-8)
    # The state really flips after the remaining time, and not before.
    for k in range(0, t.size, 97):
        for leg in range(4):
            rem = ttl[k, leg] if st[k, leg] else ttd[k, leg]
            assert bool(s.in_stance(t[k] + rem - 1e-6)[leg]) is bool(st[k, leg])
            assert bool(s.in_stance(t[k] + rem)[leg]) is not bool(st[k, leg])


@pytest.mark.parametrize(
    "kwargs",
    [
        {"stance_s": 0.0},
        {"stance_s": -0.1},
        {"swing_s": 0.0},
        {"swing_s": math.nan},
        {"stance_s": math.inf},
        {"stance_s": "fast"},
        {"offsets": (0.0, 0.5, 0.5)},
        {"offsets": (0.0, 0.5, 0.5, 0.0, 0.0)},
        {"offsets": (0.0, 0.5, 1.0, 0.0)},
        {"offsets": (0.0, -0.1, 0.5, 0.0)},
        {"offsets": (0.0, math.nan, 0.5, 0.0)},
        {"offsets": 0.5},
        {"name": ""},
    ],
)
def test_bad_params_raise(kwargs: dict) -> None:
    base = {"name": "x", "stance_s": 0.3, "swing_s": 0.15, "offsets": (0.0, 0.5, 0.5, 0.0)}
    base.update(kwargs)
    with pytest.raises(ConfigError):
        GaitParams(**base)


def test_bad_params_message_names_value() -> None:
    with pytest.raises(ConfigError, match=r"-0\.25"):
        GaitParams("x", stance_s=-0.25, swing_s=0.1, offsets=(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match=r"1\.5"):
        GaitParams("x", stance_s=0.2, swing_s=0.1, offsets=(0.0, 1.5, 0.0, 0.0))


def test_always_stance_params() -> None:
    GaitParams("pose", stance_s=0.0, swing_s=0.0, offsets=(0.0,) * 4, always_stance=True)
    with pytest.raises(ConfigError):
        GaitParams("pose", stance_s=-1.0, swing_s=0.0, offsets=(0.0,) * 4, always_stance=True)
    with pytest.raises(ConfigError):
        GaitParams("pose", stance_s=math.nan, swing_s=0.0, offsets=(0.0,) * 4, always_stance=True)


def test_params_frozen_and_normalised() -> None:
    p = GaitParams("x", stance_s=1, swing_s=1, offsets=[0, 0.5, 0.5, 0])  # type: ignore[arg-type]
    assert p.offsets == (0.0, 0.5, 0.5, 0.0) and isinstance(p.offsets, tuple)
    assert isinstance(p.stance_s, float) and p.period_s == 2.0
    with pytest.raises(AttributeError):
        p.stance_s = 0.5  # type: ignore[misc]


def test_unknown_preset_lists_names() -> None:
    with pytest.raises(ConfigError) as info:
        gait_preset("gallopp")
    msg = str(info.value)
    assert "gallopp" in msg
    for name in ("stand", "walking_trot", "running_trot", "bound", "pace", "gallop", "crawl"):
        assert name in msg


def test_bad_schedule_arguments() -> None:
    s = GaitSchedule(WALKING_TROT)
    for n in (0, -3, 2.0, True):
        with pytest.raises(ConfigError):
            s.contact_schedule(0.0, n, 0.01)  # type: ignore[arg-type]
    for dt in (0.0, -0.01, math.nan, math.inf):
        with pytest.raises(ConfigError):
            s.contact_schedule(0.0, 5, dt)
    with pytest.raises(ConfigError):
        s.contact_schedule(math.nan, 5, 0.01)
    with pytest.raises(ConfigError):
        s.in_stance(math.inf)
    with pytest.raises(ConfigError):
        GaitSchedule(WALKING_TROT, t0_s=math.nan)
    with pytest.raises(ConfigError):
        GaitSchedule("walking_trot", 0.0)  # type: ignore[arg-type]
    assert s.contact_schedule(0.0, np.int64(3), 0.01).shape == (3, 4)


def test_retimed_schedule_continues_every_leg_where_it_is():
    schedule = GaitSchedule(WALKING_TROT, 0.0)
    faster = GaitParams("faster", stance_s=0.2, swing_s=0.1, offsets=(0.0, 0.5, 0.5, 0.0))
    for t in (0.6, 0.77, 1.234):  # after the start-up stance (0.525 s)
        new = schedule.retimed(faster, t)
        np.testing.assert_array_equal(new.in_stance(t), schedule.in_stance(t))
        stance = schedule.in_stance(t)
        np.testing.assert_allclose(
            np.where(stance, new.stance_progress(t), new.swing_progress(t)),
            np.where(stance, schedule.stance_progress(t), schedule.swing_progress(t)),
            atol=1e-9,
        )
        # the rest of the current phase and every later one follow the new durations
        remaining = np.where(
            stance, (1.0 - schedule.stance_progress(t)) * 0.2, (1.0 - schedule.swing_progress(t)) * 0.1
        )
        to_switch = np.where(stance, new.time_to_liftoff(t), new.time_to_touchdown(t))
        np.testing.assert_allclose(to_switch, remaining, atol=1e-9)
        later = t + remaining.max() + 0.3  # one full new period after every leg switched
        np.testing.assert_array_equal(new.in_stance(later), new.in_stance(later - 0.3))


def test_retimed_into_stand_holds_every_leg_down():
    schedule = GaitSchedule(WALKING_TROT, 0.0)
    assert schedule.retimed(STAND, 0.4).in_stance(0.5).all()


def test_retiming_waits_for_every_leg_to_have_lifted_off_once():
    schedule = GaitSchedule(WALKING_TROT, 0.0)
    end = schedule.startup_end_s
    assert end == pytest.approx(0.5 * WALKING_TROT.period_s + WALKING_TROT.stance_s)
    liftoffs = [t for t in np.arange(0.0, end + 0.01, 0.001) if not schedule.in_stance(t).all()]
    assert liftoffs and schedule.in_stance(end - 0.002)[[1, 2]].all()  # FR, HL still waiting
    with pytest.raises(ConfigError, match="first stance"):
        schedule.retimed(WALKING_TROT, 0.04)
    # just after start-up the diagonal pairs keep their half-period offset
    retimed = schedule.retimed(GaitParams("slower", 0.33, 0.165, WALKING_TROT.offsets), end + 0.001)
    pairs = retimed.params.offsets
    assert abs(pairs[0] - pairs[3]) < 1e-9 and abs(pairs[1] - pairs[2]) < 1e-9
    assert abs(((pairs[1] - pairs[0]) % 1.0) - 0.5) < 1e-3
    assert schedule.retimed(STAND, 0.04).in_stance(0.1).all()  # standing still is always possible
