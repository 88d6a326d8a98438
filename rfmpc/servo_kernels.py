"""The compiled servo step of the robot's own stack: one call per 1 kHz step from the measurement to
the joint torques, around the MPC tick (:class:`rfmpc.servo_step.FusedServoStep` drives it).

The step chains the kernels it replaces, in the order of :meth:`rfmpc.stack.LocomotionStack.step`
and :meth:`rfmpc.locomotion.LocomotionController.joint_torques`, and restates on floats the Python
in between (IMU quaternion to rotation, the gait's dwell times, the event-based touchdown FSM of
:meth:`rfmpc.event_gait.EventBasedGait.observe`, the swing phase and its rate), operation for
operation, so that it gives the same bits as those calls (no fast-math rewriting):

* :func:`servo_front`: the finite gate, the complementary filter (eq. 51), the knee momentum
  observer (eq. 52) and the touchdown FSM, the kinematic feet and their lift-off points;
* :func:`servo_back`: the swing feet on their curves, the stance forces (with a residual, kept in
  the friction pyramid) and the stance and swing torques (eqs. 47-49);
* :func:`servo_step`: both, for a step without an MPC tick.

Arrays: joint vectors (12,) legs FL, FR, HL, HR, each (ABAD, HIP, KNEE); per-leg vectors (4,);
positions in {S} [m]. ``fsm`` (3, 4) is the FSM's state, rows: stance (1/0), the schedule's stance
at the previous step (1/0), the time the leg's swing became late [s] (NaN while not late).
``schedule`` (7,): the four cycle starts c_i [s], the period, stance and swing durations [s] of
the underlying :class:`rfmpc.gait.GaitSchedule`. ``constants`` (12,): thigh and shank lengths,
foot radius [m], observer gain K_I [1/s], servo step [s], touchdown threshold [N m], earliest
progress, late timeout [s], late depth, swing apex height (the next swing's), touchdown depth [m], friction
coefficient.
"""

from __future__ import annotations

import math

import numpy as np

from rfmpc.gait import TIME_EPS_S
from rfmpc.jit import njit
from rfmpc.leg_kernels import complementary_filter, feet_world, knee_momentum_residual, leg_torques
from rfmpc.swing import swing_feet

SERVO_FINITE, SERVO_NOT_FINITE = 0, -1
"""Codes of :func:`servo_front`: the measurement was used, or it was not finite (nothing changed)."""

TOUCHDOWN_NONE, TOUCHDOWN_EARLY, TOUCHDOWN_ON_TIME, TOUCHDOWN_LATE, TOUCHDOWN_TIMEOUT = 0, 1, 2, 3, 4
"""Per-leg touchdown codes of a step: the kinds of
:attr:`rfmpc.event_gait.EventBasedGait.touchdown_times`."""

_KNEES = (2, 5, 8, 11)


@njit
def _finite_sum(total, values):
    for x in values:
        total += x
    return total


@njit
def quaternion_rotation(quaternion):
    """:func:`rfmpc.so3.rotation_from_quaternion` of a (4,) (w, x, y, z): (3, 3) body to world."""
    w, x, y, z = quaternion[0], quaternion[1], quaternion[2], quaternion[3]
    scale = 2.0 / (w * w + x * x + y * y + z * z)
    xx, yy, zz = scale * x * x, scale * y * y, scale * z * z
    xy, xz, yz = scale * x * y, scale * x * z, scale * y * z
    wx, wy, wz = scale * w * x, scale * w * y, scale * w * z
    rotation = np.empty((3, 3))
    rotation[0, 0], rotation[0, 1], rotation[0, 2] = 1.0 - yy - zz, xy - wz, xz + wy
    rotation[1, 0], rotation[1, 1], rotation[1, 2] = xy + wz, 1.0 - xx - zz, yz - wx
    rotation[2, 0], rotation[2, 1], rotation[2, 2] = xz - wy, yz + wx, 1.0 - xx - yy
    return rotation


@njit
def scheduled_phase(t, schedule):
    """The schedule's (4,) stance (1/0) and swing progress at ``t`` [s], as the float-time queries
    of :class:`rfmpc.gait.GaitSchedule` (``in_stance``, ``swing_progress``) compute them."""
    period, stance_s, swing_s = schedule[4], schedule[5], schedule[6]
    stance = np.empty(4)
    progress = np.empty(4)
    for leg in range(4):
        local = t - schedule[leg] + TIME_EPS_S
        m = max(local, 0.0) % period
        stance[leg] = 1.0 if m < stance_s else 0.0
        progress[leg] = 0.0 if m < stance_s else min(max((m - TIME_EPS_S - stance_s) / swing_s, 0.0), 1.0)
    return stance, progress


