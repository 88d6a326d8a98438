"""deploy.runtime with deploy.sim_robot in lockstep: the stack trots behind the wire, and the
faults of the state stream, the command stream and the controller give damping on the frames that
are actually sent."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from deploy.faults import LinkFaultInjector, parse_fault
from deploy.protocol import MODE_ACTIVE, MODE_DAMP, MSG_CMD, MSG_STATE, Accept, FrameDecoder
from deploy.runtime import ControllerRuntime
from deploy.sim_robot import FAULT_WATCHDOG, FirmwareConfig, SimRobot
from deploy.supervisor import Fault, Mode, SafetyConfig, SafetySupervisor
from deploy.tasks import WIRE_JOINT_DAMPING_KD, task_config
from rfmpc.stack import JointCommand, LocomotionStack, RampSpec, preset

SAFETY = SafetyConfig()
T_B = 0.001  # one STATE frame and one control tick per 1 kHz physics step here


class Loop:
    """A SimRobot and a ControllerRuntime in lockstep: a control tick (and a STATE frame) every
    ``period_steps`` physics steps; ``sent`` records (t, mode) of every CMD frame the controller
    sent (a tick's own, or a deadline thread's). The stack is the walking trot
    ramping to ``vx_mps`` with ``stack_changes``, or ``config``; ``safety`` is the supervisor's."""

    def __init__(
        self, vx_mps: float = 0.5, faults: tuple = (), policy=None, config=None, period_steps: int = 1,
        safety: SafetyConfig = SAFETY, **stack_changes,
    ) -> None:  # fmt: skip
        self.robot = SimRobot(FirmwareConfig(), seed=0, faults=faults)
        self.state = self.robot.reset()
        stand = FrameDecoder(MSG_STATE).decode(self.state).frame.q
        if config is None:
            config = preset("walking_trot", reference=RampSpec(vx_mps=vx_mps), **stack_changes)
        self.supervisor = SafetySupervisor(safety, stand)
        self.runtime = ControllerRuntime(LocomotionStack.from_config(config), self.supervisor, session=77,
                                         policy=policy)  # fmt: skip
        self.recorder = FrameDecoder(MSG_CMD)
        self.sent: list[tuple[float, int]] = []
        self.armed = False
        self.period_steps, self._step = period_steps, 0
        self._pending: dict[str, list[bytes]] = {"cmd": [], "state": []}

    def run(
        self, seconds: float, drop_state=lambda t: False, drop_command=lambda t: False, link=None
    ) -> None:
        """``seconds`` of lockstep; ``link``, a LinkFaultInjector, carries the frames both ways."""
        for _ in range(round(seconds / T_B)):
            t = self.robot.t_s
            commands = []
            if self._step % self.period_steps == 0:
                states = [self.state] if link is None else self._through(link, "state", self.state, t)
                for state in states if not drop_state(t) else []:
                    self.runtime.on_state(state, t)
                self.supervisor.heartbeat(t)
                if not self.armed:  # the operator arms as soon as the robot's state arrives
                    self.armed = self.supervisor.arm(t)
                data = self.runtime.tick(t)  # None: a deadline thread sent the tick's frames
                for frame in [data] if data is not None else []:
                    decoded = self.recorder.decode(frame)
                    assert isinstance(decoded, Accept)
                    self.sent.append((t, decoded.frame.mode))
                    commands += [frame] if link is None else self._through(link, "cmd", frame, t)
            elif link is not None:  # between ticks, delayed commands still arrive when due
                commands = self._through(link, "cmd", None, t)
            for command in commands if not drop_command(t) else []:
                self.robot.receive(command)
            self._step += 1
            self.state = self.robot.step()

    def _through(self, link, direction: str, data: bytes | None, t: float) -> list[bytes]:
        if data is not None:
            link.send(direction, data, t)
        for d, frame in link.due(t):
            self._pending[d].append(frame)
        out, self._pending[direction] = self._pending[direction], []
        return out

    def trace(self) -> np.ndarray:
        return np.array(self.robot.trace)  # t, p (3), v (3)


