"""The controller's real-time loop over UDP: STATE frames in, a CMD frame every period out.

:func:`run_controller` runs a :class:`deploy.runtime.ControllerRuntime` on a
:class:`deploy.transport.UdpEndpoint`. Each tick (absolute deadlines, :class:`deploy.clock.PeriodicTimer`):

1. every datagram that arrived is checked and shown to the supervisor (its receive time the
   controller's monotonic clock);
2. a period longer than the supervisor's ``loop_stall_s`` is reported to it (a paused or starved
   controller: its plan is stale), and the operator's heartbeat (this process, while it runs) is renewed;
3. with ``arm``, once ``startup_states`` states in a row were accepted with no fault, the
   supervisor is asked to arm (and ramps to the stand for its ``ramp_s``); a refusal is retried
   until ``arm_timeout_s`` and then reported;
4. the runtime's tick makes the CMD frame, which is sent (and logged).

Free-running with a ``step_deadline_s``, a second thread (:class:`DeadlineSender`) wakes at each
tick's deadline, ``step_deadline_s`` after the tick's time on the timer's grid: while a stack step
runs and no frame has gone out since that grid time, it sends the runtime's overdue frame (the
last command; see :mod:`deploy.runtime`), after reading the STATE frames that arrived, so that
the supervisor's checks go on. So every period of the grid has its frame by its deadline (plus
the thread's wake-up) even while a step overruns. For the run, Python's
thread switch interval is :data:`SWITCH_INTERVAL_S`, so that this thread gets the interpreter
within that interval even while the step runs Python code.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from dataclasses import dataclass, field

from deploy.clock import PeriodicTimer
from deploy.protocol import Accept
from deploy.runtime import ControllerRuntime
from deploy.transport import UdpEndpoint

SWITCH_INTERVAL_S = 0.0002
"""Python's thread switch interval during a run with a deadline thread [s]."""


@dataclass(frozen=True)
class ControllerLoopSettings:
    """The loop's timing.

    Attributes:
        period_s: the control period T_c [s] (one CMD frame each).
        seconds: how long to run [s].
        arm: arm once the first states check out (otherwise only damping is sent).
        startup_states: accepted, fault-free states in a row needed before arming.
        arm_timeout_s: give up arming after this long [s].
        lockstep: tick on each STATE frame, on a clock that advances one period per tick.
        lockstep_timeout_s: in lockstep, the longest wait for a STATE frame [s of wall time].
        first_state_wait_s: in lockstep, the longest wait for the robot's first state [s].
        step_deadline_s: free-running, a tick's deadline after its time on the timer's grid [s],
            below ``period_s``: a stack step still running then has the deadline thread send the
            last command in its place
            (:attr:`deploy.supervisor.SafetyConfig.step_deadline_s`); None: no deadline thread,
            every frame waits for its tick's step.
    """

    period_s: float = 0.002
    seconds: float = 10.0
    arm: bool = False
    startup_states: int = 25
    arm_timeout_s: float = 5.0
    lockstep: bool = False
    lockstep_timeout_s: float = 1.0
    first_state_wait_s: float = 120.0
    step_deadline_s: float | None = None

    def __post_init__(self) -> None:
        deadline = self.step_deadline_s
        if deadline is not None and not (isinstance(deadline, int | float) and 0 < deadline < self.period_s):
            raise ValueError(f"step_deadline_s must be None or in (0, period_s) s, got {deadline!r}")


@dataclass
class ControllerLoopReport:
    """What a run did.

    Attributes:
        ticks: CMD frames made.
        armed_at_s: when the supervisor armed (None: never).
        arm_refusal: why arming failed, if it did.
        period_error_ns: per tick, how late it woke (free-running only).
        compute_ns: per tick, the time from waking to the frame sent [ns].
        stage_ns: per tick and stage (``receive``, ``stack``, ``gate``, ``encode``, ``send``) [ns].
        mpc_tick: per tick, whether the stack solved a new MPC in it.
        skipped_deadlines: deadlines the timer skipped after stalls.
        overdue_frames: frames the deadline thread sent for steps past their deadline.
        overdue_delay_ns: per such frame, from its tick's deadline to its send [ns].
        deadline_errors: exceptions in the deadline thread (each counted, the thread goes on).
    """

    ticks: int = 0
    armed_at_s: float | None = None
    arm_refusal: str | None = None
    period_error_ns: list[int] = field(default_factory=list)
    compute_ns: list[int] = field(default_factory=list)
    stage_ns: dict[str, list[int]] = field(
        default_factory=lambda: {k: [] for k in ("receive", "stack", "gate", "encode", "send")}
    )
    mpc_tick: list[bool] = field(default_factory=list)
    skipped_deadlines: int = 0
    overdue_frames: int = 0
    overdue_delay_ns: list[int] = field(default_factory=list)
    deadline_errors: int = 0