@njit
def touchdown_fsm(t, residual, fsm, schedule, threshold, earliest, timeout):
    """:meth:`rfmpc.event_gait.EventBasedGait.observe` after the observer's update: ``fsm`` advanced
    in place with the residual (4,) [N m] at ``t`` [s]; the (4,) touchdown codes of the step and
    whether ``fsm`` changed."""
    scheduled, progress = scheduled_phase(t, schedule)
    before = fsm.copy()
    events = np.zeros(4, dtype=np.int64)
    for leg in range(4):
        detected = abs(residual[leg]) > threshold
        if fsm[0, leg] == 1.0:
            if fsm[1, leg] == 1.0 and scheduled[leg] == 0.0:  # scheduled lift-off
                fsm[0, leg] = 0.0
        elif scheduled[leg] == 1.0:  # the scheduled swing is over: on time or late
            if math.isnan(fsm[2, leg]):
                fsm[2, leg] = t
            waited = t - fsm[2, leg]
            if detected or waited >= timeout:
                if detected:
                    events[leg] = TOUCHDOWN_ON_TIME if waited <= 1e-9 else TOUCHDOWN_LATE
                else:
                    events[leg] = TOUCHDOWN_TIMEOUT
                fsm[0, leg], fsm[2, leg] = 1.0, math.nan
        elif detected and progress[leg] >= earliest:
            events[leg] = TOUCHDOWN_EARLY
            fsm[0, leg], fsm[2, leg] = 1.0, math.nan
    changed = False
    for leg in range(4):
        fsm[1, leg] = scheduled[leg]
        late, was_late = fsm[2, leg], before[2, leg]
        same_late = late == was_late or (math.isnan(late) and math.isnan(was_late))
        changed = changed or fsm[0, leg] != before[0, leg] or fsm[1, leg] != before[1, leg] or not same_late
    return events, changed


@njit
def servo_front(t, q, dq, tau, measured_tau, quaternion, gyro, specific_force, est_p, est_v, anchors,
                est_stance, legs, est_gains, est_constants, knee_inertia, initial_momentum, integral,
                residual, fsm, schedule, constants, liftoff, swing_heights, was_stance):  # fmt: skip
    """Everything of a servo step before the MPC tick; the state arrays are advanced in place.

    Args:
        t, q, dq, quaternion, gyro, specific_force: the measurement: time [s], joint angles [rad]
            and rates [rad/s] (12,), IMU orientation (4,) (w, x, y, z), rate (3,) [rad/s] and
            specific force (3,) [m/s^2] in {B}.
        tau: (12,) the joint torques of the last step [N m] (measured, or the last command) for the
            observer; ``measured_tau``: they are the measurement's (checked for finiteness), None
            there gives an empty array: the observer waits.
        est_p, est_v, anchors, est_stance: the state of the filter
            (:class:`rfmpc.estimation.ComplementaryFilter`).
        legs, est_gains, est_constants: its tables (:func:`rfmpc.leg_kernels.complementary_filter`).
        knee_inertia, initial_momentum, integral, residual: the observer's
            (:class:`rfmpc.contact.KneeMomentumObserver`).
        fsm, schedule, constants: module docstring.
        liftoff, swing_heights, was_stance: the controller's (4, 3) lift-off points, (4,) swing
            apex heights [m] and (4,) bool stance of its last step; a leg that leaves stance takes
            its feet as lift-off point and the swing apex height of ``constants``.

    Returns:
        (code, R (3, 3), the new residual (4,), touchdown codes (4,), whether ``fsm`` changed,
        stance (4,) bool after the FSM, feet (4, 3) ground-contact points); with
        ``SERVO_NOT_FINITE`` nothing was changed.
    """
    total = _finite_sum(t, q)
    total = _finite_sum(total, dq)
    if measured_tau:
        total = _finite_sum(total, tau)
    total = _finite_sum(total, quaternion)
    total = _finite_sum(total, gyro)
    total = _finite_sum(total, specific_force)
    stance = np.empty(4, dtype=np.bool_)
    for leg in range(4):
        stance[leg] = fsm[0, leg] == 1.0
    if not math.isfinite(total):
        no_events = np.zeros(4, dtype=np.int64)
        return SERVO_NOT_FINITE, np.eye(3), residual, no_events, False, stance, np.zeros((4, 3))
    rotation = quaternion_rotation(quaternion)
    complementary_filter(est_p, est_v, anchors, est_stance, rotation, gyro, specific_force, q, dq, stance,
                         legs, est_gains, est_constants)  # fmt: skip
    events, changed = np.zeros(4, dtype=np.int64), False
    if tau.shape[0] == 12:
        dq_knee, tau_knee = np.empty(4), np.empty(4)
        for leg in range(4):
            dq_knee[leg], tau_knee[leg] = dq[_KNEES[leg]], tau[_KNEES[leg]]
        residual = knee_momentum_residual(
            dq_knee, tau_knee, knee_inertia, initial_momentum, integral, residual, constants[3], constants[4]
        )
        events, changed = touchdown_fsm(t, residual, fsm, schedule, constants[5], constants[6], constants[7])
        for leg in range(4):
            stance[leg] = fsm[0, leg] == 1.0
    feet = feet_world(est_p, rotation, q, legs, constants[0], constants[1], constants[2])
    for leg in range(4):
        if was_stance[leg] and not stance[leg]:
            liftoff[leg, 0], liftoff[leg, 1], liftoff[leg, 2] = feet[leg, 0], feet[leg, 1], feet[leg, 2]
            swing_heights[leg] = constants[9]
    return SERVO_FINITE, rotation, residual, events, changed, stance, feet


