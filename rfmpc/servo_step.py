"""The robot's servo step in one compiled call: :class:`FusedServoStep`.

:meth:`rfmpc.stack.LocomotionStack.step` of a walking stack on the robot's own estimator and the
knee observer's event-based gait, with the compiled kernels in force, runs here: one call of
:func:`rfmpc.servo_kernels.servo_step` per step, or :func:`rfmpc.servo_kernels.servo_front`, the
MPC tick (Python: :meth:`rfmpc.locomotion.LocomotionController.update`) and
:func:`rfmpc.servo_kernels.servo_back` on a step with a tick. The state stays in the components
(filter, observer, gait, controller) and is advanced in place, so that everything that reads
them sees what the unfused step would leave; the same measurements give the same bits.
"""

from __future__ import annotations

import numpy as np

from rfmpc.contact import KneeMomentumObserver
from rfmpc.estimation import ComplementaryFilter
from rfmpc.event_gait import EventBasedGait, _read_only
from rfmpc.gait import GaitSchedule
from rfmpc.leg import leg_table
from rfmpc.leg_control import _kernel_tables
from rfmpc.leg_kernels import packed
from rfmpc.locomotion import LocomotionController
from rfmpc.servo_kernels import (
    SERVO_FINITE,
    TOUCHDOWN_EARLY,
    TOUCHDOWN_LATE,
    TOUCHDOWN_ON_TIME,
    TOUCHDOWN_TIMEOUT,
    servo_back,
    servo_front,
    servo_step,
)
from rfmpc.srb import BodyState

_KINDS = {TOUCHDOWN_EARLY: "early", TOUCHDOWN_ON_TIME: "on_time", TOUCHDOWN_LATE: "late",
          TOUCHDOWN_TIMEOUT: "timeout"}  # fmt: skip
_NONE = np.zeros(0)
_NO_RESIDUAL = np.zeros((0, 3))


