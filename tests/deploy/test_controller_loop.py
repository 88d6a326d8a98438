"""deploy.controller_loop's deadline thread, in real time against a stand-in runtime and endpoint."""

from __future__ import annotations

import itertools
import time

import pytest

from deploy.controller_loop import ControllerLoopSettings, DeadlineSender


class OverdueRecorder:
    """A runtime whose step is overdue from the third call on; the fifth call raises."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, float, int, int]] = []

    def overdue(self, t_s: float, period_s: float, since_ns: int, receive, received) -> bytes | None:
        self.calls.append((t_s, period_s, since_ns, time.monotonic_ns()))
        assert receive() == [b"state"]
        if len(self.calls) == 5:
            raise RuntimeError("injected")
        return b"held" if len(self.calls) >= 3 else None


class Endpoint:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, data: bytes) -> bool:
        self.sent.append(data)
        return True

    def receive_all(self) -> list[bytes]:
        return [b"state"]


def test_the_deadline_thread_asks_at_each_ticks_deadline_about_its_grid_point_and_sends_what_is_overdue():
    """Grid points every 10 ms from ``start``, deadlines 8 ms after each: the thread asks about
    each point from the next one on, at or after its deadline."""
    runtime, endpoint = OverdueRecorder(), Endpoint()
    start = time.monotonic_ns()
    with DeadlineSender(runtime, endpoint, 0.01, 0.008, start, start) as sender:
        time.sleep(0.3)
    times = [t for t, _, _, _ in runtime.calls]
    assert len(times) >= 8 and times[0] >= 0.018  # the next grid point's deadline
    assert all(b > a for a, b in itertools.pairwise(times))
    points = [since for _, _, since, _ in runtime.calls]
    assert points[0] >= start + 10_000_000 and all(b > a for a, b in itertools.pairwise(points))
    assert all((since - start) % 10_000_000 == 0 for since in points)  # on the grid (a stall skips points)
    assert all(asked >= since + 8_000_000 for _, _, since, asked in runtime.calls)
    assert all(period > 0.0 for _, period, _, _ in runtime.calls)
    assert sender.errors == 1 and sender.sent == len(endpoint.sent) == len(times) - 3  # not 1, 2, 5
    assert len(sender.delays_ns) == sender.sent and min(sender.delays_ns) >= 0
    assert set(endpoint.sent) == {b"held"}


@pytest.mark.parametrize("deadline", [0.0, 0.002, 0.003, -0.001, float("nan")])
def test_a_deadline_outside_the_period_is_refused(deadline):
    with pytest.raises(ValueError, match="step_deadline_s"):
        ControllerLoopSettings(period_s=0.002, step_deadline_s=deadline)
