"""The simulated robot served over UDP: CMD frames in, STATE frames out, ground truth kept.

:func:`serve` runs a :class:`deploy.sim_robot.SimRobot` on a :class:`deploy.transport.UdpEndpoint`:

* **Free-running** (default): physics steps at 1 kHz on the wall clock (absolute deadlines), a
  STATE frame every ``state_every`` steps. A step that starts more than a step late does not
  catch up: simulated time falls behind the wall clock instead (``wall_s`` in :func:`metrics`),
  since a burst of catch-up steps would run the drivers' watchdog out with no command in flight.
  Until the first valid CMD the robot stands still on its stand (no physics), reporting its state
  at the same rate, so that a controller can start.
* **Lockstep**: after each STATE frame the robot waits for the next datagram (up to
  ``lockstep_timeout_s`` of wall time), then runs ``state_every`` physics steps: repeatable
  against a lockstep controller.

Link faults (:class:`deploy.faults.LinkFaultInjector`) can act on the robot's own socket, on
simulated time: ``cmd`` frames as they arrive, ``state`` frames as they leave, from the first
valid CMD on (before it, simulated time stands still).

:func:`metrics` summarises a run: survival, velocity tracking, frames per verdict, damping.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from deploy.clock import PeriodicTimer
from deploy.faults import LinkFaultInjector
from deploy.protocol import MODE_ACTIVE, MODE_DAMP, Accept
from deploy.sim_robot import SimRobot
from deploy.transport import UdpEndpoint


@dataclass(frozen=True)
class ServerSettings:
    """The server's timing and what :func:`metrics` measures.

    Attributes:
        seconds: simulated time to run after the first valid CMD [s].
        state_every: physics steps per STATE frame (2: 500 Hz at the 1 kHz physics rate).
        lockstep: wait for a datagram after each STATE frame (see the module docstring).
        lockstep_timeout_s: the longest such wait [s of wall time].
        wait_s: the longest wait for the first valid CMD [s of wall time].
        vx_mps: the forward speed the controller was told to track, for ``mean_vel_error_mps``.
        settle_s: velocity tracking is measured from this long after the first ACTIVE frame [s].
    """

    seconds: float = 10.0
    state_every: int = 2
    lockstep: bool = False
    lockstep_timeout_s: float = 1.0
    wait_s: float = 120.0
    vx_mps: float = 0.5
    settle_s: float = 3.5


@dataclass
class ServerRecord:
    """What the server saw: per accepted CMD (simulated time [s], mode), the steps run, the wall
    time they took [s] and how many started more than a step late."""

    commands: list[tuple[float, int]]
    steps: int = 0
    started_wall_s: float | None = None
    wall_s: float = 0.0
    late_steps: int = 0


def serve(robot: SimRobot, endpoint: UdpEndpoint, settings: ServerSettings,
          injector: LinkFaultInjector | None = None, should_stop=lambda: False) -> ServerRecord:  # fmt: skip
    """Run the server of the module docstring on a reset ``robot`` (its first STATE frame sent here)."""
    record = ServerRecord(commands=[])
    link = _Link(robot, endpoint, None, record)  # simulated time stands still until the first CMD
    physics_dt = robot.backend.physics_dt_s
    link.send(robot.state_frame())
    if not _wait_for_controller(robot, link, settings, physics_dt, should_stop):
        return record
    link.injector = injector
    record.started_wall_s = time.monotonic()
    timer = PeriodicTimer(physics_dt)
    for step in range(round(settings.seconds / physics_dt)):
        if should_stop():
            break
        if settings.lockstep:
            if step and step % settings.state_every == 0:  # the first steps answer the first CMD
                endpoint.wait(settings.lockstep_timeout_s)
        else:
            timer.wait()
        link.receive()
        report = step % settings.state_every == settings.state_every - 1
        frame = robot.step(report=report)
        record.steps += 1
        if frame is not None:
            link.send(frame)
    record.wall_s = time.monotonic() - record.started_wall_s
    record.late_steps = timer.late
    return record


def _wait_for_controller(robot, link, settings, physics_dt, should_stop) -> bool:
    """Report the standing state until a valid CMD arrives; whether one did."""
    timer = PeriodicTimer(settings.state_every * physics_dt)
    deadline = time.monotonic() + settings.wait_s
    while not robot.decoder.counters["accepted"]:
        if should_stop() or time.monotonic() > deadline:
            return False
        if settings.lockstep:
            link.endpoint.wait(settings.lockstep_timeout_s)
        else:
            timer.wait()
        link.receive()
        if not robot.decoder.counters["accepted"]:
            link.send(robot.state_frame())
    return True


class _Link:
    """The robot's socket, through the link faults if any (on simulated time)."""

    def __init__(self, robot: SimRobot, endpoint: UdpEndpoint, injector, record: ServerRecord) -> None:
        self.robot, self.endpoint, self.injector, self.record = robot, endpoint, injector, record

    def receive(self) -> None:
        t = self.robot.t_s
        datagrams = self.endpoint.receive_all()
        if self.injector is not None:
            for data in datagrams:
                self.injector.send("cmd", data, t)
            datagrams = self._due("cmd", t)
        for data in datagrams:
            result = self.robot.receive(data)
            if isinstance(result, Accept):
                self.record.commands.append((t, result.frame.mode))

    def send(self, frame: bytes) -> None:
        if self.injector is None:
            self.endpoint.send(frame)
            return
        t = self.robot.t_s
        self.injector.send("state", frame, t)
        for data in self._due("state", t):
            self.endpoint.send(data)

    def _due(self, direction: str, t: float) -> list[bytes]:
        """Frames due by ``t`` going ``direction``; the other direction's are handled too."""
        out = []
        for d, data in self.injector.due(t):
            if d == direction:
                out.append(data)
            elif d == "state":
                self.endpoint.send(data)
            else:
                result = self.robot.receive(data)
                if isinstance(result, Accept):
                    self.record.commands.append((t, result.frame.mode))
        return out


