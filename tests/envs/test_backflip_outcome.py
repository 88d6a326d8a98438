"""The outcome of one flip (:func:`envs.backflip_outcome.flip_outcome`) on hand-made logs: a perfect
flip that follows the 80 mm plan exactly, and variants of it that must not count as a landing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from envs.backflip_outcome import FlipLog, flip_outcome, kappa_inverse, monotonic_decreasing, unwrapped_log_y
from rfmpc import so3
from rfmpc.backflip import cached_plan
from rfmpc.mpc import MPCResult
from rfmpc.robot import JOINT_LIMITS_RAD
from rfmpc.solvers import QPStatus
from rfmpc.srb import BodyState

FOOT_LINKS = [3, 7, 11, 15]
FRONT, HIND = {3, 7}, {11, 15}
FOOT_FORCE_N = 13.5
TORQUE_LIMIT_NM = 33.5
KNEE_TORQUE_NM, HIP_TORQUE_NM, ABAD_TORQUE_NM = 0.2, 0.5, 0.1
STEP_S = 1e-3
JOINTS = ("abad", "hip", "knee")


@pytest.fixture(scope="module")
def plan():
    return cached_plan(80)


def perfect_flip(plan) -> dict:
    """The per-step signals of a flip that follows ``plan`` exactly, 0.1 s before the start to 0.8 s
    after the planned touchdown at 1 ms: the plan's CoM and attitude while it runs, its final attitude
    at rest after; feet touching as the plan's contact sequence says."""
    ends = plan.phase_end_s
    t = np.arange(-100, round((ends[2] + 0.8) / STEP_S) + 1) * STEP_S
    states = plan.sample(t)[0]  # clamped: the start state before 0, the final state after the end
    p = np.column_stack([states[:, 0], np.zeros(len(t)), states[:, 1]])
    theta = np.where(t <= plan.t[-1], states[:, 2], plan.states[-1, 2])
    v = np.column_stack([states[:, 3], np.zeros(len(t)), states[:, 4]])
    omega = np.column_stack([np.zeros(len(t)), states[:, 5], np.zeros(len(t))])
    at_rest = t > plan.t[-1]
    v[at_rest], omega[at_rest] = 0.0, 0.0
    touching = []
    for time in t:
        links = set()
        if time < ends[0]:
            links |= FRONT
        if time < ends[1]:
            links |= HIND
        if time >= ends[2]:
            links |= FRONT | HIND
        touching.append(links)
    tau = np.tile([ABAD_TORQUE_NM, HIP_TORQUE_NM, KNEE_TORQUE_NM], (len(t), 4))
    return {
        "t": t, "p": p, "v": v, "theta": theta, "omega": omega,
        "q": np.tile([0.0, 0.5, -1.0], (len(t), 4)), "dq": np.zeros((len(t), 12)), "tau": tau,
        "touching": touching, "mpc": [mpc_result(QPStatus.SOLVED, 0.8e-3)] * 100,
    }  # fmt: skip


def mpc_result(status: QPStatus, total_time_s: float) -> MPCResult:
    return MPCResult(
        status=status, forces_world=np.zeros((4, 3)), planned_forces_world=np.zeros((10, 4, 3)),
        predicted_states=np.zeros((10, 12)), chart_rotations=None, iterations=5,
        solve_time_s=0.5 * total_time_s, total_time_s=total_time_s,
    )  # fmt: skip


def as_log(signals: dict) -> FlipLog:
    """Record ``signals`` (see :func:`perfect_flip`; ``R`` overrides the attitude when given)."""
    log = FlipLog(FOOT_LINKS)
    rotations = signals.get("R")
    if rotations is None:
        rotations = [so3.rot_y(theta) for theta in signals["theta"]]
    for k, time in enumerate(signals["t"]):
        truth = BodyState(signals["p"][k], signals["v"][k], rotations[k], signals["omega"][k])
        touching = signals["touching"][k]
        forces = [FOOT_FORCE_N if link in touching else 0.0 for link in FOOT_LINKS]
        log.record(float(time), truth, signals["q"][k], signals["dq"][k], signals["tau"][k], touching, forces)
    log.mpc.extend(signals["mpc"])
    return log


def outcome_of(plan, signals: dict) -> dict:
    return flip_outcome(as_log(signals), plan, TORQUE_LIMIT_NM)


@pytest.fixture(scope="module")
def perfect(plan):
    return outcome_of(plan, perfect_flip(plan))


