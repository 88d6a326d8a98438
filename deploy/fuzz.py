"""Randomised checks of the wire protocol's decoder and encoder at volume, with a table.

::

    python -m deploy.fuzz [--cases 100000] [--seed 0] [--json]

Each target runs ``--cases`` cases drawn by a seeded numpy generator and counts the outcomes and
every violation of its property (the run fails, exit status 1, if there is one):

* ``random bytes``: any length 0-600; never raises, never accepted.
* ``bit flips``: a valid CMD or STATE frame with 1-3 bits flipped; never accepted.
* ``edited CMD`` / ``edited STATE``: a valid frame with up to four floats replaced by any float32
  bit pattern or a special value (NaN, +-inf, -0, denormals, float32's largest), the mode byte by
  any byte, and the CRC recomputed; accepted exactly when every field is finite and in range, and
  then decoded to the very values sent.
* ``encoder``: a CMD whose floats include any float64 (NaN, +-inf, beyond float32, denormals); it
  is refused (:class:`deploy.protocol.ProtocolError`) exactly when a value is not finite or beyond
  float32, and otherwise decodes to its float32 rounding.

The table gives per target the cases, accepted, rejected (with the reasons' counts), violations,
and the median and 99th-percentile time of one decode (or encode) call.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import time
import zlib
from collections import Counter

import numpy as np

from deploy.protocol import (
    FLOAT32_MAX,
    MODES,
    MSG_CMD,
    MSG_STATE,
    Accept,
    CommandFrame,
    FieldLimits,
    FrameDecoder,
    Header,
    ProtocolError,
    StateFrame,
    encode_command,
    encode_state,
)

SESSION = 0x5EED
SPECIALS = np.array(
    [np.nan, np.inf, -np.inf, -0.0, 1e-45, -1e-45, 1.2e-38, FLOAT32_MAX, -FLOAT32_MAX, 3.5e38], dtype=float
)


def _command(rng: np.random.Generator, seq: int) -> CommandFrame:
    return CommandFrame(
        Header(SESSION, seq), int(rng.integers(0, 3)), rng.uniform(-1, 1, 12), rng.uniform(-5, 5, 12),
        rng.uniform(0, 50, 12), rng.uniform(0, 2, 12), rng.uniform(-5, 5, 12),
    )  # fmt: skip


def _state(rng: np.random.Generator, seq: int) -> StateFrame:
    quat = rng.normal(size=4)
    return StateFrame(
        Header(SESSION, seq), rng.uniform(-1, 1, 12), rng.uniform(-5, 5, 12), rng.uniform(-5, 5, 12),
        rng.uniform(20, 60, 12), quat / np.linalg.norm(quat), rng.uniform(-2, 2, 3), rng.uniform(-20, 20, 3),
        float(rng.uniform(20, 26)), float(rng.uniform(0, 10)),
    )  # fmt: skip


def _float32_edit(rng: np.random.Generator) -> float:
    if rng.random() < 0.5:
        return float(rng.choice(SPECIALS))
    return float(np.frombuffer(rng.bytes(4), dtype="<f4")[0])


def reseal(body: bytearray) -> bytes:
    """``body``, a whole frame, with its CRC-32 trailer recomputed over what precedes it."""
    struct.pack_into("<I", body, len(body) - 4, zlib.crc32(bytes(body[:-4])))
    return bytes(body)


def in_range(kind: int, values: np.ndarray, mode: int, lim: FieldLimits) -> bool:
    """Whether a ``kind`` frame's 60 payload floats (as on the wire, in order) and mode byte (CMD)
    are all finite and within ``lim``: what the decoder must accept."""
    if not np.isfinite(values).all():
        return False
    if kind == MSG_CMD:
        j = values.reshape(12, 5)
        return bool(
            mode in MODES and (np.abs(j[:, 0]) <= lim.q_rad).all() and (np.abs(j[:, 1]) <= lim.dq_radps).all()
            and ((j[:, 2] >= 0) & (j[:, 2] <= lim.kp)).all() and ((j[:, 3] >= 0) & (j[:, 3] <= lim.kd)).all()
            and (np.abs(j[:, 4]) <= lim.tau_nm).all()
        )  # fmt: skip
    j = values[:48].reshape(12, 4)
    bounds = [(lim.q_rad, j[:, 0]), (lim.dq_radps, j[:, 1]), (lim.tau_nm, j[:, 2]), (lim.temp_c, j[:, 3]),
              (lim.quat, values[48:52]), (lim.gyro_radps, values[52:55]), (lim.acc_mps2, values[55:58]),
              (lim.ibus_a, values[59:60])]  # fmt: skip
    return all((np.abs(v) <= b).all() for b, v in bounds) and 0.0 <= values[58] <= lim.vbus_v


def decoded_floats(frame) -> np.ndarray:
    """(60,) a decoded frame's payload floats in wire order."""
    if isinstance(frame, CommandFrame):
        return np.stack([frame.q, frame.dq, frame.kp, frame.kd, frame.tau_ff], axis=1).ravel()
    joints = np.stack([frame.q, frame.dq, frame.tau_est, frame.temp], axis=1).ravel()
    return np.concatenate([joints, frame.quat_wxyz, frame.gyro, frame.acc, [frame.vbus, frame.ibus]])


