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

In ``lockstep`` the loop does not follow the wall clock: each tick waits for the next STATE frame
(up to ``lockstep_timeout_s``, ``first_state_wait_s`` for the first; a wait that long ends the
run) and the controller's clock advances one period per tick, so a run against a lockstep robot
is repeatable.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from deploy.clock import PeriodicTimer
from deploy.protocol import Accept
from deploy.runtime import ControllerRuntime
from deploy.transport import UdpEndpoint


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
    """

    period_s: float = 0.002
    seconds: float = 10.0
    arm: bool = False
    startup_states: int = 25
    arm_timeout_s: float = 5.0
    lockstep: bool = False
    lockstep_timeout_s: float = 1.0
    first_state_wait_s: float = 120.0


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
    report, sup = ControllerLoopReport(), runtime.supervisor
    timer = PeriodicTimer(settings.period_s)
    n_ticks = round(settings.seconds / settings.period_s)
    t_start = time.monotonic_ns()
    good_states, mode_seen, previous_woke = 0, None, t_start
    last_mpc = None
    for k in range(n_ticks):
        if should_stop():
            break
        if settings.lockstep:
            first = not runtime.decoder.counters["accepted"]
            if not endpoint.wait(settings.first_state_wait_s if first else settings.lockstep_timeout_s):
                break  # no lockstep robot, or it stopped
            woke = time.monotonic_ns()
            t = k * settings.period_s
        else:
            if k:
                report.period_error_ns.append(timer.wait())
            else:
                timer.wait()
            woke = time.monotonic_ns()
            t = (woke - t_start) * 1e-9
            if k:
                sup.loop_period((woke - previous_woke) * 1e-9)
            previous_woke = woke
        for data in endpoint.receive_all():
            result = runtime.on_state(data, t)
            good_states = good_states + 1 if isinstance(result, Accept) and not sup.faults else 0
            if log is not None:
                log.state(woke, data, result)
        received = time.monotonic_ns()
        sup.heartbeat(t)
        if settings.arm and report.armed_at_s is None and report.arm_refusal is None:
            _try_arm(runtime, settings, good_states, t, report)
            if announce is not None and report.armed_at_s is not None:
                announce(f"armed at {t:.3f} s: ramping to the stand for {sup.config.ramp_s:g} s")
            elif announce is not None and report.arm_refusal is not None:
                announce(f"not armed: {report.arm_refusal}")
        data = runtime.tick(t)
        computed = time.monotonic_ns()
        endpoint.send(data)
        sent = time.monotonic_ns()
        _record(report, runtime, woke, received, computed, sent)
        if log is not None:
            mode_seen, last_mpc = _log_tick(log, runtime, sent, data, mode_seen, last_mpc)
    report.skipped_deadlines = timer.skipped
    return report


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


def _log_tick(log, runtime: ControllerRuntime, t_ns: int, data: bytes, mode_seen, last_mpc):
    sup = runtime.supervisor
    log.command(t_ns, data)
    if runtime.stepped:
        log.estimate(t_ns, runtime.stack.body)
    command = runtime.stack.last_command if runtime.stepped else None
    if command is not None and command.mpc is not last_mpc:
        last_mpc = command.mpc
        log.mpc(t_ns, command.mpc.forces_world)
    seen = (sup.mode, int(sup.faults))
    if seen != mode_seen:
        log.supervisor(t_ns, sup.mode.name, [f.name for f in type(sup.faults) if f & sup.faults])
    return seen, last_mpc
