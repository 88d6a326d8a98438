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

The stack steps in the calling thread, so lockstep runs are repeatable. A free-running loop also
runs a deadline thread (:class:`deploy.controller_loop.DeadlineSender`), which calls
:meth:`ControllerRuntime.overdue` at each tick's deadline: while a step runs and no frame has gone
out since the tick's time on the loop's grid, it gets a frame with the last command the stack made
(validated by the gate, as every frame) and sends it; it does so every period until the step
ends. The stack's compiled kernels release the GIL, so a slow solve does not hold that thread up.
The late step's command is then discarded (:meth:`ControllerRuntime.tick` returns None); its MPC
result is the stack's, which steps on from it, and is shown to the supervisor as it came (a solve
past the MPC's own time budget, ``mpc_budget_s``, is LATE and unsolved). The next tick steps on
the newest states. A step still running ``mpc_failures_max`` MPC periods after its tick is a
controller fault. The first step after the ramp, which starts the stack over (1-3 ms here), holds
the ramp's last command, the stand.

Times are the controller's monotonic clock [s].
"""

from __future__ import annotations

import threading
import time
from collections import Counter

import numpy as np

from deploy.protocol import (
    MODE_ACTIVE,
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
        counters: ``ticks``, ``stack_steps``, ``controller_errors``, ``encode_errors``,
            ``late_steps`` (steps past their deadline), ``held_frames`` (frames of
            :meth:`overdue`) and one per MPC outcome (``mpc_solved``, ``mpc_late``,
            ... of :class:`rfmpc.solvers.QPStatus`).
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
        self._lock = threading.Lock()  # all but the stack's step, against :meth:`overdue`'s thread
        self._stepping_since: float | None = None  # the running step's tick [s]
        self._last_frame_ns = 0  # when the latest frame was made (time.monotonic_ns)
        self._overdue = False  # the running step's tick frame went out from :meth:`overdue`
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
        with self._lock:
            return self._on_state(data, t_s)

    def _on_state(self, data, t_s: float) -> Accept | object:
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

    def _plan(self) -> tuple[list[Measurement], bool] | None:
        """The states to step the stack through now and whether the first starts it over; None:
        no step (not active, or no new state). States that arrived together each get a step,
        oldest first, so that the estimator sees every sample."""
        if self.supervisor.mode is not Mode.ACTIVE:  # active after the tick's watchdogs: the state is fresh
            # The newest state waits for the first active tick, which may come with no new arrival.
            self._started, self._unstepped, self._last_desired = False, self._unstepped[-1:], None
            return None
        if not self._unstepped:  # no new state since the last step: hold its command
            return None
        states, self._unstepped = self._unstepped if self._started else self._unstepped[-1:], []
        measurements = [self._measurement(state) for state in states]
        reset, self._started = not self._started, True
        if reset and self.last_command is not None and self.last_command[0] == MODE_ACTIVE:
            self._last_desired = self.last_command[1]  # the ramp's stand, until the stack's first command
        return measurements, reset

    def _hold_limit_s(self) -> float:
        """How long a late step may run before it is a controller fault [s]: ``mpc_failures_max``
        MPC periods, what the MPC's own fallback may cover."""
        config = self.supervisor.config
        return config.mpc_failures_max * config.control_period_s

    def _step_stack(self, measurements: list[Measurement], reset: bool) -> tuple[JointCommand, int]:
        """The stack stepped through ``measurements`` (oldest first; started over on the first if
        ``reset``): (its last command, friction compensation added; the steps taken)."""
        for m in measurements:
            if reset:
                self.stack.reset(m)
                reset = False
                if self.policy is not None:
                    self.policy.reset()
            if self.policy is not None:
                self.policy.before_step(self.stack, m)
            command = self.stack.step(m)
        if self.friction is not None:
            command = command._replace(tau_ff=command.tau_ff + self.friction.torque(m.dq, command.tau_ff))
        return command, len(measurements)

    def _run(self, plan: tuple[list[Measurement], bool]) -> tuple[JointCommand, int] | Exception:
        """:meth:`_step_stack` on ``plan``, or the exception it raised."""
        try:
            return self._step_stack(*plan)
        except Exception as error:
            return error

    def _finish(self, outcome: tuple[JointCommand, int] | Exception, late: bool) -> JointCommand | None:
        """Account for a step's ``outcome`` (:meth:`_run`'s): an exception is the controller's
        fault (damping, latched; the loop goes on); a new MPC result is shown to the supervisor
        as it came, ``late`` or not (the stack steps on from it; a solve past the MPC's own time
        budget is unsolved). Returns the step's command, None if it failed or was ``late``
        (discarded: its tick's frame went out without it)."""
        if isinstance(outcome, Exception):
            self.counters["controller_errors"] += 1
            self.supervisor.controller_failed()
            return None
        command, steps = outcome
        self.counters["stack_steps"] += steps
        latest = self.stack.last_command
        mpc = None if latest is None else latest.mpc
        if mpc is not None and mpc is not self._last_mpc:
            self._last_mpc, self.mpc_solved = mpc, True
            self.counters[f"mpc_{mpc.status.value}"] += 1
            self.supervisor.mpc_update(mpc.ok)
        if late:
            return None
        self._last_desired = command
        return command

    def tick(self, t_s: float) -> bytes | None:
        """The CMD datagram to send at ``t_s`` (see the module docstring); None when the tick's step
        ran past its deadline and :meth:`overdue` sent the tick's frame instead."""
        with self._lock:
            self.counters["ticks"] += 1
            t0 = time.perf_counter_ns()
            self.supervisor.tick(t_s)
            self.mpc_solved = self.stepped = False
            plan = self._plan()
            self._overdue = False
            if plan is not None:
                self._stepping_since = t_s
        outcome = None if plan is None else self._run(plan)  # outside the lock: overdue() may run
        with self._lock:
            self._stepping_since, late = None, self._overdue
            desired = self._last_desired if plan is None else self._finish(outcome, late)
            self.stepped = plan is not None and not isinstance(outcome, Exception)
            t1 = time.perf_counter_ns()
            self.stage_ns["stack"] = (t1 - t0) if plan is not None else 0
            if late:
                return None
            return self._frame(t_s, desired, t1)

    def overdue(
        self, t_s: float, period_s: float | None = None, since_ns: int | None = None, receive=None,
        received=None,
    ) -> bytes | None:  # fmt: skip
        """The frame to send at ``t_s`` while a stack step runs and no frame has been made since
        ``since_ns`` (called from another thread): the last command the stack made, through the
        gate; None when no step runs or a frame has.

        Args:
            t_s: now [s].
            period_s: the time since the caller's previous call [s], shown to the supervisor as a
                loop period (a stalled process must not send a pre-stall command); None: not shown.
            since_ns: the time from which a frame counts as on time (``time.monotonic_ns``; a
                deadline thread: the tick's time on the loop's grid); None: any running step's
                frame is overdue.
            receive: called while a step is overdue for the datagrams that arrived (e.g.
                :meth:`deploy.transport.UdpEndpoint.receive_all`), each checked by
                :meth:`on_state` before the gate, so that the supervisor judges the robot's newest
                state, not the one the step began with; None: none read.
            received: called with each such datagram and its verdict (e.g. to log it).

        A step running longer than ``mpc_failures_max`` MPC periods after its tick is a controller
        fault (the frame is then damping).
        """
        with self._lock:
            if period_s is not None:
                self.supervisor.loop_period(period_s)
            since = self._stepping_since
            if since is None or (since_ns is not None and self._last_frame_ns >= since_ns):
                return None
            for data in receive() if receive is not None else ():
                result = self._on_state(data, t_s)
                if received is not None:
                    received(data, result)
            if not self._overdue:
                self._overdue = True
                self.counters["late_steps"] += 1
            if self.supervisor.mode is Mode.ACTIVE and t_s - since > self._hold_limit_s() + 1e-9:
                self.counters["controller_errors"] += 1  # a step that does not end: damping, latched
                self.supervisor.controller_failed()
            self.counters["held_frames"] += 1
            desired = self._last_desired if self.supervisor.mode is Mode.ACTIVE else None
            return self._frame(t_s, desired, time.perf_counter_ns())

    def _frame(self, t_s: float, desired: JointCommand | None, t_gate_ns: int) -> bytes:
        """The CMD datagram of ``desired`` at ``t_s``, through the supervisor's gate (begun at
        ``t_gate_ns``, ``time.perf_counter_ns``)."""
        mode, command = self.supervisor.command(t_s, desired)
        self._last_frame_ns = time.monotonic_ns()
        t2 = time.perf_counter_ns()
        self.stage_ns["gate"] = t2 - t_gate_ns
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
