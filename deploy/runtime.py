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
3. shows a new MPC result to the supervisor (unsolved ones in a row are a fault), then passes
   the stack's command through the supervisor's gate (damping unless armed, fault-free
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

MAX_CATCH_UP = 4
"""The most states one tick steps the stack through (older ones are dropped)."""
ROUND_TRIPS_KEPT = 65536
"""CMD send times kept for the round-trip check; ``round_trips_s`` keeps between one and two times
as many round trips (about 2-4 min at 500 Hz)."""


class ControllerRuntime:
    """One controller session (see the module docstring).

    Args:
        stack: the robot stack (built from its config; reset here).
        supervisor: the safety supervisor.
        session: this controller's session id (u32); the robot's STATE frames must echo it.
        friction: friction compensation added to the stack's feed-forward torques
            (:class:`deploy.calibration.FrictionModel`, eqs. 53-54, on the measured joint rates);
            None: none.
        policy: a :class:`deploy.policy.PolicyDriver` that sets the stack's inputs at its decision
            rate (reset with the stack); None: the task's pure RF-MPC.

    Attributes:
        decoder: the STATE decoder, with its counters.
        counters: ``ticks``, ``stack_steps``, ``controller_errors``, ``encode_errors`` and one per
            MPC outcome (``mpc_solved``, ``mpc_late``, ... of :class:`rfmpc.solvers.QPStatus`).
        last_command: the (mode, :class:`rfmpc.stack.JointCommand`) of the latest tick.
        stage_ns: the latest tick's compute time per stage [ns]: ``stack`` (0 when it did not
            step), ``gate`` (the supervisor) and ``encode``.
        round_trips_s: the latest round trips [s]: from a CMD frame's tick to the arrival of the
            first STATE frame that acknowledges it (each checked by the supervisor).
        stepped: whether the latest tick stepped the stack.
        mpc_solved: whether that step ran a new MPC update (each shown to the supervisor,
            :meth:`deploy.supervisor.SafetySupervisor.mpc_update`, before the tick's gate).
    """

    def __init__(
        self, stack: LocomotionStack, supervisor: SafetySupervisor, session: int, friction=None, policy=None
    ) -> None:
        self.stack, self.supervisor, self.session = stack, supervisor, session
        self.friction, self.policy = friction, policy
        self.stage_ns = {"stack": 0, "gate": 0, "encode": 0}
        self.stepped = self.mpc_solved = False
        self._sent_at: dict[int, float] = {}  # CMD seq -> when its tick ran [s]
        self.round_trips_s: list[float] = []
        self._last_mpc = None
        self.decoder = FrameDecoder(MSG_STATE, session=session)
        self.counters: Counter[str] = Counter()
        self.last_command: tuple[int, JointCommand] | None = None
        self._state: StateFrame | None = None
        self._state_t = -np.inf
        self._unstepped: list[StateFrame] = []  # accepted since the last stack step, oldest first
        self._last_desired: JointCommand | None = None
        self._started = False
        self._tick0, self._t0 = 0, 0.0
        self._seq = 0

    def on_state(self, data, t_s: float) -> Accept | object:
        """A received datagram at ``t_s``: decoded, checked and, if accepted, shown to the supervisor."""
        result = self.decoder.decode(data)
        if isinstance(result, Accept):
            self._state, self._state_t = result.frame, t_s
            self._unstepped = [*self._unstepped[-(MAX_CATCH_UP - 1) :], result.frame]
            self.supervisor.observe(t_s, result.frame)
            sent = self._sent_at.pop(result.frame.ack_cmd_seq, None)  # the first acknowledgement only
            if sent is not None:
                self.round_trips_s.append(t_s - sent)
                if len(self.round_trips_s) > 2 * ROUND_TRIPS_KEPT:
                    del self.round_trips_s[:-ROUND_TRIPS_KEPT]
                self.supervisor.round_trip(t_s - sent)
        return result

    def _measurement(self, s: StateFrame) -> Measurement:
        """A state for the stack, timed by the robot's tick counter (its sample time, not its
        arrival, which the network and the loop's wake-ups jitter), from the controller's clock at
        the first state the stack saw."""
        if not self._started:
            self._tick0, self._t0 = s.robot_tick, float(self._state_t)
        t = self._t0 + ((s.robot_tick - self._tick0) % (1 << 32)) * self.supervisor.config.robot_tick_s
        return Measurement(t, s.q, s.dq, s.quat_wxyz, s.gyro, s.acc, s.tau_est)

    def _desired(self, t_s: float) -> JointCommand | None:
        """The stack's command on the newest state, or the last one while no newer state came
        (None: not active). States that arrived together each get a stack step, oldest first, so
        that the estimator sees every sample."""
        sup = self.supervisor
        if sup.mode is not Mode.ACTIVE:  # active after the tick's watchdogs: the state is fresh
            # The newest state waits for the first active tick, which may come with no new arrival.
            self._started, self._unstepped, self._last_desired = False, self._unstepped[-1:], None
            return None
        if not self._unstepped:  # no new state since the last step: hold its command
            return self._last_desired
        states, self._unstepped = self._unstepped if self._started else self._unstepped[-1:], []
        try:
            for state in states:
                m = self._measurement(state)
                if not self._started:
                    self.stack.reset(m)
                    self._started = True
                    if self.policy is not None:
                        self.policy.reset()
                if self.policy is not None:
                    self.policy.before_step(self.stack, m)
                command = self.stack.step(m)
                self.counters["stack_steps"] += 1
            if self.friction is not None:
                command = command._replace(tau_ff=command.tau_ff + self.friction.torque(m.dq, command.tau_ff))
        except Exception:  # the controller's fault: damping, latched, and the loop goes on
            self.counters["controller_errors"] += 1
            sup.controller_failed()
            return None
        self._last_desired = command
        return command

    def tick(self, t_s: float) -> bytes:
        """The CMD datagram to send at ``t_s`` (see the module docstring)."""
        self.counters["ticks"] += 1
        steps = self.counters["stack_steps"]
        t0 = time.perf_counter_ns()
        self.supervisor.tick(t_s)
        desired = self._desired(t_s)
        t1 = time.perf_counter_ns()
        self.stepped = self.counters["stack_steps"] > steps
        self.mpc_solved = False
        if self.stepped:
            latest = self.stack.last_command
            mpc = None if latest is None else latest.mpc
            self.mpc_solved, self._last_mpc = mpc is not self._last_mpc, mpc
            if self.mpc_solved and mpc is not None:
                self.counters[f"mpc_{mpc.status.value}"] += 1
                self.supervisor.mpc_update(mpc.ok)
        mode, command = self.supervisor.command(t_s, desired)
        t2 = time.perf_counter_ns()
        self.stage_ns["stack"], self.stage_ns["gate"] = (t1 - t0) if self.stepped else 0, t2 - t1
        self.last_command = (mode, command)
        self._seq = (self._seq + 1) % (1 << 32)
        self._sent_at[self._seq] = t_s
        self._sent_at.pop((self._seq - ROUND_TRIPS_KEPT) % (1 << 32), None)
        ack = 0 if self.decoder.last_seq is None else self.decoder.last_seq
        frame = CommandFrame(
            Header(self.session, self._seq, time.monotonic_ns()), mode, *command, ack_state_seq=ack
        )
        try:
            data = encode_command(frame)
            self.stage_ns["encode"] = time.perf_counter_ns() - t2
            return data
        except ProtocolError:  # the gate let something through: damping, built without it
            self.counters["encode_errors"] += 1
            self.supervisor.controller_failed()
            damping = JointCommand.damping(self.supervisor.config.kd_safe)
            self.last_command = (MODE_DAMP, damping)
            return encode_command(CommandFrame(frame.header, MODE_DAMP, *damping, ack_state_seq=ack))