class _Tally:
    def __init__(self) -> None:
        self.outcomes: Counter[str] = Counter()
        self.violations = 0
        self.times_ns: list[int] = []

    def row(self, name: str, cases: int) -> dict:
        t = np.array(self.times_ns, dtype=float) / 1e3
        rejected = {k: v for k, v in sorted(self.outcomes.items()) if k != "accepted"}
        return {
            "target": name, "cases": cases, "accepted": self.outcomes["accepted"],
            "rejected": sum(rejected.values()), "reasons": rejected, "violations": self.violations,
            "p50_us": float(np.percentile(t, 50)), "p99_us": float(np.percentile(t, 99)),
        }  # fmt: skip


def _timed(tally: _Tally, decoder: FrameDecoder, data) -> Accept | None:
    start = time.perf_counter_ns()
    try:
        result = decoder.decode(data)
    except Exception:  # a raise is the violation counted here
        tally.violations += 1
        return None
    tally.times_ns.append(time.perf_counter_ns() - start)
    tally.outcomes["accepted" if isinstance(result, Accept) else result.reason] += 1
    return result if isinstance(result, Accept) else None


def fuzz_random_bytes(rng: np.random.Generator, cases: int) -> _Tally:
    tally = _Tally()
    decoders = {MSG_CMD: FrameDecoder(MSG_CMD), MSG_STATE: FrameDecoder(MSG_STATE)}
    for k in range(cases):
        data = rng.bytes(int(rng.integers(0, 601)))
        tally.violations += _timed(tally, decoders[MSG_CMD if k % 2 else MSG_STATE], data) is not None
    return tally


