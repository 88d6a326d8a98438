"""deploy.supervisor: damping by default, latched faults and the explicit re-arm with its ramp, each
state check, the watchdogs, the command gate, the config schema, and a fuzzed event sequence."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from deploy.protocol import MODE_ACTIVE, MODE_DAMP, Header, StateFrame
from deploy.supervisor import (
    LOOPBACK_SIM_LIMITS,
    Fault,
    Mode,
    SafetyConfig,
    SafetyConfigError,
    SafetySupervisor,
)
from rfmpc.stack import JointCommand
from tests.fuzzing import FUZZ

STAND = np.tile([0.0, 0.9, -1.6], 4)
CONFIG = SafetyConfig()
T_C = CONFIG.control_period_s


def state(**changes) -> StateFrame:
    values = {
        "q": STAND.copy(), "dq": np.zeros(12), "tau_est": np.zeros(12), "temp": np.full(12, 40.0),
        "quat_wxyz": np.array([1.0, 0.0, 0.0, 0.0]), "gyro": np.zeros(3), "acc": np.array([0.0, 0.0, 9.81]),
        "vbus": 24.0, "ibus": 1.0,
    }  # fmt: skip
    values.update(changes)
    return StateFrame(Header(1, 1), **values)


def observe(sup: SafetySupervisor, t: float, frame: StateFrame):
    """``sup.observe`` of ``frame`` sampled at ``t`` on the robot's clock."""
    return sup.observe(t, replace(frame, robot_tick=round(t / CONFIG.robot_tick_s) % 2**32))


def wanted(tau: float = 1.0, **changes) -> JointCommand:
    values = {"q_des": STAND.copy(), "dq_des": np.zeros(12), "kp": np.full(12, 5.0), "kd": np.full(12, 0.3),
              "tau_ff": np.full(12, tau)}  # fmt: skip
    values.update(changes)
    return JointCommand(**values)


def is_damping(sent) -> bool:
    mode, cmd = sent
    return (
        mode == MODE_DAMP and not cmd.kp.any() and not cmd.tau_ff.any()
        and np.array_equal(cmd.kd, np.full(12, CONFIG.kd_safe))
    )  # fmt: skip


def armed(t0: float = 0.0) -> tuple[SafetySupervisor, float]:
    """A supervisor armed at ``t0`` and through its ramp, with states and heartbeats every tick."""
    sup = SafetySupervisor(CONFIG, STAND)
    sup.heartbeat(t0)
    observe(sup, t0, state())
    assert sup.arm(t0), sup.refusal
    t = t0
    while sup.mode is not Mode.ACTIVE:
        t += T_C
        sup.heartbeat(t)
        observe(sup, t, state())
        sup.command(t, wanted())
    return sup, t


def test_damping_by_default_and_a_command_passes_only_after_arming_and_the_ramp():
    sup = SafetySupervisor(CONFIG, STAND)
    sup.heartbeat(0.0)
    observe(sup, 0.0, state(q=STAND + 0.2))
    for k in range(5):
        assert is_damping(sup.command(k * T_C, wanted()))  # never armed: the controller does not pass
    assert sup.arm(0.0) and sup.mode is Mode.RAMPING
    targets, t = [], 0.0
    while sup.mode is Mode.RAMPING:
        t += T_C
        sup.heartbeat(t)
        observe(sup, t, state(q=STAND + 0.2))
        mode, cmd = sup.command(t, wanted(tau=2.0))
        if sup.mode is Mode.RAMPING:
            assert mode == MODE_ACTIVE and not cmd.tau_ff.any() and (cmd.kp == CONFIG.stand_kp).all()
            targets.append(cmd.q_des[1])
    assert t >= CONFIG.ramp_s - 1e-9  # the ramp lasted its whole second
    assert np.all(np.diff(targets) <= 1e-12) and targets[0] == pytest.approx(STAND[1] + 0.2, abs=1e-3)
    mode, cmd = sup.command(t, wanted(tau=2.0))
    assert mode == MODE_ACTIVE and (cmd.tau_ff == 2.0).all()