@pytest.fixture(scope="module")
def trot() -> Loop:
    loop = Loop()
    loop.run(3.5)
    return loop


def test_the_stack_trots_behind_the_wire_after_its_ramp(trot):
    trace = trot.trace()
    late = trace[trace[:, 0] > 2.5]  # after the 1 s ramp to the stand and the 1 s velocity ramp
    assert abs(late[:, 4].mean() - 0.5) <= 0.1 and trace[:, 3].min() > 0.15
    assert not trot.supervisor.faults and trot.supervisor.mode is Mode.ACTIVE
    assert trot.robot.decoder.counters["accepted"] == len(trot.sent) and trot.robot.damp_steps == 0
    modes = [mode for _, mode in trot.sent]
    # the robot's first state precedes the session (refused): damping, then armed on the second
    assert modes[0] == MODE_DAMP and set(modes[1:]) == {MODE_ACTIVE}
    assert trot.runtime.decoder.counters["session"] == 1
    assert trot.runtime.counters["stack_steps"] >= 2400


def test_a_dropped_state_stream_gives_damping_within_the_timeout_and_a_control_tick():
    loop = Loop()
    gap = (1.6, 1.65)  # 50 ms without STATE frames, while trotting
    loop.run(1.7, drop_state=lambda t: gap[0] <= t < gap[1])
    last_good = max(t for t, _ in loop.sent if t < gap[0])
    first_damp = min(t for t, mode in loop.sent if mode == MODE_DAMP and t >= gap[0])
    assert first_damp - last_good <= SAFETY.state_timeout_s + T_B + 1e-9
    assert all(mode == MODE_DAMP for t, mode in loop.sent if t >= first_damp)  # latched, also after the gap
    assert loop.supervisor.faults & Fault.STATE_STALE


def test_a_dropped_command_stream_trips_the_firmware_watchdog_and_the_controller_latches_it():
    loop = Loop()
    gap = (1.6, 1.65)
    loop.run(1.7, drop_command=lambda t: gap[0] <= t < gap[1])
    assert loop.robot.damp_steps > 0 and loop.supervisor.faults & Fault.ROBOT
    damped = loop.robot.damp_steps * T_B
    assert damped >= gap[1] - gap[0] - FirmwareConfig().watchdog_s - 2 * T_B  # damping from W_cmd on
    assert all(
        mode == MODE_DAMP for t, mode in loop.sent if t >= gap[1]
    )  # the stream came back: still damping
    assert not loop.robot.fault_bits & FAULT_WATCHDOG  # the controller's DAMP frames acknowledged it


def test_an_exception_in_the_stack_gives_damping_and_the_loop_goes_on():
    loop = Loop()
    loop.run(1.2)

    def broken(measurement):
        raise RuntimeError("injected")

    loop.runtime.stack.step = broken
    loop.run(0.1)
    assert loop.supervisor.faults & Fault.CONTROLLER and loop.runtime.counters["controller_errors"] == 1
    assert all(mode == MODE_DAMP for _, mode in loop.sent[-99:])


def test_a_command_the_encoder_refuses_is_replaced_by_damping_not_raised():
    stack = LocomotionStack.from_config(preset("walking_trot"))
    supervisor = SafetySupervisor(SAFETY, np.tile([0.0, 0.9, -1.6], 4))
    runtime = ControllerRuntime(stack, supervisor, session=5)
    real = supervisor.command
    nan = np.full(12, np.nan)
    supervisor.command = lambda t, desired: (MODE_ACTIVE, JointCommand(nan, nan, nan, nan, nan))  # broken
    data = runtime.tick(0.0)
    supervisor.command = real
    frame = FrameDecoder(MSG_CMD).decode(data).frame
    assert frame.mode == MODE_DAMP and runtime.counters["encode_errors"] == 1
    assert supervisor.faults & Fault.CONTROLLER