@njit
def servo_back(t, q, dq, rotation, gyro, est_p, est_v, stance, schedule, constants, legs, feet,
               liftoff, swing_heights, footholds, forces, force_residual, swing_residual, torque_constants,
               gains, links):  # fmt: skip
    """The torques of a servo step after the MPC tick (the plan's stance ``stance`` (4,) bool).

    Swing legs follow their curves from ``liftoff`` to ``footholds`` (4, 3), with apex heights
    ``swing_heights`` (4,) [m], at the event-based
    plan's phase (progress 1 and ``late depth`` lower on late legs), stance legs keep ``feet``
    (4, 3); the servo tracks the foot sphere centres, ``swing_residual`` (4, 3) [m] added (an
    empty array for none). ``forces`` (4, 3) [N] of the latest tick plus ``force_residual`` (an
    empty array for none), kept in the pyramid. ``torque_constants``, ``gains``, ``links``: the
    tables of :func:`rfmpc.leg_kernels.leg_torques`.

    Returns:
        (12,) torques [N m] (clipped, finite) and whether their sum is finite.
    """
    scheduled, scheduled_progress = scheduled_phase(t, schedule)
    swing_s = schedule[6]
    swing_rate = 1.0 / swing_s if swing_s > 0.0 else 0.0
    all_stance = stance[0] and stance[1] and stance[2] and stance[3]
    progress, rate = np.zeros(4), np.zeros(4)
    swinging, late = np.empty(4, dtype=np.bool_), np.empty(4, dtype=np.bool_)
    for leg in range(4):
        swinging[leg] = not stance[leg]
        late[leg] = not stance[leg] and scheduled[leg] == 1.0
        if not all_stance:
            progress[leg] = 0.0 if stance[leg] else 1.0 if late[leg] else scheduled_progress[leg]
        rate[leg] = swing_rate if not stance[leg] and progress[leg] < 1.0 else 0.0
    curves = swing_feet(feet, liftoff, footholds, swinging, late, progress, rate, swing_heights,
                        constants[10], constants[8])  # fmt: skip
    position = curves[0]
    for leg in range(4):
        position[leg, 2] += constants[2]
    if swing_residual.shape[0] == 4:
        position += swing_residual
    applied = forces
    if force_residual.shape[0] == 4:
        applied = forces + force_residual
        mu = constants[11]
        for leg in range(4):
            applied[leg, 2] = max(applied[leg, 2], 0.0)
            bound = mu * applied[leg, 2]
            applied[leg, 0] = min(max(applied[leg, 0], -bound), bound)
            applied[leg, 1] = min(max(applied[leg, 1], -bound), bound)
    torques = leg_torques(q, dq, rotation, gyro, est_v, est_p, stance, applied, position, curves[1],
                          curves[2], legs, torque_constants, gains, links)  # fmt: skip
    return torques, math.isfinite(_finite_sum(0.0, torques))


@njit
def servo_step(t, q, dq, tau, measured_tau, quaternion, gyro, specific_force, est_p, est_v, anchors,
               est_stance, legs, est_gains, est_constants, knee_inertia, initial_momentum, integral,
               residual, fsm, schedule, constants, liftoff, swing_heights, was_stance, footholds, forces,
               force_residual, swing_residual, torque_constants, gains, links):  # fmt: skip
    """:func:`servo_front` then :func:`servo_back` on its feet, for a step without an MPC tick.

    Returns:
        the front's seven results, then the torques (12,) and whether they are finite (zeros and
        False after ``SERVO_NOT_FINITE``).
    """
    code, rotation, residual, events, changed, stance, feet = servo_front(
        t, q, dq, tau, measured_tau, quaternion, gyro, specific_force, est_p, est_v, anchors, est_stance,
        legs, est_gains, est_constants, knee_inertia, initial_momentum, integral, residual, fsm, schedule,
        constants, liftoff, swing_heights, was_stance,
    )  # fmt: skip
    if code != SERVO_FINITE:
        return code, rotation, residual, events, changed, stance, feet, np.zeros(12), False
    torques, finite = servo_back(
        t, q, dq, rotation, gyro, est_p, est_v, stance, schedule, constants, legs, feet, liftoff,
        swing_heights, footholds, forces, force_residual, swing_residual, torque_constants, gains, links,
    )  # fmt: skip
    return code, rotation, residual, events, changed, stance, feet, torques, finite
