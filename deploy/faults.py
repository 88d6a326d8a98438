"""Scripted, seeded faults: on the link between controller and robot, and inside the robot.

A fault is written ``KIND[,KEY=VALUE...]`` (:func:`parse_fault`), e.g. ``drop,p=0.01``,
``drop,dir=cmd,at=3,for=0.05``, ``delay,ms=10,jitter_ms=5``, ``imu_freeze,at=2,for=0.05``. Every
fault acts over the window ``[at, at + for)`` of the injector's clock [s] (default: all the run).

Link faults (:class:`LinkFaultInjector`, on frames in flight; ``dir`` is ``cmd`` (controller to
robot), ``state`` (robot to controller) or ``both``, the default; ``p`` the probability per frame,
default 1):

==============  =====================================================================================
``drop``        the frame is lost
``delay``       delivered ``ms`` [ms] later, plus a uniform ``jitter_ms``
``duplicate``   delivered twice
``reorder``     held back and delivered after the next frame of its direction
``bitflip``     ``bits`` (default 1) random bits flipped
``nan``         float number ``index`` of the payload (0-59, wire order) set to NaN, CRC recomputed
``freeze``      float number ``index`` kept at its value in the window's first frame, CRC recomputed
``replay``      the frame ``lag`` (default 10) frames before it sent again after it
``foreign``     a copy from another session (``session``, default 0xBAD5E55) sent after it
``pause``       a paused peer: nothing in either direction goes through in the window; what was
                held arrives at its end, as a resumed process finds its socket's backlog
==============  =====================================================================================

Robot faults (:class:`RobotFaults`, on the reported state of :class:`deploy.sim_robot.SimRobot`):
``imu_freeze`` (the IMU repeats its sample at the window's start), ``encoder_jump`` (joint
``joint``, default 0, reads ``rad`` more, default 0.3), ``over_temperature`` (every motor reads
``c`` [deg C], default 95), ``low_battery`` (the battery reads ``v`` [V], default 19).
"""

from __future__ import annotations

import heapq
import math
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from deploy.protocol import HEADER, TRAILER

LINK_KINDS = (
    "drop",
    "delay",
    "duplicate",
    "reorder",
    "bitflip",
    "nan",
    "freeze",
    "replay",
    "foreign",
    "pause",
)
ROBOT_KINDS = ("imu_freeze", "encoder_jump", "over_temperature", "low_battery")
DIRECTIONS = ("cmd", "state", "both")
_KEYS = {
    "drop": {"p"}, "delay": {"p", "ms", "jitter_ms"}, "duplicate": {"p"}, "reorder": {"p"},
    "bitflip": {"p", "bits"}, "nan": {"p", "index"}, "freeze": {"index"}, "replay": {"p", "lag"},
    "foreign": {"p", "session"}, "pause": set(), "imu_freeze": set(), "encoder_jump": {"joint", "rad"},
    "over_temperature": {"c"}, "low_battery": {"v"},
}  # fmt: skip
_DEFAULTS = {"p": 1.0, "ms": 0.0, "jitter_ms": 0.0, "bits": 1, "index": 0, "lag": 10, "session": 0xBAD5E55,
             "joint": 0, "rad": 0.3, "c": 95.0, "v": 19.0}  # fmt: skip
_INTEGER_KEYS = {"bits", "index", "lag", "session", "joint"}
_FLOATS_OFFSET = HEADER.size + 8  # both payloads start with two u32 (or u32 + u8 + pad)


class FaultSpecError(ValueError):
    """A fault written wrongly: an unknown kind or key, a value out of its range."""


@dataclass(frozen=True)
class FaultSpec:
    """One fault (see the module docstring).

    Attributes:
        kind: one of :data:`LINK_KINDS` or :data:`ROBOT_KINDS`.
        at_s, for_s: the window [at_s, at_s + for_s) [s].
        direction: ``cmd``, ``state`` or ``both`` (link faults).
        params: the kind's parameters, defaults filled in.
    """

    kind: str
    at_s: float = 0.0
    for_s: float = math.inf
    direction: str = "both"
    params: dict = field(default_factory=dict)

    def active(self, t_s: float) -> bool:
        """Whether ``t_s`` is inside the window."""
        return self.at_s <= t_s < self.at_s + self.for_s

    def applies_to(self, direction: str) -> bool:
        """Whether the fault acts on frames going ``direction`` (``cmd`` or ``state``)."""
        return self.direction in ("both", direction)


