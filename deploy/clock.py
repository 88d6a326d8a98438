"""Periodic loops on the monotonic clock: absolute deadlines, the process's real-time settings, and
the statistics of period error and compute time.

:class:`PeriodicTimer` sleeps to absolute deadlines ``t0 + k T`` (never accumulating the sleep's
overshoot, never busy-waiting); a tick whose deadline already passed runs at once, and one more
than a whole period late skips the deadlines it missed, so that a stall is not followed by a
burst. :func:`apply_realtime` asks the operating system for what a real-time loop wants
(SCHED_FIFO, CPU affinity, locked memory, a frozen garbage collector) and says what it got.
:func:`summary` gives the p50, p99, p99.9 and max of a record.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time

import numpy as np

MCL_CURRENT, MCL_FUTURE = 1, 2


class PeriodicTimer:
    """Absolute deadlines every ``period_s`` [s] from ``start_ns``, or from the first :meth:`wait`'s
    call.

    Args:
        period_s: the period [s].
        catch_up: run late ticks back to back instead of skipping their deadlines (a simulator
            that keeps simulated time with the wall clock).
        start_ns: the grid's origin (``time.monotonic_ns``; the first deadline is a period after
            it); None: the first wait's call.

    Attributes:
        period_ns: the period [ns].
        skipped: deadlines skipped because a tick ran more than a period late.
        late: ticks that woke more than a period late.
    """

    def __init__(self, period_s: float, catch_up: bool = False, start_ns: int | None = None) -> None:
        if not (isinstance(period_s, int | float) and 1e-5 <= period_s <= 10.0):
            raise ValueError(f"period_s must be in [1e-5, 10] s, got {period_s!r}")
        self.period_ns = round(period_s * 1e9)
        self.catch_up = catch_up
        self._deadline: int | None = start_ns
        self.skipped = self.late = 0

    @property
    def deadline_ns(self) -> int | None:
        """The latest deadline waited for (``time.monotonic_ns``); None before the first wait."""
        return self._deadline

    def wait(self) -> int:
        """Sleep to the next deadline; returns how late it woke [ns] (the period error)."""
        now = time.monotonic_ns()
        if self._deadline is None:
            self._deadline = now
        self._deadline += self.period_ns
        if now - self._deadline > self.period_ns:
            self.late += 1
        if not self.catch_up and now - self._deadline > self.period_ns:  # a stall: start again from now
            missed = (now - self._deadline) // self.period_ns
            self.skipped += missed
            self._deadline += missed * self.period_ns
        remaining = self._deadline - time.monotonic_ns()
        if remaining > 0:
            time.sleep(remaining * 1e-9)
        return time.monotonic_ns() - self._deadline


def apply_realtime(fifo_priority: int | None = None, cpu: int | None = None, lock_memory: bool = False,
                   freeze_gc: bool = False) -> dict[str, str]:  # fmt: skip
    """Ask for a real-time loop's settings; returns, per setting asked for, ``"ok"`` or why not.

    Args:
        fifo_priority: SCHED_FIFO at this priority (1-99; needs CAP_SYS_NICE).
        cpu: pin the process to this CPU.
        lock_memory: mlockall(MCL_CURRENT | MCL_FUTURE) (needs a large enough RLIMIT_MEMLOCK).
        freeze_gc: collect, then ``gc.freeze()``: what exists now is never scanned again.
    """
    report = {}
    if fifo_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            report["sched_fifo"] = "ok"
        except (OSError, AttributeError, ValueError) as error:
            report["sched_fifo"] = f"refused ({error})"
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            report["affinity"] = "ok"
        except (OSError, AttributeError, ValueError) as error:
            report["affinity"] = f"refused ({error})"
    if lock_memory:
        libc_name = ctypes.util.find_library("c")
        libc = ctypes.CDLL(libc_name, use_errno=True) if libc_name else None
        if libc is not None and libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            report["mlockall"] = "ok"
        else:
            report["mlockall"] = f"refused ({os.strerror(ctypes.get_errno()) if libc else 'no libc'})"
    if freeze_gc:
        gc.collect()
        gc.freeze()
        report["gc_freeze"] = "ok"
    return report


def summary(values_ns, period_ns: int | None = None) -> dict[str, float]:
    """p50, p99, p99.9 and max of ``values_ns`` in microseconds; with ``period_ns``, also the
    deadline misses: values above 0.3 of the period (a period error that makes the period > 1.3 T)
    and the longest run of consecutive misses."""
    x = np.asarray(values_ns, dtype=float)
    if x.size == 0:
        return {"n": 0}
    out = {"n": int(x.size)}
    for name, q in (("p50_us", 50), ("p99_us", 99), ("p99.9_us", 99.9)):
        out[name] = float(np.percentile(x, q) * 1e-3)
    out["max_us"] = float(x.max() * 1e-3)
    if period_ns is not None:
        miss = x > 0.3 * period_ns
        out["misses"] = int(miss.sum())
        run = longest = 0
        for m in miss.tolist():
            run = run + 1 if m else 0
            longest = max(longest, run)
        out["longest_miss_run"] = longest
    return out