def fuzz_bit_flips(rng: np.random.Generator, cases: int) -> _Tally:
    tally = _Tally()
    for k in range(cases):
        kind = MSG_CMD if k % 2 else MSG_STATE
        frame = bytearray(
            encode_command(_command(rng, 1)) if kind == MSG_CMD else encode_state(_state(rng, 1))
        )
        for bit in rng.choice(8 * len(frame), size=int(rng.integers(1, 4)), replace=False):
            frame[bit // 8] ^= 1 << (bit % 8)
        tally.violations += _timed(tally, FrameDecoder(kind, session=SESSION), bytes(frame)) is not None
    return tally


def fuzz_edited(rng: np.random.Generator, cases: int, kind: int) -> _Tally:
    tally, limits = _Tally(), FieldLimits()
    for _ in range(cases):
        body = bytearray(
            encode_command(_command(rng, 1)) if kind == MSG_CMD else encode_state(_state(rng, 1))
        )
        values = np.array(struct.unpack_from("<60f", body, 32), dtype=float)
        for index in rng.integers(0, 60, size=int(rng.integers(0, 5))):
            values[index] = _float32_edit(rng)
        with np.errstate(over="ignore"):  # 3.5e38 becomes inf in float32, as on the wire
            struct.pack_into("<60f", body, 32, *values.astype(np.float32))
        values = np.array(struct.unpack_from("<60f", body, 32), dtype=float)  # as the wire holds them
        mode = body[28]
        if kind == MSG_CMD and rng.random() < 0.1:
            mode = body[28] = int(rng.integers(0, 256))
        accepted = _timed(tally, FrameDecoder(kind, session=SESSION), reseal(body))
        expected = in_range(kind, values, mode, limits)
        if (accepted is not None) != expected:
            tally.violations += 1
        elif accepted is not None and not np.array_equal(decoded_floats(accepted.frame), values):
            tally.violations += 1
    return tally


def fuzz_encoder(rng: np.random.Generator, cases: int) -> _Tally:
    tally = _Tally()
    decoder = FrameDecoder(MSG_CMD, limits=FieldLimits(*([FLOAT32_MAX] * 5)))
    for k in range(cases):
        frame = _command(rng, k + 1)
        joints = np.stack([frame.q, frame.dq, frame.kp, frame.kd, frame.tau_ff])
        for index in rng.integers(0, 60, size=int(rng.integers(0, 5))):
            special = rng.random() < 0.5
            with np.errstate(over="ignore"):
                wide = rng.normal() * np.power(10.0, rng.uniform(-320, 320))
            joints.flat[index] = rng.choice(SPECIALS) if special else wide
        joints[2:4] = np.abs(joints[2:4])
        frame = CommandFrame(frame.header, frame.mode, *joints)
        encodable = bool(np.isfinite(joints).all() and (np.abs(joints) <= FLOAT32_MAX).all())
        start = time.perf_counter_ns()
        try:
            data = encode_command(frame)
        except ProtocolError:
            tally.outcomes["refused"] += 1
            tally.violations += encodable
            continue
        except Exception:  # anything but a ProtocolError is a violation
            tally.violations += 1
            continue
        tally.times_ns.append(time.perf_counter_ns() - start)
        tally.outcomes["accepted"] += 1
        result = decoder.decode(data)
        round_trip = isinstance(result, Accept) and np.array_equal(
            decoded_floats(result.frame), joints.T.ravel().astype(np.float32).astype(float)
        )
        tally.violations += (not encodable) or not round_trip
    return tally


def run(cases: int, seed: int) -> list[dict]:
    """Every target's row (see the module docstring)."""
    rng = np.random.default_rng(seed)
    targets = [
        ("random bytes", lambda: fuzz_random_bytes(rng, cases)),
        ("bit flips", lambda: fuzz_bit_flips(rng, cases)),
        ("edited CMD", lambda: fuzz_edited(rng, cases, MSG_CMD)),
        ("edited STATE", lambda: fuzz_edited(rng, cases, MSG_STATE)),
        ("encoder", lambda: fuzz_encoder(rng, cases)),
    ]
    return [tally().row(name, cases) for name, tally in targets]


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m deploy.fuzz``; exit status 1 if any property was violated."""
    parser = argparse.ArgumentParser(prog="python -m deploy.fuzz", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=100_000, help="cases per target (default 100000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args(argv)
    if args.cases < 1:
        parser.error(f"--cases must be >= 1, got {args.cases}")
    rows = run(args.cases, args.seed)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(f"{'target':14s} {'cases':>8s} {'accepted':>9s} {'rejected':>9s} {'violations':>10s} "
              f"{'p50':>7s} {'p99':>7s}  reasons")  # fmt: skip
        for r in rows:
            reasons = ", ".join(f"{k} {v}" for k, v in r["reasons"].items())
            counts = f"{r['cases']:8d} {r['accepted']:9d} {r['rejected']:9d} {r['violations']:10d}"
            print(f"{r['target']:14s} {counts} {r['p50_us']:6.1f}us {r['p99_us']:6.1f}us  {reasons}")
    return 1 if any(r["violations"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