@pytest.mark.parametrize(
    ("fault", "expected"),
    [("imu_freeze", Fault.IMU_FROZEN), ("encoder_jump,joint=4,rad=0.3", Fault.ENCODER_JUMP),
     ("over_temperature,c=95", Fault.OVER_TEMPERATURE), ("low_battery,v=19", Fault.BATTERY)],
)  # fmt: skip
def test_a_robot_fault_while_trotting_latches_its_fault_and_damping_follows(fault, expected):
    """B1, B3, B6, B8: the robot reports a frozen IMU, an encoder jump, an over-temperature, a low
    battery from 1.5 s on; the frames sent damp from within the freeze time (B1) or the same
    tick (the others), and keep damping."""
    loop = Loop(faults=(parse_fault(f"{fault},at=1.5"),))
    loop.run(1.6)
    assert loop.supervisor.faults & expected
    first_damp = min(t for t, mode in loop.sent if mode == MODE_DAMP and t >= 1.5)
    assert first_damp - 1.5 <= (SAFETY.imu_freeze_s + 2 * T_B if expected is Fault.IMU_FROZEN else 2 * T_B)
    assert {mode for t, mode in loop.sent if t >= first_damp} == {MODE_DAMP}
    assert {mode for t, mode in loop.sent if 1.05 < t < 1.5} == {MODE_ACTIVE}


def test_a_round_trip_beyond_the_command_watchdog_is_a_latency_fault_and_damping_follows():
    """A8: from 1.6 s every CMD frame is 7 ms late and every STATE frame 5 ms (each onset gap within
    its watchdog; a 13 ms round trip, beyond the 12 ms limit): the controller latches LATENCY at the
    first late acknowledgement and sends only damping."""
    loop = Loop()
    delays = [parse_fault("delay,ms=7,dir=cmd,at=1.6"), parse_fault("delay,ms=5,dir=state,at=1.6")]
    loop.run(1.7, link=LinkFaultInjector(delays))
    trips = loop.runtime.round_trips_s
    assert max(trips[:100]) <= 0.0011 and max(trips) > SAFETY.latency_max_s
    assert loop.supervisor.faults == Fault.LATENCY
    first_damp = min(t for t, mode in loop.sent if mode == MODE_DAMP and t >= 1.6)
    assert first_damp - 1.6 <= 0.007 + 0.005 + 2 * T_B  # the first late acknowledgement
    assert {mode for t, mode in loop.sent if t >= first_damp} == {MODE_DAMP}


def test_ten_percent_loss_both_ways_is_counted_exactly_and_the_trot_goes_on():
    """A4: 10 % of the frames lost each way while trotting: the robot's decoder counts exactly the
    commands dropped, and nothing trips (every gap is within the watchdogs)."""
    loop = Loop()
    link = LinkFaultInjector([parse_fault("drop,p=0.1,at=1.2")], seed=4)
    loop.run(2.5, link=link)
    assert loop.robot.decoder.counters["lost"] == link.counters["drop:cmd"] > 100
    assert not loop.supervisor.faults and loop.robot.damp_steps == 0
    assert np.array(loop.robot.trace)[:, 3].min() > 0.15


