"""The compiled MPC tick of a periodic gait: :meth:`rfmpc.locomotion.LocomotionController.update`
after the contact schedule and the reference, in one call (:func:`periodic_tick`), on the time-based
schedule (:class:`rfmpc.gait.GaitSchedule`) or on the observer's event-based plan over one
(:class:`rfmpc.event_gait.EventBasedGait`).

It chains what the tick calls in turn, operation for operation, so that the same inputs give the
same bits: the lift-off points of the legs that left stance, the swing phase and its rate at the
tick (the schedule's float-time arithmetic; on the event-based plan a late leg is at the end of its
swing, its target lowered), the eq. 50 footholds at the legs' touchdowns
(:func:`rfmpc.foothold.touchdown_footholds`), the RF-MPC update
(:func:`rfmpc.qp_kernels.operating_point_update`) and the swing feet of the tick
(:func:`rfmpc.swing.swing_feet`). Arrays as in those kernels; positions in {S} [m].
"""

from __future__ import annotations

import numpy as np

from rfmpc.foothold import touchdown_footholds
from rfmpc.jit import njit
from rfmpc.qp_kernels import operating_point_update
from rfmpc.servo_kernels import scheduled_phase
from rfmpc.swing import swing_feet


@njit
def periodic_tick(t, R, omega, p, v, p_feet, contact, was_stance, liftoff, swing_heights, schedule, event,
                  event_stance, shoulders, feedforward, capture, max_step_m, offsets, footholds_in_mpc,
                  swing_height_m, touchdown_depth_m, late_depth_m, u_op,
                  R_ref, p_ref, v_ref, omega_ref, u_ref, mpc_contact, mass, inertia, dt_inv_inertia, dt,
                  gravity_dt, fz_max_factor, pyramid, q_diag, r_diag, leg_step_rows, max_iter, A, B,
                  d):  # fmt: skip
    """One tick at ``t`` [s] of a controller on a periodic gait, the body at (R, omega, p, v).

    Args:
        p_feet: (4, 3) the measured feet; contact: (N, 4) bool the contact schedule of the tick.
        was_stance, liftoff, swing_heights: the controller's (4,) bool stance of its last step,
            (4, 3) lift-off points and (4,) swing apex heights [m] (updated in place for the legs
            that left stance: their feet, and ``swing_height_m``).
        schedule: (7,) the gait (:mod:`rfmpc.servo_kernels`).
        event, event_stance: the plan is event-based, its (4,) bool stance now; else the schedule's.
        shoulders, feedforward, capture, max_step_m, offsets: the foothold heuristic's
            (:func:`rfmpc.foothold.touchdown_footholds`).
        footholds_in_mpc: the MPC takes each swing leg's foothold as its lever arm.
        swing_height_m: the apex height [m] a leg that leaves stance now takes for its swing.
        touchdown_depth_m, late_depth_m: the swing curves' (the last for late legs).
        u_op ... d: the arguments of :func:`rfmpc.qp_kernels.operating_point_update` after the
            body state (the operating-point forces, then :meth:`rfmpc.mpc.RFMPC.fused_arguments`;
            the feet between them are ``p_feet``, or the footholds of the swing legs).

    Returns:
        (the footholds (4, 3), the update's code, steps, force plan and predicted states, the
        swing feet of the tick (4, 3)).
    """
    for leg in range(4):
        if was_stance[leg] and not contact[0, leg]:
            liftoff[leg, 0], liftoff[leg, 1], liftoff[leg, 2] = p_feet[leg, 0], p_feet[leg, 1], p_feet[leg, 2]
            swing_heights[leg] = swing_height_m
    scheduled, progress = scheduled_phase(t, schedule)
    swing_s = schedule[6]
    swing_rate = 1.0 / swing_s if swing_s > 0.0 else 0.0
    rate = np.zeros(4)
    swinging, late = np.empty(4, dtype=np.bool_), np.zeros(4, dtype=np.bool_)
    for leg in range(4):
        swinging[leg] = not event_stance[leg] if event else scheduled[leg] == 0.0
        if event:
            late[leg] = swinging[leg] and scheduled[leg] == 1.0
            progress[leg] = 1.0 if late[leg] else progress[leg] if swinging[leg] else 0.0
        rate[leg] = swing_rate if swinging[leg] and progress[leg] < 1.0 else 0.0
    footholds = touchdown_footholds(p, v, R, omega, v_ref[0], omega_ref[0], shoulders, feedforward, capture,
                                    max_step_m, progress, rate, offsets)  # fmt: skip
    feet = p_feet
    if footholds_in_mpc:
        feet = p_feet.copy()
        for leg in range(4):
            if not contact[0, leg]:
                for axis in range(3):
                    feet[leg, axis] = footholds[leg, axis]
    code, steps, plan, predicted = operating_point_update(
        R, omega, p, v, u_op, feet, R_ref, p_ref, v_ref, omega_ref, u_ref, mpc_contact, mass, inertia,
        dt_inv_inertia, dt, gravity_dt, fz_max_factor, pyramid, q_diag, r_diag, leg_step_rows, max_iter, A, B,
        d,
    )  # fmt: skip
    curves = swing_feet(p_feet, liftoff, footholds, swinging, late, progress, rate, swing_heights,
                        touchdown_depth_m, late_depth_m)  # fmt: skip
    return footholds, code, steps, plan, predicted, curves[0]