def parse_fault(text: str) -> FaultSpec:
    """The :class:`FaultSpec` of ``KIND[,KEY=VALUE...]`` (keys ``at``, ``for``, ``dir`` and the kind's).

    Raises:
        FaultSpecError: an unknown kind or key, a malformed or out-of-range value.
    """
    if not isinstance(text, str) or not text.strip():
        raise FaultSpecError(f"a fault is KIND[,KEY=VALUE...], got {text!r}")
    kind, *items = (part.strip() for part in text.split(","))
    if kind not in _KEYS:
        raise FaultSpecError(f"unknown fault kind {kind!r}; known: {', '.join(LINK_KINDS + ROBOT_KINDS)}")
    at_s, for_s, direction, params = 0.0, math.inf, "both", {}
    allowed = _KEYS[kind] | {"at", "for"} | ({"dir"} if kind in LINK_KINDS else set())
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in allowed:
            raise FaultSpecError(f"{text!r}: {item!r} is not KEY=VALUE with KEY one of {sorted(allowed)}")
        if key == "dir":
            if value not in DIRECTIONS:
                raise FaultSpecError(f"{text!r}: dir must be one of {DIRECTIONS}, got {value!r}")
            direction = value
            continue
        try:
            number = int(value, 0) if key in _INTEGER_KEYS else float(value)
        except ValueError:
            raise FaultSpecError(f"{text!r}: {key} must be a number, got {value!r}") from None
        if not math.isfinite(number) or number < 0:
            raise FaultSpecError(f"{text!r}: {key} must be a finite number >= 0, got {value!r}")
        if key == "at":
            at_s = float(number)
        elif key == "for":
            for_s = float(number)
        else:
            params[key] = number
    params = {key: params.get(key, _DEFAULTS[key]) for key in _KEYS[kind]}
    _check_params(text, kind, params)
    return FaultSpec(kind, at_s, for_s, direction, params)


def _check_params(text: str, kind: str, params: dict) -> None:
    if "p" in params and not params["p"] <= 1.0:
        raise FaultSpecError(f"{text!r}: p must be in [0, 1]")
    if kind in ("nan", "freeze") and not params["index"] < 60:
        raise FaultSpecError(f"{text!r}: index must be in [0, 59]")
    if kind == "bitflip" and not 1 <= params["bits"] <= 64:
        raise FaultSpecError(f"{text!r}: bits must be in [1, 64]")
    if kind == "replay" and params["lag"] < 1:
        raise FaultSpecError(f"{text!r}: lag must be >= 1")
    if kind == "foreign" and not params["session"] < 1 << 32:
        raise FaultSpecError(f"{text!r}: session must be a u32")
    if kind == "encoder_jump" and not params["joint"] < 12:
        raise FaultSpecError(f"{text!r}: joint must be in [0, 11]")


def _resealed(data: bytearray) -> bytes:
    """``data`` with its CRC trailer recomputed."""
    end = len(data) - TRAILER.size
    TRAILER.pack_into(data, end, zlib.crc32(bytes(data[:end])))
    return bytes(data)