def metrics(
    robot: SimRobot, record: ServerRecord, settings: ServerSettings, fault_at_s: float | None
) -> dict:
    """The run's ``metrics.json``.

    Keys: ``survived`` (the true CoM stayed above 0.12 m with the body's z axis within 1 rad of
    vertical), ``mean_vel_error_mps`` (mean |v_xy - (vx_mps, 0)| of the true CoM from ``settle_s``
    after the first ACTIVE frame to the end; NaN if the run ended before), ``frames`` (the CMD
    decoder's counters: accepted, lost and each reject reason; the command adds ``received``, the
    datagrams that reached the socket), ``damp_frames`` (accepted CMD
    frames in DAMP), ``watchdog_damp_steps`` (steps damped by the drivers' watchdog),
    ``first_damp_after_fault_ms`` (from ``fault_at_s`` to the first DAMP frame after it; None
    without a fault or without such a frame), ``seconds`` (simulated), ``steps``, ``wall_s`` (the
    wall time they took) and ``late_steps`` (steps that started more than a step late).
    """
    trace = np.array(robot.trace) if robot.trace else np.zeros((0, 8))
    survived = bool(trace.size) and bool(trace[:, 3].min() > 0.12 and trace[:, 7].min() > math.cos(1.0))
    active = [t for t, mode in record.commands if mode == MODE_ACTIVE]
    error = math.nan
    if active and trace.size:
        window = trace[trace[:, 0] >= active[0] + settings.settle_s]
        if len(window):
            error = float(np.mean(np.hypot(window[:, 4] - settings.vx_mps, window[:, 5])))
    first_damp = None
    if fault_at_s is not None:
        after = [t for t, mode in record.commands if mode == MODE_DAMP and t >= fault_at_s]
        first_damp = 1e3 * (after[0] - fault_at_s) if after else None
    return {
        "survived": survived,
        "mean_vel_error_mps": error,
        "frames": dict(robot.decoder.counters),
        "damp_frames": sum(mode == MODE_DAMP for _, mode in record.commands),
        "watchdog_damp_steps": robot.damp_steps,
        "first_damp_after_fault_ms": first_damp,
        "seconds": robot.t_s,
        "steps": record.steps,
        "wall_s": record.wall_s,
        "late_steps": record.late_steps,
    }