class FusedServoStep:
    """One servo step of ``controller`` (its plan an :class:`EventBasedGait` over a
    :class:`GaitSchedule`) on ``estimator``, in compiled calls.

    Build one after the components (they are read, not copied) and use it while they are the
    stack's; :meth:`applies` says whether a stack can.
    """

    def __init__(self, controller: LocomotionController, estimator: ComplementaryFilter) -> None:
        self.controller, self.estimator = controller, estimator
        gait = controller.gait
        self._gait: EventBasedGait = gait
        self._observer: KneeMomentumObserver = gait.observer
        self._fsm = np.array([gait._stance, gait._scheduled_before, gait._late_since], dtype=float)
        # the controller's last stance is always a read-only array (the gait's, equal to what the
        # controller would keep), so that each kernel has one signature
        controller._was_stance = _read_only(np.array(controller._was_stance))
        robot = controller.robot
        self._legs = leg_table(robot)
        self._est_args = estimator._kernel_args[1:]
        self._static = (robot.thigh_length_m, robot.shank_length_m, robot.foot_radius_m,
                        self._observer.gain, self._observer.dt_s, gait.threshold_Nm, gait.earliest_progress,
                        gait.late_timeout_s)  # fmt: skip
        self._constants_of: tuple | None = None
        self._constants = np.empty(12)
        self._tables_of: tuple | None = None
        self._tables: tuple = ()

    @staticmethod
    def applies(controller, estimator: ComplementaryFilter | None) -> bool:
        """Whether a stack's controller and estimator (None: ground truth) run fused: the compiled
        kernels, the estimator, and an event-based plan over a walking schedule."""
        gait = getattr(controller, "gait", None)
        return (
            isinstance(controller, LocomotionController)
            and controller._compiled
            and estimator is not None
            and estimator._compiled
            and isinstance(gait, EventBasedGait)
            and isinstance(gait.schedule, GaitSchedule)
            and gait.observer._compiled
            and not gait.schedule.params.always_stance
        )

    def _constants_array(self) -> np.ndarray:
        """(12,) the constants of :mod:`rfmpc.servo_kernels` (the swing's may be changed between steps)."""
        c = self.controller
        tunable = (self._gait.late_depth_m, c.swing_height_m, c.touchdown_depth_m, c.mpc.config.mu)
        if tunable != self._constants_of:
            self._constants[:] = (*self._static, *tunable)
            self._constants_of = tunable
        return self._constants

    def _torque_tables(self) -> tuple:
        """The leg-torque kernel's constants, gains and links of the controller's parameters."""
        c = self.controller
        key = (c.robot, c.actuators, c.swing_gains, c.leg_inertia)
        if self._tables_of is None or any(a is not b for a, b in zip(key, self._tables_of)):
            self._tables = packed(_kernel_tables, *key)[1:]
            self._tables_of = key
        return self._tables

    def step(
        self, t, q, dq, tau_measured, quaternion, gyro, specific_force
    ) -> tuple[np.ndarray | None, BodyState] | None:
        """One servo step on a measurement's fields (float64 arrays of the shapes
        :class:`rfmpc.stack.Measurement` documents; ``tau_measured`` may be None).

        Returns:
            the (12,) torques [N m] (None if they are not finite) and the body state the
            controller saw; None for a measurement that is not finite (nothing changed then).
        """
        c, est, observer = self.controller, self.estimator, self._observer
        tau = tau_measured if tau_measured is not None else c._last_torques
        schedule, constants = self._gait.schedule.timing_array, self._constants_array()
        front = (
            t, q, dq, _NONE if tau is None else tau, tau_measured is not None, quaternion, gyro,
            specific_force, est.p, est.v, est._anchors, est._stance, self._legs, *self._est_args,
            observer.inertia, observer._initial_momentum, observer._integral, observer.residual, self._fsm,
            schedule, constants, c._liftoff, c._swing_heights, c._was_stance,
        )  # fmt: skip
        due = t >= c._next_mpc_s - 1e-9
        if due:
            code, rotation, residual, events, changed, stance, feet = servo_front(*front)
        else:
            code, rotation, residual, events, changed, stance, feet, torques, finite = servo_step(
                *front, *self._back_tail()
            )
        if code != SERVO_FINITE:
            return None
        if tau is not None:
            observer.residual = residual
            if changed:
                self._sync_gait(t, events)
        body = BodyState(est.p.copy(), est.v.copy(), rotation, gyro)
        c._was_stance, c._feet = self._gait._stance_array, feet
        if due:
            c.update(t, body, feet)
            c._was_stance = self._gait._stance_array  # the copy update() kept, as the gait's array
            period = 1.0 / c.mpc.config.rate_hz
            c._next_mpc_s = t + period if np.isinf(c._next_mpc_s) else c._next_mpc_s + period
            torques, finite = servo_back(
                t, q, dq, rotation, gyro, est.p, est.v, stance, schedule, constants, self._legs, feet,
                c._liftoff, c._swing_heights, *self._back_tail(),
            )  # fmt: skip
        c._last_torques = torques
        return (torques if finite else None), body

    def _back_tail(self) -> tuple:
        """The arguments of :func:`rfmpc.servo_kernels.servo_back` from the footholds on."""
        c = self.controller
        force_residual, swing_residual = c.force_residual_world, c.swing_residual_world
        return (
            c._footholds, c.last_command.mpc.forces_world,
            _NO_RESIDUAL if force_residual is None else force_residual,
            _NO_RESIDUAL if swing_residual is None else swing_residual, *self._torque_tables(),
        )  # fmt: skip

    def _sync_gait(self, t: float, events: np.ndarray) -> None:
        """The gait's own state (lists) from the FSM array, where the step changed it."""
        gait, fsm = self._gait, self._fsm
        gait._scheduled_before = (fsm[1] == 1.0).tolist()
        gait._late_since = fsm[2].tolist()
        stance = (fsm[0] == 1.0).tolist()
        if stance != gait._stance:
            gait._stance = stance
            gait._stance_array = _read_only(stance)
        for leg, code in enumerate(events.tolist()):
            if code:
                gait.touchdown_times.append((leg, t, _KINDS[code]))