# --- the perfect flip ------------------------------------------------------------------------------


def test_a_perfect_flip_lands_with_no_tracking_error(perfect):
    assert perfect["landed"] is True
    assert perfect["body_contact"] is False
    assert perfect["max_eR_stance_rad"] < 1e-6 and perfect["max_ep_stance_m"] < 1e-6
    assert perfect["landing_attitude_error_rad"] < 1e-6
    assert perfect["max_joint_excess_rad"] == 0.0


def test_a_perfect_flip_passes_upright_and_only_log_y_is_monotonic(perfect):
    # The plan crosses theta = -pi/2 in the hind stance (measured min kappa^-1 0.00046 at 1 ms).
    assert perfect["min_kappa_inv"] < 0.1
    assert perfect["logR_y_monotonic"] is True
    assert perfect["pitch_monotonic"] is False  # Euler pitch turns back at -pi/2 (paper Fig. 17 (c))


def test_the_touchdown_is_the_first_foot_contact_after_the_flight(plan, perfect):
    assert perfect["touchdown_s"] == pytest.approx(float(plan.phase_end_s[2]), abs=1.5e-3)
    assert perfect["touchdown_s"] >= float(plan.phase_end_s[2])
    assert perfect["peak_landing_force_N"] == pytest.approx(4 * FOOT_FORCE_N)


def test_torques_solver_figures_and_joint_speeds(perfect):
    assert perfect["peak_knee_torque_Nm"] == pytest.approx(KNEE_TORQUE_NM)  # the knees, not the hips
    assert perfect["peak_torque_Nm"] == pytest.approx(HIP_TORQUE_NM)
    assert perfect["torque_saturation"] == 0.0
    assert perfect["peak_joint_speed_radps"] == 0.0
    assert perfect["qp_failures"] == 0
    assert perfect["mean_mpc_solve_ms"] == pytest.approx(0.8)


def test_failed_solves_and_saturated_torques_are_counted(plan):
    signals = perfect_flip(plan)
    signals["mpc"] = [mpc_result(QPStatus.SOLVED, 1e-3)] * 3 + [mpc_result(QPStatus.MAX_ITER, 3e-3)]
    saturated = (signals["t"] >= 0.2) & (signals["t"] < 0.3)
    signals["tau"][saturated, 4] = -TORQUE_LIMIT_NM
    outcome = outcome_of(plan, signals)
    assert outcome["qp_failures"] == 1
    assert outcome["mean_mpc_solve_ms"] == pytest.approx(1.5)
    after_start = signals["t"] >= 0.0
    assert outcome["torque_saturation"] == pytest.approx(saturated.sum() / after_start.sum())
    assert outcome["peak_torque_Nm"] == pytest.approx(TORQUE_LIMIT_NM)


# --- what is not a landing -------------------------------------------------------------------------


def test_a_body_link_touching_during_the_flip_is_not_a_landing(plan):
    signals = perfect_flip(plan)
    k = int(np.searchsorted(signals["t"], 0.3))
    signals["touching"][k] = signals["touching"][k] | {-1}  # the base link
    outcome = outcome_of(plan, signals)
    assert outcome["body_contact"] is True and outcome["landed"] is False


def test_a_landing_turned_away_from_the_planned_attitude_is_not_a_landing(plan):
    signals = perfect_flip(plan)
    rest = signals["t"] > plan.t[-1]
    turned = signals.copy()
    turned["theta"] = np.where(rest, signals["theta"] + 0.4, signals["theta"])
    outcome = outcome_of(plan, turned)
    assert outcome["landing_attitude_error_rad"] == pytest.approx(0.4, abs=1e-6)
    assert outcome["landed"] is False
    # within the 0.3 rad tolerance it still lands
    close = signals.copy()
    close["theta"] = np.where(rest, signals["theta"] + 0.2, signals["theta"])
    assert outcome_of(plan, close)["landed"] is True


def test_a_joint_beyond_its_range_is_not_a_landing(plan):
    knee_high = JOINT_LIMITS_RAD["knee"][1]
    signals = perfect_flip(plan)
    k = int(np.searchsorted(signals["t"], 0.4))
    signals["q"][k, 8] = knee_high + 0.05  # HL knee, 0.05 rad past its range
    outcome = outcome_of(plan, signals)
    assert outcome["max_joint_excess_rad"] == pytest.approx(0.05)
    assert outcome["landed"] is False
    # 0.01 rad past the range is inside the simulator's slack
    signals["q"][k, 8] = knee_high + 0.01
    assert outcome_of(plan, signals)["landed"] is True
    # and the lower bound counts too
    signals["q"][k, 8] = -1.0
    signals["q"][k, 1] = JOINT_LIMITS_RAD["hip"][0] - 0.05  # FL hip
    outcome = outcome_of(plan, signals)
    assert outcome["max_joint_excess_rad"] == pytest.approx(0.05) and outcome["landed"] is False