class LinkFaultInjector:
    """The link faults of a script, applied to frames in flight (see the module docstring).

    :meth:`send` takes a frame going ``cmd`` or ``state`` at ``t_s`` and queues what is to be
    delivered, when; :meth:`due` hands over what is due by ``t_s``, in order. Seeded: the same
    script, seed and frames give the same deliveries.

    Args:
        faults: the script (robot faults in it are ignored here).
        seed: the random draws (probabilities, bits, jitter).

    Attributes:
        counters: frames passed on, and each fault's events (``drop``, ``delay``, ...), per direction
            (e.g. ``drop:cmd``).
    """

    def __init__(self, faults: tuple[FaultSpec, ...] | list[FaultSpec], seed: int = 0) -> None:
        self.faults = tuple(f for f in faults if f.kind in LINK_KINDS)
        self._rng = np.random.default_rng(seed)
        self._queue: list[tuple[float, int, str, bytes]] = []
        self._order = 0
        self._held: dict[str, bytes | None] = {"cmd": None, "state": None}
        self._history: dict[str, list[bytes]] = {"cmd": [], "state": []}
        self._frozen: dict[int, bytes] = {}
        self.counters: Counter[str] = Counter()

    def _deliver(self, t_s: float, direction: str, data: bytes) -> None:
        heapq.heappush(self._queue, (t_s, self._order, direction, data))
        self._order += 1

    def _fires(self, fault: FaultSpec) -> bool:
        p = fault.params.get("p", 1.0)
        return p >= 1.0 or self._rng.random() < p

    def send(self, direction: str, data: bytes, t_s: float) -> None:
        """A frame sent ``direction`` (``cmd`` or ``state``) at ``t_s`` [s]."""
        history = self._history[direction]
        history.append(bytes(data))
        del history[:-64]
        release, frame, extra = t_s, bytearray(data), []
        for i, fault in enumerate(self.faults):
            if not (fault.applies_to(direction) and fault.active(t_s)):
                continue
            kind, p = fault.kind, fault.params
            if kind == "pause":
                release = max(release, fault.at_s + fault.for_s)
                self.counters[f"pause:{direction}"] += 1
                continue
            if kind == "freeze":
                frame = self._frozen_field(i, p["index"], frame)
                self.counters[f"freeze:{direction}"] += 1
                continue
            if not self._fires(fault):
                continue
            self.counters[f"{kind}:{direction}"] += 1
            if kind == "drop":
                return
            if kind == "delay":
                release += 1e-3 * (p["ms"] + p["jitter_ms"] * self._rng.random())
            elif kind == "duplicate":
                extra.append(None)
            elif kind == "bitflip":
                for bit in self._rng.choice(8 * len(frame), size=p["bits"], replace=False):
                    frame[bit // 8] ^= 1 << (bit % 8)
            elif kind == "nan" and len(frame) >= _FLOATS_OFFSET + 240 + TRAILER.size:
                struct.pack_into("<f", frame, _FLOATS_OFFSET + 4 * p["index"], math.nan)
                frame = bytearray(_resealed(frame))
            elif kind == "replay" and len(history) > p["lag"]:
                extra.append(history[-1 - p["lag"]])
            elif kind == "foreign" and len(frame) >= HEADER.size + TRAILER.size:
                copy = bytearray(data)
                struct.pack_into("<I", copy, 8, p["session"])
                extra.append(_resealed(copy))
            elif kind == "reorder":
                if self._held[direction] is None:
                    self._held[direction] = bytes(frame)
                    return
        self.counters[f"passed:{direction}"] += 1
        self._deliver(release, direction, bytes(frame))
        held, self._held[direction] = self._held[direction], None
        if held is not None:
            self._deliver(release, direction, held)
        for item in extra:
            self._deliver(release, direction, bytes(frame) if item is None else item)

    def _frozen_field(self, fault_index: int, float_index: int, frame: bytearray) -> bytearray:
        """``frame`` with float ``float_index`` as in the fault's first frame, CRC recomputed."""
        offset = _FLOATS_OFFSET + 4 * float_index
        if len(frame) < offset + 4 + TRAILER.size:
            return frame
        kept = self._frozen.setdefault(fault_index, bytes(frame[offset : offset + 4]))
        frame[offset : offset + 4] = kept
        return bytearray(_resealed(frame))

    def pending(self) -> bool:
        """Whether frames wait for delivery."""
        return bool(self._queue)

    def due(self, t_s: float) -> list[tuple[str, bytes]]:
        """The (direction, frame) deliveries due by ``t_s``, in the order they fall due."""
        out = []
        while self._queue and self._queue[0][0] <= t_s:
            _, _, direction, data = heapq.heappop(self._queue)
            out.append((direction, data))
        return out


class RobotFaults:
    """The robot faults of a script, applied to what a simulated robot reports (see the module
    docstring). :meth:`apply` takes the clean readings at ``t_s`` and returns the faulty ones."""

    def __init__(self, faults: tuple[FaultSpec, ...] | list[FaultSpec]) -> None:
        self.faults = tuple(f for f in faults if f.kind in ROBOT_KINDS)
        self._imu: dict[int, tuple] = {}

    def apply(self, t_s: float, q, temp, imu: tuple, vbus: float) -> tuple:
        """``(q, temp, imu, vbus)`` as reported at ``t_s``; ``imu`` is (quat, gyro, acc)."""
        for i, fault in enumerate(self.faults):
            if not fault.active(t_s):
                continue
            p = fault.params
            if fault.kind == "imu_freeze":
                imu = self._imu.setdefault(i, imu)
            elif fault.kind == "encoder_jump":
                q = q.copy()
                q[p["joint"]] += p["rad"]
            elif fault.kind == "over_temperature":
                temp = np.full_like(temp, p["c"])
            else:
                vbus = float(p["v"])
        return q, temp, imu, vbus