@pytest.mark.parametrize(
    ("fault", "bad_state"),
    [
        (Fault.IMU_INVALID, state(quat_wxyz=np.array([1.5, 0.0, 0.0, 0.0]))),  # B2: norm 1.5
        (Fault.IMU_INVALID, state(quat_wxyz=np.zeros(4))),  # B2: zero norm
        (Fault.IMU_INVALID, state(gyro=np.array([1e3, 0.0, 0.0]))),  # B2
        (Fault.IMU_INVALID, state(acc=np.array([0.0, 0.0, 160.0]))),  # B2: saturated
        (Fault.IMU_INVALID, state(gyro=np.array([math.nan, 0.0, 0.0]))),
        (Fault.ENCODER_JUMP, state(q=STAND + np.eye(12)[4] * 0.3)),  # B3
        (Fault.JOINT_SPEED, state(dq=np.eye(12)[7] * 45.0)),  # B4
        (Fault.JOINT_RANGE, state(q=np.where(np.arange(12) == 0, 0.8, STAND))),  # B5 (abad max 0.7)
        (Fault.OVER_TEMPERATURE, state(temp=np.where(np.arange(12) == 3, 90.0, 40.0))),  # B6
        (Fault.BATTERY, state(vbus=19.0)),  # B8
        (
            Fault.TILT,
            state(quat_wxyz=np.array([math.cos(0.55), math.sin(0.55), 0.0, 0.0])),
        ),  # F1: 1.1 rad roll
        (Fault.ROBOT, state(fault_bits=4)),
    ],
)
def test_each_state_fault_gives_damping_in_the_same_tick_and_latches(fault, bad_state):
    sup, t = armed()
    t += T_C
    sup.heartbeat(t)
    assert fault & observe(sup, t, bad_state)
    assert is_damping(sup.command(t, wanted())) and sup.mode is Mode.DISARMED
    for _ in range(3):  # the state is good again: still damping, still latched
        t += T_C
        sup.heartbeat(t)
        observe(sup, t, state())
        assert is_damping(sup.command(t, wanted())) and fault & sup.faults
    assert not sup.arm(t) and "latched" in sup.refusal
    assert sup.clear_faults(t) and sup.arm(t) and sup.mode is Mode.RAMPING  # explicit re-arm: ramp first
    assert sup.command(t + T_C, wanted())[1].tau_ff.sum() == 0.0


def test_a_frozen_imu_while_the_joints_move_is_a_fault_but_one_at_rest_is_not():
    sup, t = armed()
    moving = state(dq=np.full(12, 2.0))
    for _ in range(6):  # 24 ms of the same IMU sample at rest: fine
        t += T_C
        sup.heartbeat(t)
        assert not observe(sup, t, state())
    frozen_at = None
    for k in range(6):
        t += T_C
        sup.heartbeat(t)
        if observe(sup, t, replace(moving, q=STAND + 0.008 * (k + 1))) & Fault.IMU_FROZEN:
            frozen_at = k
            break
    assert frozen_at is not None and (frozen_at + 1) * T_C >= CONFIG.imu_freeze_s - 1e-9
    assert (frozen_at + 1) * T_C <= CONFIG.imu_freeze_s + T_C  # flagged within one tick of 10 ms


def test_a_stale_state_stream_gives_damping_within_the_timeout_and_one_tick():
    sup, t = armed()
    last_state = t
    first_damping = None
    for k in range(1, 10):
        sup.heartbeat(t + k * T_C)
        if is_damping(sup.command(t + k * T_C, wanted())):
            first_damping = k * T_C
            break
    assert first_damping is not None and first_damping <= CONFIG.state_timeout_s + T_C + 1e-9
    assert sup.faults & Fault.STATE_STALE and t + first_damping - last_state > CONFIG.state_timeout_s


def test_the_estop_latches_and_its_release_alone_resumes_nothing_and_a_silent_heartbeat_is_a_fault():
    sup, t = armed()
    sup.press_estop()
    assert is_damping(sup.command(t, wanted()))
    sup.release_estop()
    for _ in range(3):
        t += T_C
        sup.heartbeat(t)
        observe(sup, t, state())
        assert is_damping(sup.command(t, wanted()))
    sup.press_estop()
    assert not sup.clear_faults(t) and "e-stop" in sup.refusal
    sup.release_estop()
    assert sup.clear_faults(t) and sup.arm(t)
    sup, t = armed()
    for k in range(1, 200):  # states keep coming, the heartbeat does not
        observe(sup, t + k * T_C, state())
        sent = sup.command(t + k * T_C, wanted())
        if is_damping(sent):
            assert k * T_C > CONFIG.heartbeat_timeout_s - T_C and sup.faults & Fault.HEARTBEAT
            break
    else:
        pytest.fail("a silent e-stop heartbeat never gave damping")