def test_a_flip_that_never_leaves_the_ground_has_no_touchdown(plan):
    signals = perfect_flip(plan)
    signals["touching"] = [FRONT | HIND] * len(signals["t"])
    outcome = outcome_of(plan, signals)
    assert math.isnan(outcome["touchdown_s"]) and math.isnan(outcome["landing_attitude_error_rad"])
    assert outcome["landed"] is False


def test_a_log_that_ends_before_the_landing_settles_is_not_a_landing(plan):
    signals = perfect_flip(plan)
    keep = signals["t"] < plan.phase_end_s[2] + 0.3  # 0.3 s after touchdown, judged at 0.5 s
    short = {key: (value[: keep.sum()] if key != "mpc" else value) for key, value in signals.items()}
    outcome = outcome_of(plan, short)
    assert math.isfinite(outcome["touchdown_s"]) and math.isnan(outcome["landing_attitude_error_rad"])
    assert outcome["landed"] is False


def test_feet_lingering_after_the_hind_lift_off_are_not_the_touchdown(plan):
    signals = perfect_flip(plan)
    lift_off = float(plan.phase_end_s[1])
    linger = (signals["t"] >= lift_off) & (signals["t"] < lift_off + 0.004)  # a few ms more contact
    assert linger.sum() == 4
    for k in np.flatnonzero(linger):
        signals["touching"][k] = HIND
    outcome = outcome_of(plan, signals)
    assert outcome["touchdown_s"] == pytest.approx(float(plan.phase_end_s[2]), abs=1.5e-3)
    assert outcome["landed"] is True


# --- the helpers -----------------------------------------------------------------------------------


def test_kappa_inverse_is_zero_upright_and_one_level():
    values = kappa_inverse(np.stack([so3.rot_y(-math.pi / 2), np.eye(3), so3.rot_y(-math.pi / 4)]))
    assert values[0] == pytest.approx(0.0, abs=1e-6)
    assert values[1] == pytest.approx(1.0)
    assert 0.1 < values[2] < 1.0


def test_unwrapped_log_y_follows_a_flip_past_minus_pi():
    angles = np.linspace(0.0, -3.3, 331)
    log_y = unwrapped_log_y(np.stack([so3.rot_y(a) for a in angles]))
    raw = np.array([so3.log(so3.rot_y(a))[1] for a in angles])
    assert raw.max() > 2.9  # the log map itself jumps to +pi
    np.testing.assert_allclose(log_y, angles, atol=1e-9)
    assert monotonic_decreasing(log_y)
    assert log_y[-1] == pytest.approx(-3.3)


def test_monotonic_decreasing_allows_only_its_slack():
    assert monotonic_decreasing(np.array([0.0, -1.0, -1.0 + 0.5e-3, -2.0]))
    assert not monotonic_decreasing(np.array([0.0, -1.0, -1.0 + 2e-3, -2.0]))


@pytest.mark.parametrize("end_s", [0.3, -0.05])
def test_a_run_that_diverges_is_judged_up_to_its_end_and_has_not_landed(plan, end_s):
    signals = perfect_flip(plan)
    keep = signals["t"] <= end_s + 1e-9
    signals = {
        key: (value[keep] if isinstance(value, np.ndarray) else value) for key, value in signals.items()
    }
    signals["touching"] = [links for links, k in zip(perfect_flip(plan)["touching"], keep) if k]
    signals["R"] = [so3.rot_y(theta) for theta in signals["theta"]]
    signals["R"][-1] = np.full((3, 3), np.nan)  # the simulator's state stopped being finite
    outcome = outcome_of(plan, signals)
    assert outcome["diverged"] and not outcome["landed"]
    if end_s > 0.0:  # the stance measures cover the run up to the divergence
        assert outcome["min_kappa_inv"] > 0.1 and outcome["max_eR_stance_rad"] < 1e-6
    else:  # it diverged in the hold: nothing of the stance to measure
        assert math.isnan(outcome["min_kappa_inv"]) and math.isnan(outcome["max_eR_stance_rad"])