@dataclass
class _Carried:
    """What the loop carries from tick to tick: accepted fault-free states in a row, and the
    supervisor state and MPC result last logged."""

    good_states: int = 0
    logged_mode: tuple | None = None
    logged_mpc: object = None


def run_controller(runtime: ControllerRuntime, endpoint: UdpEndpoint, settings: ControllerLoopSettings,
                   log=None, should_stop=lambda: False, announce=None) -> ControllerLoopReport:  # fmt: skip
    """Run the loop of the module docstring until ``settings.seconds`` pass or ``should_stop()``.

    Args:
        runtime: the controller (stack, supervisor, decoder).
        endpoint: bound, with the robot as its peer.
        settings: the loop's timing.
        log: a :class:`deploy.log.FlightLog`, or None.
        should_stop: polled every tick (e.g. set by a signal handler).
        announce: called with a line for the operator when the supervisor arms or refuses to.
    """
    threaded = settings.step_deadline_s is not None and not settings.lockstep
    with _switch_interval(SWITCH_INTERVAL_S) if threaded else contextlib.nullcontext():
        return _run(runtime, endpoint, settings, log, should_stop, announce)


class DeadlineSender:
    """A thread that sends a runtime's overdue frames (:meth:`deploy.runtime.ControllerRuntime.overdue`:
    a step runs and no frame has gone out since the grid point), waking ``deadline_s`` after each
    point of a grid of period ``period_s`` from ``grid_ns`` (``time.monotonic_ns``); the run's times
    count from ``t_start_ns``.

    Attributes:
        sent: overdue frames sent.
        delays_ns: per frame sent, from its deadline to its send [ns].
        errors: exceptions caught (the thread goes on; the loop reports them).
    """

    def __init__(self, runtime: ControllerRuntime, endpoint: UdpEndpoint, period_s: float, deadline_s: float,
                 grid_ns: int, t_start_ns: int, log=None) -> None:  # fmt: skip
        self.runtime, self.endpoint, self.log = runtime, endpoint, log
        self.period_s, self.deadline_ns = period_s, round(deadline_s * 1e9)
        self.grid_ns, self.t_start_ns = grid_ns, t_start_ns
        self.sent = self.errors = 0
        self.delays_ns: list[int] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rfmpc-deadline", daemon=True)

    def __enter__(self) -> DeadlineSender:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def _received(self, data: bytes, result) -> None:
        if self.log is not None:
            self.log.state(time.monotonic_ns(), data, result)

    def _run(self) -> None:
        timer = PeriodicTimer(self.period_s, start_ns=self.grid_ns + self.deadline_ns)
        previous = time.monotonic_ns()
        while not self._stop.is_set():
            timer.wait()  # the deadline of the grid's next point
            try:
                now = time.monotonic_ns()
                t, period = (now - self.t_start_ns) * 1e-9, (now - previous) * 1e-9
                point = timer.deadline_ns - self.deadline_ns
                receive = self.endpoint.receive_all
                data = self.runtime.overdue(t, period, point, receive, self._received)
                previous = now
                if data is not None:
                    self.endpoint.send(data)
                    self.delays_ns.append(time.monotonic_ns() - timer.deadline_ns)
                    self.sent += 1
                    if self.log is not None:
                        self.log.command(time.monotonic_ns(), data)
            except Exception:  # counted and reported; the loop's own frames go on
                self.errors += 1


@contextlib.contextmanager
def _switch_interval(seconds: float):
    previous = sys.getswitchinterval()
    sys.setswitchinterval(seconds)
    try:
        yield
    finally:
        sys.setswitchinterval(previous)