def test_the_gate_clips_moderate_excess_and_faults_on_non_finite_or_wild_commands():
    sup, t = armed()
    mode, cmd = sup.command(t, wanted(tau=1.5 * CONFIG.tau_max_nm, q_des=STAND + np.eye(12)[0] * 2.0))
    assert mode == MODE_ACTIVE and np.abs(cmd.tau_ff).max() == CONFIG.tau_max_nm and cmd.q_des[0] == 0.7
    assert sup.counters["clipped_torque"] == 1 and sup.counters["clamped_target"] == 1
    for bad in (
        wanted(tau=2.5 * CONFIG.tau_max_nm), wanted(kp=np.full(12, -1.0)), wanted(kd=np.full(12, 1e3)),
        wanted(q_des=np.full(12, math.nan)), wanted(tau_ff=np.full(12, math.inf)), wanted(kp=np.zeros(11)),
        None,
    ):  # fmt: skip
        sup, t = armed()
        assert is_damping(sup.command(t, bad)) and sup.faults & (Fault.COMMAND | Fault.CONTROLLER)


def test_arming_is_refused_on_an_unsafe_start():
    for bad, reason in (
        (state(q=np.where(np.arange(12) == 2, -3.0, STAND)), "JOINT_RANGE"),  # B5: a pose out of range
        (state(temp=np.full(12, 75.0)), "deg C"),  # B6: above T_warn
        (state(vbus=20.5), "battery"),  # B8: below V_low
        (state(quat_wxyz=np.array([math.cos(0.6), 0.0, math.sin(0.6), 0.0])), "TILT"),
    ):
        sup = SafetySupervisor(CONFIG, STAND)
        sup.heartbeat(0.0)
        observe(sup, 0.0, bad)
        assert not sup.arm(0.0) and reason in sup.refusal and sup.mode is Mode.DISARMED
    sup = SafetySupervisor(CONFIG, STAND)
    observe(sup, 0.0, state())
    assert not sup.arm(0.0) and "heartbeat" in sup.refusal
    sup.heartbeat(1.0)
    assert not sup.arm(1.0) and "fresh state" in sup.refusal


def test_a_config_that_does_not_validate_is_refused():
    for changes in (
        {"tau_max_nm": 0.0}, {"kd_safe": -0.1}, {"ramp_s": 0.5}, {"temp_warn_c": 90.0},
        {"vbus_crit_v": 22.0}, {"dq_max_radps": math.nan}, {"q_min_rad": (0.0,) * 11},
        {"q_max_rad": (-3.0,) * 12}, {"kd_max": 0.1}, {"heartbeat_timeout_s": "0.2"}, {"tilt_max_rad": 4.0},
        {"mpc_budget_s": 0.005}, {"step_deadline_s": 0.001}, {"step_deadline_s": 0.002},
        {"mpc_failures_max": 2.5}, {"mpc_failures_max": 0},
    ):  # fmt: skip
        with pytest.raises(SafetyConfigError):
            SafetyConfig(**changes)
    with pytest.raises(SafetyConfigError, match="unknown"):
        SafetyConfig.from_mapping({"tau_max": 12.0})
    assert SafetyConfig.from_mapping({"tau_max_nm": 10.0}).tau_max_nm == 10.0
    with pytest.raises(SafetyConfigError):
        SafetySupervisor(CONFIG, np.full(12, 5.0))  # a stand outside the joint range


# --- fuzzing: random event sequences ----------------------------------------------------------------
EVENTS = st.sampled_from(
    ["state"] * 8 + ["arm"] * 3 + ["clear", "release"] * 2
    + ["bad_state", "no_state", "estop", "nan_command", "big_command", "no_command"] + ["mpc_unsolved"] * 2
    + ["mpc_solved"]
)  # fmt: skip
"""Mostly quiet ticks, so that arming, the ramp and the active state are reached between faults."""


@FUZZ
@given(st.lists(st.tuples(EVENTS, st.sampled_from([T_C, 0.5])), min_size=1, max_size=60))
def test_fuzz_after_any_fault_only_damping_until_an_explicit_rearm_and_the_ramp(events):
    sup = SafetySupervisor(CONFIG, STAND)
    t, cleared_since_fault, armed_at = 0.0, False, None
    for event, dt in events:  # a tick, or half a second (so that ramps end)
        t += dt
        if event != "no_state":  # every other event comes with a state (a bad one: a flat battery)
            observe(sup, t, state(vbus=18.0) if event == "bad_state" else state())
            sup.heartbeat(t)
        if event == "estop":
            sup.press_estop()
        elif event == "release":
            sup.release_estop()
        elif event == "clear":
            cleared_since_fault = sup.clear_faults(t) or cleared_since_fault
        elif event == "arm" and sup.arm(t) and armed_at is None:
            armed_at = t
        elif event.startswith("mpc_"):
            sup.mpc_update(event == "mpc_solved")
        desired = {
            "nan_command": wanted(tau_ff=np.full(12, math.nan)), "big_command": wanted(tau=30.0),
            "no_command": None,
        }.get(event, wanted())  # fmt: skip
        faults_before = sup.faults
        mode, cmd = sup.command(t, desired)
        assert all(np.isfinite(part).all() for part in cmd)
        if sup.faults or faults_before:
            assert is_damping((mode, cmd))
        if sup.faults:
            cleared_since_fault, armed_at = False, None
        if mode == MODE_ACTIVE:
            assert armed_at is not None and not sup.faults
            assert (np.abs(cmd.tau_ff) <= CONFIG.tau_max_nm).all() and (cmd.kp <= CONFIG.kp_max).all()
            if t - armed_at < CONFIG.ramp_s - 1e-9:  # still in the ramp: the stand, not the controller
                assert not cmd.tau_ff.any() and (cmd.kp == CONFIG.stand_kp).all()
        else:
            assert is_damping((mode, cmd))


