"""The controller's side of the wire: STATE frames in, CMD frames out, the stack and the supervisor
in between.

:class:`ControllerRuntime` is transport-free: :meth:`ControllerRuntime.on_state` takes each
received datagram, :meth:`ControllerRuntime.tick` returns the CMD datagram to send at a control
tick. A tick:

1. runs the supervisor's watchdogs;
2. if the supervisor is active and the newest state is fresh, steps the robot stack
   (:class:`rfmpc.stack.LocomotionStack`, reset on the first active tick, so that the task starts
   from the stand the ramp left) on that state, the robot's own estimator and contact observer
   seeing it; an exception there is a controller fault, never a crash;
3. passes the stack's command through the supervisor's gate (damping unless armed, fault-free
   and validated);
4. encodes it (the encoder's finite check sits behind the gate's, so nothing non-finite reaches
   ``struct.pack``).

Times are the controller's monotonic clock [s].
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np

from deploy.protocol import (
    MODE_DAMP,
    MSG_STATE,
    Accept,
    CommandFrame,
    FrameDecoder,
    Header,
    ProtocolError,
    StateFrame,
    encode_command,
)
from deploy.supervisor import Mode, SafetySupervisor
from rfmpc.stack import JointCommand, LocomotionStack, Measurement


class ControllerRuntime:
    """One controller session (see the module docstring).

    Args:
        stack: the robot stack (built from its config; reset here).
        supervisor: the safety supervisor.
        session: this controller's session id (u32); the robot's STATE frames must echo it.

    Attributes:
        decoder: the STATE decoder, with its counters.
        counters: ``ticks``, ``stack_steps``, ``controller_errors``, ``encode_errors``.
        last_command: the (mode, :class:`rfmpc.stack.JointCommand`) of the latest tick.
    """

    def __init__(self, stack: LocomotionStack, supervisor: SafetySupervisor, session: int) -> None:
        self.stack, self.supervisor, self.session = stack, supervisor, session
        self.decoder = FrameDecoder(MSG_STATE, session=session)
        self.counters: Counter[str] = Counter()
        self.last_command: tuple[int, JointCommand] | None = None
        self._state: StateFrame | None = None
        self._state_t = -np.inf
        self._stepped_t = -np.inf
        self._last_desired: JointCommand | None = None
        self._started = False
        self._seq = 0

    def on_state(self, data, t_s: float) -> Accept | object:
        """A received datagram at ``t_s``: decoded, checked and, if accepted, shown to the supervisor."""
        result = self.decoder.decode(data)
        if isinstance(result, Accept):
            self._state, self._state_t = result.frame, t_s
            self.supervisor.observe(t_s, result.frame)
        return result

    def _measurement(self) -> Measurement:
        s = self._state
        return Measurement(float(self._state_t), s.q, s.dq, s.quat_wxyz, s.gyro, s.acc, s.tau_est)

    def _desired(self, t_s: float) -> JointCommand | None:
        """The stack's command on the newest state, or the last one while no newer state came
        (None: not active)."""
        sup = self.supervisor
        if sup.mode is not Mode.ACTIVE:  # active after the tick's watchdogs: the state is fresh
            self._started = False
            return None
        if self._state_t <= self._stepped_t:  # no new state since the last step: hold its command
            return self._last_desired
        try:
            m = self._measurement()
            if not self._started:
                self.stack.reset(m)
                self._started = True
            command = self.stack.step(m)
        except Exception:  # the controller's fault: damping, latched, and the loop goes on
            self.counters["controller_errors"] += 1
            sup.controller_failed()
            return None
        self._stepped_t, self._last_desired = self._state_t, command
        self.counters["stack_steps"] += 1
        return command

    def tick(self, t_s: float) -> bytes:
        """The CMD datagram to send at ``t_s`` (see the module docstring)."""
        self.counters["ticks"] += 1
        self.supervisor.tick(t_s)
        desired = self._desired(t_s)
        mode, command = self.supervisor.command(t_s, desired)
        self.last_command = (mode, command)
        self._seq = (self._seq + 1) % (1 << 32)
        ack = 0 if self.decoder.last_seq is None else self.decoder.last_seq
        frame = CommandFrame(
            Header(self.session, self._seq, time.monotonic_ns()), mode, *command, ack_state_seq=ack
        )
        try:
            return encode_command(frame)
        except ProtocolError:  # the gate let something through: damping, built without it
            self.counters["encode_errors"] += 1
            self.supervisor.controller_failed()
            damping = JointCommand.damping(self.supervisor.config.kd_safe)
            self.last_command = (MODE_DAMP, damping)
            return encode_command(CommandFrame(frame.header, MODE_DAMP, *damping, ack_state_seq=ack))
