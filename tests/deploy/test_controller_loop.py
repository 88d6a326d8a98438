"""deploy.controller_loop's deadline thread, in real time against a stand-in runtime and endpoint."""

from __future__ import annotations

import itertools
import time

import pytest

from deploy.controller_loop import ControllerLoopSettings, DeadlineSender


class OverdueRecorder:
    """A runtime whose step is overdue from the third call on; the fifth call raises."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, float, float]] = []

    def overdue(self, t_s: float, period_s: float, after_s: float, receive, received) -> bytes | None:
        self.calls.append((t_s, period_s, after_s))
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


def test_the_deadline_thread_asks_each_period_from_the_first_deadline_and_sends_what_is_overdue():
    runtime, endpoint = OverdueRecorder(), Endpoint()
    start = time.monotonic_ns()
    with DeadlineSender(runtime, endpoint, 0.01, 0.008, start, start) as sender:
        time.sleep(0.3)
    times = [t for t, _, _ in runtime.calls]
    assert len(times) >= 8 and times[0] >= 0.018  # the grid from the first deadline, then a period
    assert all(b > a for a, b in itertools.pairwise(times))
    assert all(period > 0.0 and after == 0.008 for _, period, after in runtime.calls)
    assert sender.errors == 1 and sender.sent == len(endpoint.sent) == len(times) - 3  # not 1, 2, 5
    assert set(endpoint.sent) == {b"held"}


@pytest.mark.parametrize("deadline", [0.0, 0.002, 0.003, -0.001, float("nan")])
def test_a_deadline_outside_the_period_is_refused(deadline):
    with pytest.raises(ValueError, match="step_deadline_s"):
        ControllerLoopSettings(period_s=0.002, step_deadline_s=deadline)