def test_a_stalled_loop_and_a_long_round_trip_latch_while_armed():
    """A2 (the controller's side) and A8: a control period beyond ``loop_stall_s`` or a round trip
    beyond ``latency_max_s`` gives damping, latched; a long round trip while disarmed does not."""
    sup = SafetySupervisor(CONFIG, STAND)
    sup.round_trip(1.0)
    assert not sup.faults
    for report, fault in ((lambda s: s.loop_period(CONFIG.loop_stall_s * 1.01), Fault.LOOP_STALL),
                          (lambda s: s.round_trip(CONFIG.latency_max_s * 1.01), Fault.LATENCY)):  # fmt: skip
        sup, t = armed()
        sup.loop_period(CONFIG.loop_stall_s)
        sup.round_trip(CONFIG.latency_max_s)
        assert not sup.faults
        report(sup)
        assert sup.faults == fault and is_damping(sup.command(t, wanted())) and sup.mode is Mode.DISARMED


def test_the_loopback_sim_limits_validate_and_hold_up_to_100_ms():
    config = SafetyConfig.from_mapping(LOOPBACK_SIM_LIMITS)
    assert config.mpc_failures_max * config.control_period_s == pytest.approx(0.1)
    assert (
        config.state_timeout_s > SafetyConfig().state_timeout_s and config.kd_safe == SafetyConfig().kd_safe
    )


def test_the_peaks_are_the_largest_values_that_passed_while_armed():
    sup = SafetySupervisor(CONFIG, STAND)
    sup.round_trip(1.0)
    sup.loop_period(1.0)
    assert sup.peaks == {"state_age_s": 0.0, "loop_period_s": 0.0, "round_trip_s": 0.0}  # disarmed
    sup, t = armed()
    for rtt, period in ((0.004, 0.0021), (0.009, 0.0019), (0.003, 0.0025)):
        sup.round_trip(rtt)
        sup.loop_period(period)
    sup.command(t + 0.005, wanted())  # 5 ms after the last state
    assert sup.peaks == pytest.approx({"state_age_s": 0.005, "loop_period_s": 0.0025, "round_trip_s": 0.009})
    sup.command(t + CONFIG.state_timeout_s + 0.001, wanted())
    assert sup.faults == Fault.STATE_STALE
    sup.round_trip(0.5)
    sup.command(t + 1.0, wanted())  # disarmed by the fault: no longer counted
    assert sup.peaks == pytest.approx({"state_age_s": 0.005, "loop_period_s": 0.0025, "round_trip_s": 0.009})


def test_unsolved_mpc_updates_are_held_up_to_the_limit_and_one_more_in_a_row_is_a_solver_fault():
    """C1, C2, C4 as the supervisor sees them: the MPC's fallback covers ``mpc_failures_max``
    unsolved updates in a row; a solved one resets the count; one more is damping, latched."""
    limit = CONFIG.mpc_failures_max
    sup = SafetySupervisor(CONFIG, STAND)
    for _ in range(2 * limit):  # disarmed: counted, no fault
        sup.mpc_update(False)
    assert not sup.faults and sup.counters["mpc_unsolved"] == 2 * limit
    sup, t = armed()
    for _ in range(3):
        for _ in range(limit):
            sup.mpc_update(False)
        sup.mpc_update(True)
    assert not sup.faults and not is_damping(sup.command(t, wanted()))
    for _ in range(limit):
        sup.mpc_update(False)
    assert not sup.faults
    sup.mpc_update(False)
    assert sup.faults == Fault.SOLVER and is_damping(sup.command(t, wanted())) and sup.mode is Mode.DISARMED