def test_a_solve_past_its_deadline_is_discarded_every_tick_still_sends_and_a_run_of_them_is_a_fault(
    monkeypatch,
):
    """C2: MPC updates stalled 5 ms (past the 1.5 ms budget) are discarded as LATE and the MPC's
    fallback keeps the trot; every tick still sends its frame, a validated command. One stall more
    than ``mpc_failures_max`` in a row is a SOLVER fault, and only damping follows."""
    import rfmpc.locomotion

    calls, real = [0], rfmpc.locomotion.periodic_tick
    limit = SAFETY.mpc_failures_max
    stalled = set(range(100, 100 + limit)) | set(range(200, 201 + limit))  # MPC updates, 250 Hz

    def stalling_tick(*args):
        calls[0] += 1
        if calls[0] in stalled:
            time.sleep(0.005)
        return real(*args)

    monkeypatch.setattr(rfmpc.locomotion, "periodic_tick", stalling_tick)
    loop = Loop(mpc_time_budget_s=SAFETY.mpc_budget_s)
    loop.run(1.0 + 150 * 0.004)  # the ramp, then 150 MPC updates: the first stalls are past
    assert calls[0] > 100 + limit
    assert loop.runtime.counters["mpc_late"] >= limit and not loop.supervisor.faults
    assert len(loop.sent) == round((1.0 + 150 * 0.004) / T_B)  # a frame every tick
    first_active = next(k for k, (_, mode) in enumerate(loop.sent) if mode == MODE_ACTIVE)
    assert first_active <= 2 and all(mode == MODE_ACTIVE for _, mode in loop.sent[first_active:])
    while not loop.supervisor.faults and calls[0] <= 210 + limit:
        loop.run(T_B)
    assert loop.supervisor.faults == Fault.SOLVER and calls[0] == 200 + limit  # the (limit + 1)-th stall
    loop.run(0.1)
    modes = [mode for _, mode in loop.sent[first_active:]]
    fault_tick = modes.index(MODE_DAMP)
    assert all(mode == MODE_DAMP for mode in modes[fault_tick:])
    assert loop.trace()[:, 3].min() > 0.15  # it stood through the first stalls


class StalledMPC:
    """MPC updates (the calls ``stalled`` of the compiled tick) that block the loop's tick. Meanwhile
    a thread plays the free-running loop's deadline thread: once per tick period from the blocked
    tick on, it steps the robot (its physics goes on), reads the robot's new state (``live``; else
    none) and sends the runtime's overdue frame, ``frames`` times, and then releases the update.
    ``held`` lists, per stall, the frames sent while it blocked; ``too_soon`` what the runtime gave
    when a frame had gone out since the time asked about (the tick's own before the stall, then
    each held one)."""

    def __init__(self, monkeypatch, loop: Loop, stalled: set[int], frames: int = 3, live: bool = True):
        import rfmpc.locomotion

        self.loop, self.calls, self.stalled, self.frames, self.live = loop, 0, stalled, frames, live
        self.held: list[list] = []
        self.too_soon: list[bytes | None] = []
        self._compiled_tick = rfmpc.locomotion.periodic_tick
        monkeypatch.setattr(rfmpc.locomotion, "periodic_tick", self._mpc_tick)

    def _mpc_tick(self, *args):
        self.calls += 1
        if self.calls in self.stalled:
            release = threading.Event()
            deadline = threading.Thread(target=self._deadline, args=(release,))
            deadline.start()
            assert release.wait(timeout=60.0)
            deadline.join()
        return self._compiled_tick(*args)

    def _deadline(self, release: threading.Event) -> None:
        loop, held = self.loop, []
        minute_ago = time.monotonic_ns() - 60_000_000_000
        self.too_soon.append(loop.runtime.overdue(loop.robot.t_s, T_B, minute_ago))  # the last tick's frame
        for _ in range(self.frames):
            loop.state = loop.robot.step()
            receive = (lambda: [loop.state]) if self.live else None
            point = time.monotonic_ns()
            data = loop.runtime.overdue(loop.robot.t_s, T_B, point, receive=receive)
            self.too_soon.append(loop.runtime.overdue(loop.robot.t_s, None, point))  # that frame, made since
            frame = FrameDecoder(MSG_CMD).decode(data).frame
            held.append(frame)
            loop.sent.append((loop.robot.t_s, frame.mode))
            loop.robot.receive(data)
        self.held.append(held)
        release.set()