def _run(runtime: ControllerRuntime, endpoint: UdpEndpoint, settings: ControllerLoopSettings, log,
         should_stop, announce) -> ControllerLoopReport:  # fmt: skip
    report, carried = ControllerLoopReport(), _Carried()
    timer = PeriodicTimer(settings.period_s)
    t_start = previous_woke = time.monotonic_ns()
    sender = None
    try:
        for k in range(round(settings.seconds / settings.period_s)):
            if should_stop():
                break
            if settings.lockstep:
                first = not runtime.decoder.counters["accepted"]
                if not endpoint.wait(settings.first_state_wait_s if first else settings.lockstep_timeout_s):
                    break  # no lockstep robot, or it stopped
                woke, t = time.monotonic_ns(), k * settings.period_s
            else:
                error = timer.wait()
                woke = time.monotonic_ns()
                t = (woke - t_start) * 1e-9
                if k:
                    report.period_error_ns.append(error)
                    runtime.supervisor.loop_period((woke - previous_woke) * 1e-9)
                elif settings.step_deadline_s is not None:
                    sender = DeadlineSender(runtime, endpoint, settings.period_s, settings.step_deadline_s,
                                            timer.deadline_ns, t_start, log).__enter__()  # fmt: skip
                previous_woke = woke
            _tick(runtime, endpoint, settings, log, announce, report, carried, woke, t)
    finally:
        if sender is not None:
            sender.__exit__(None, None, None)
            report.overdue_frames, report.deadline_errors = sender.sent, sender.errors
            report.overdue_delay_ns = sender.delays_ns
    report.skipped_deadlines = timer.skipped
    return report


def _tick(runtime: ControllerRuntime, endpoint: UdpEndpoint, settings: ControllerLoopSettings, log, announce,
          report: ControllerLoopReport, carried: _Carried, woke: int, t: float) -> None:  # fmt: skip
    """One tick of the loop (steps 1-4 of the module docstring), woken at ``woke`` [ns], at ``t`` [s]."""
    sup = runtime.supervisor
    for data in endpoint.receive_all():
        result = runtime.on_state(data, t)
        carried.good_states = carried.good_states + 1 if isinstance(result, Accept) and not sup.faults else 0
        if log is not None:
            log.state(woke, data, result)
    received = time.monotonic_ns()
    sup.heartbeat(t)
    if settings.arm and report.armed_at_s is None and report.arm_refusal is None:
        _try_arm(runtime, settings, carried.good_states, t, report)
        if announce is not None and report.armed_at_s is not None:
            announce(f"armed at {t:.3f} s: ramping to the stand for {sup.config.ramp_s:g} s")
        elif announce is not None and report.arm_refusal is not None:
            announce(f"not armed: {report.arm_refusal}")
    data = runtime.tick(t)  # None: the deadline thread sent this tick's frame
    computed = time.monotonic_ns()
    if data is not None:
        endpoint.send(data)
    sent = time.monotonic_ns()
    _record(report, runtime, woke, received, computed, sent)
    if log is not None:
        _log_tick(log, runtime, sent, data, carried)


def _try_arm(runtime: ControllerRuntime, settings: ControllerLoopSettings, good_states: int, t: float,
             report: ControllerLoopReport) -> None:  # fmt: skip
    sup = runtime.supervisor
    if good_states >= settings.startup_states and sup.arm(t):
        report.armed_at_s = t
    elif t > settings.arm_timeout_s:
        enough = good_states >= settings.startup_states
        report.arm_refusal = (
            sup.refusal if enough else f"fewer than {settings.startup_states} good states in a row"
        )


def _record(report: ControllerLoopReport, runtime: ControllerRuntime, woke: int, received: int,
            computed: int, sent: int) -> None:  # fmt: skip
    report.ticks += 1
    report.compute_ns.append(sent - woke)
    stages = report.stage_ns
    stages["receive"].append(received - woke)
    for name in ("stack", "gate", "encode"):
        stages[name].append(runtime.stage_ns[name])
    stages["send"].append(sent - computed)
    report.mpc_tick.append(runtime.stepped and runtime.mpc_solved)


def _log_tick(log, runtime: ControllerRuntime, t_ns: int, data: bytes | None, carried: _Carried) -> None:
    sup = runtime.supervisor
    if data is not None:
        log.command(t_ns, data)
    if runtime.stepped:
        log.estimate(t_ns, runtime.stack.body)
    command = runtime.stack.last_command if runtime.stepped else None
    if command is not None and command.mpc is not carried.logged_mpc:
        carried.logged_mpc = command.mpc
        log.mpc(t_ns, command.mpc.forces_world)
    seen = (sup.mode, int(sup.faults))
    if seen != carried.logged_mode:
        carried.logged_mode = seen
        log.supervisor(t_ns, sup.mode.name, [f.name for f in type(sup.faults) if f & sup.faults])
