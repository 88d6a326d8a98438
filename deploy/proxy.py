"""A UDP proxy between the controller and the robot that applies scripted link faults.

The controller sends its CMD frames to the proxy's controller-side socket (its ``--robot``), the
robot its STATE frames to the robot-side socket (its ``--controller``). Each datagram goes through
a :class:`deploy.faults.LinkFaultInjector` on the proxy's clock (seconds since it started) and is
passed on when due. Frames are not parsed: a CMD is whatever arrives from the controller's side.
"""

from __future__ import annotations

import select
import time

from deploy.faults import FaultSpec, LinkFaultInjector
from deploy.transport import UdpEndpoint


def run_proxy(controller: tuple[str, int], robot: tuple[str, int], bind_controller_side: tuple[str, int],
              bind_robot_side: tuple[str, int], faults: list[FaultSpec], seed: int, seconds: float,
              should_stop=lambda: False) -> dict[str, int]:  # fmt: skip
    """Forward for ``seconds`` [s] (see the module docstring); returns the injector's counters."""
    injector = LinkFaultInjector(faults, seed)
    with (
        UdpEndpoint(bind_controller_side, robot) as to_robot,
        UdpEndpoint(bind_robot_side, controller) as to_ctrl,
    ):
        start = time.monotonic()
        while time.monotonic() - start < seconds and not should_stop():
            wait = 1e-4 if injector.pending() else 0.01
            select.select([to_robot, to_ctrl], [], [], wait)
            now = time.monotonic() - start
            for data in to_robot.receive_all():
                injector.send("cmd", data, now)
            for data in to_ctrl.receive_all():
                injector.send("state", data, now)
            for direction, data in injector.due(now):
                (to_robot if direction == "cmd" else to_ctrl).send(data)
    return dict(injector.counters)