def test_a_step_past_its_deadline_has_its_frames_sent_on_time_and_its_command_discarded(monkeypatch):
    """C2, the frames on time: MPC updates blocked while three tick deadlines pass, three in a
    row and then four. At each deadline, the deadline thread gets a frame from the runtime while
    the solve is still blocked: ACTIVE, the last command the stack made. The late step's command
    is discarded (its tick sends nothing of its own). Its MPC result, which the stack steps on
    from, counts as it came: solved (with no time budget here; a solve past the budget is LATE,
    the test above), so no run of late steps is a SOLVER fault, and the trot goes on."""
    limit = SAFETY.mpc_failures_max
    loop = Loop()
    stalled = set(range(100, 100 + limit)) | set(range(200, 201 + limit))
    stall = StalledMPC(monkeypatch, loop, stalled)
    loop.run(1.0 + 250 * 0.004)  # the ramp, then 250 MPC updates: the stalls are past
    counters = loop.runtime.counters
    assert stall.calls > 210 and not loop.supervisor.faults and loop.supervisor.mode is Mode.ACTIVE
    assert counters["mpc_late"] == 0 and counters["mpc_solved"] == stall.calls
    assert stall.too_soon == [None] * (len(stalled) * 4)
    assert counters["late_steps"] == len(stalled) and counters["held_frames"] == 3 * len(stalled)
    ticks = round((1.0 + 250 * 0.004) / T_B)
    assert len(loop.sent) == ticks - len(stalled) + 3 * len(stalled)  # late ticks: the thread's frames
    assert np.all(np.diff([t for t, _ in loop.sent]) > 0.0)  # one frame per physics step: none missed
    first_active = next(k for k, (_, mode) in enumerate(loop.sent) if mode == MODE_ACTIVE)
    assert all(mode == MODE_ACTIVE for _, mode in loop.sent[first_active:])
    for held in stall.held:  # one command, held: the one made before the stall
        assert all(np.array_equal(frame.tau_ff, held[0].tau_ff) for frame in held)
        assert np.abs(held[0].tau_ff).max() > 0.1 and {frame.mode for frame in held} == {MODE_ACTIVE}
    assert loop.trace()[:, 3].min() > 0.15  # it trotted through the stalls


@pytest.mark.parametrize("live", [True, False], ids=["states-read", "states-unread"])
def test_a_step_that_does_not_end_has_its_held_frames_stop_at_the_first_limit(monkeypatch, live):
    """A step blocked for 30 tick deadlines. With the robot's states read by the deadline thread,
    its frames hold the last command for ``mpc_failures_max`` MPC periods (12 ms): then CONTROLLER.
    With none read, they stop when the newest state is older than the state timeout (6 ms):
    STATE_STALE. Then they are damping, latched."""
    loop = Loop()
    stall = StalledMPC(monkeypatch, loop, {100}, frames=30, live=live)
    loop.run(1.0 + 120 * 0.004)
    assert loop.supervisor.faults == (Fault.CONTROLLER if live else Fault.STATE_STALE)
    hold_limit_s = SAFETY.mpc_failures_max * SAFETY.control_period_s
    active = round((hold_limit_s if live else SAFETY.state_timeout_s) / T_B)
    assert [frame.mode for frame in stall.held[0]] == [MODE_ACTIVE] * active + [MODE_DAMP] * (30 - active)
    modes = [mode for _, mode in loop.sent]
    assert all(mode == MODE_DAMP for mode in modes[modes.index(MODE_DAMP, 100) :])


