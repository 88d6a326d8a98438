import numpy as np

from rfmpc.contact import KneeMomentumObserver
from rfmpc.event_gait import EventBasedGait
from rfmpc.gait import WALKING_TROT, GaitSchedule


class ScriptedObserver(KneeMomentumObserver):
    """An observer whose residual is set by the test."""

    def __init__(self):
        super().__init__(1e-3)
        self.scripted = np.zeros(4)

    def update(self, dq_knee, tau_knee):
        self.residual = self.scripted.copy()
        return self.residual


def run(gait, times, contact_from):
    states = []
    for t in times:
        gait.observer.scripted = np.where(t >= contact_from, 1.0, 0.0)
        states.append(gait.observe(t, np.zeros(4), np.zeros(4)))
    return np.array(states)


def test_early_contact_lands_the_leg_before_the_schedule():
    gait = EventBasedGait(
        GaitSchedule(WALKING_TROT), ScriptedObserver(), threshold_Nm=0.5, earliest_progress=0.6
    )
    times = np.arange(0.0, 0.46, 0.001)
    # FL swings 0.30-0.45; the ground is felt from 0.41 (progress 0.73)
    states = run(gait, times, contact_from=np.array([0.41, 10.0, 10.0, 10.0]))
    assert not states[times.searchsorted(0.35), 0]
    assert states[times.searchsorted(0.411), 0]
    assert (0, 0.41, "early") in [(leg, round(t, 3), kind) for leg, t, kind in gait.touchdown_times]


def test_contact_too_early_in_the_swing_is_ignored():
    gait = EventBasedGait(
        GaitSchedule(WALKING_TROT), ScriptedObserver(), threshold_Nm=0.5, earliest_progress=0.6
    )
    times = np.arange(0.0, 0.4, 0.001)
    states = run(gait, times, contact_from=np.array([0.32, 10.0, 10.0, 10.0]))  # progress 0.13
    assert not states[times.searchsorted(0.38), 0]  # progress 0.53: still swinging
    assert states[times.searchsorted(0.391), 0]  # progress 0.6 reached with the residual still high


def test_late_leg_waits_for_the_ground_then_the_schedule_takes_over():
    gait = EventBasedGait(
        GaitSchedule(WALKING_TROT), ScriptedObserver(), threshold_Nm=0.5, late_timeout_s=0.03
    )
    contact_from = np.array([0.46, 10.0, 10.0, 10.0])
    before = run(gait, np.arange(0.0, 0.4555, 0.001), contact_from)
    assert not before[-1, 0]  # scheduled stance since 0.45, still airborne
    assert gait.late_legs(0.455)[0]
    after = run(gait, np.arange(0.456, 0.5, 0.001), contact_from)
    assert after[5, 0]  # t = 0.461
    kinds = {leg: kind for leg, _, kind in gait.touchdown_times}
    assert kinds[0] == "late"
    assert kinds[3] == "timeout"  # HR never felt the ground: back on the schedule after 30 ms
    contact = gait.contact_schedule(0.3, 4, 0.08)
    np.testing.assert_array_equal(contact[0], gait.in_stance(0.3))