def test_the_first_step_after_the_ramp_past_its_deadline_holds_the_stand(monkeypatch):
    """The first step, which starts the stack over, blocked past three deadlines: the deadline
    thread's frames hold the ramp's last command, the stand with its gains, and the trot goes on."""
    loop = Loop()
    stall = StalledMPC(monkeypatch, loop, {1})
    loop.run(1.2)
    (held,) = stall.held
    assert [frame.mode for frame in held] == [MODE_ACTIVE] * 3
    for frame in held:
        assert np.allclose(frame.q, loop.supervisor.stand_q, atol=1e-6) and not frame.tau_ff.any()
        assert np.allclose(frame.kp, SAFETY.stand_kp) and np.allclose(frame.kd, SAFETY.stand_kd)
    loop.run(1.0)
    counters = loop.runtime.counters
    assert not loop.supervisor.faults and counters["late_steps"] == 1 and not counters["mpc_late"]
    assert loop.supervisor.mode is Mode.ACTIVE and loop.trace()[:, 3].min() > 0.15


def test_no_frame_is_overdue_while_no_step_runs():
    loop = Loop()
    loop.run(1.3)
    assert loop.runtime.overdue(1.3, T_B) is None and not loop.runtime.counters["held_frames"]


@pytest.mark.parametrize("phase", [0, 1])
def test_states_at_half_the_tick_rate_start_the_task_on_the_newest_state_after_the_ramp(phase):
    """A state every other tick: the first active tick after the ramp may come with no new state;
    the stack then starts on the newest (fresh) one instead of finding no command to send."""
    loop = Loop()
    loop.run(2.0, drop_state=lambda t: round(t / T_B) % 2 == phase)
    assert not loop.supervisor.faults, loop.supervisor.faults
    assert loop.supervisor.mode is Mode.ACTIVE and loop.runtime.counters["stack_steps"] > 400


@pytest.mark.parametrize(
    "changes, status",
    [({"fz_min_N": 100.0}, "infeasible"), ({"r": (1e-10, 2e-10, 1e-10)}, "ill_conditioned")],
    ids=["C1-infeasible", "C4-ill-conditioned"],
)
def test_an_mpc_that_cannot_solve_sends_its_fallback_then_damping_after_the_limit(changes, status):
    """C1 and C4 on the frames: an MPC whose every update is infeasible (a minimum normal force
    above the maximum) or ill-conditioned (force weights 1e-9 of the preset's) is refused each
    time; its fallback goes out as validated commands for ``mpc_failures_max`` updates, then
    ``SOLVER`` latches and only damping follows."""
    mpc = replace(preset("walking_trot").mpc, **changes)
    loop = Loop(mpc=mpc)
    loop.run(1.2)
    limit = SAFETY.mpc_failures_max
    assert loop.supervisor.faults == Fault.SOLVER
    assert loop.runtime.counters[f"mpc_{status}"] == limit + 1 and not loop.runtime.counters["mpc_solved"]
    modes = [mode for _, mode in loop.sent]
    first_active = modes.index(MODE_ACTIVE)
    damped = modes.index(MODE_DAMP, first_active)
    assert all(mode == MODE_DAMP for mode in modes[damped:]) and damped > first_active + 900  # after the ramp


def test_the_wire_trot_with_its_joint_damping_keeps_trotting_with_commands_8_ms_late():
    """The task behind the wire (500 Hz control, ``deploy.tasks``), its commands delivered 8 ms
    late: with :data:`deploy.tasks.WIRE_JOINT_DAMPING_KD` on the commands it trots on."""
    config = task_config("trot", 0.5, 0.002)
    assert config.joint_damping_kd == WIRE_JOINT_DAMPING_KD > 0.0
    loop = Loop(config=config, period_steps=2)
    loop.run(4.0, link=LinkFaultInjector([parse_fault("delay,ms=8,dir=cmd")], seed=0))
    assert not loop.supervisor.faults, loop.supervisor.faults
    trace = loop.trace()
    late = trace[trace[:, 0] > 3.0]
    assert abs(late[:, 4].mean() - 0.5) <= 0.1 and trace[:, 3].min() > 0.15
    mode, command = loop.runtime.last_command
    assert mode == MODE_ACTIVE and np.array_equal(command.kd, np.full(12, WIRE_JOINT_DAMPING_KD))
