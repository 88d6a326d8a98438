"""The controller's flight record in MCAP: every frame in and out, the estimate, the MPC solution and
the supervisor's mode, on JSON channels with JSON schemas (Foxglove opens them as they are).

:class:`FlightLog` takes records from the control loop at the cost of one non-blocking pipe write
(the frame's bytes, or a few packed floats); a child process encodes and writes them, so that
neither the encoding nor the file's writes hold the loop's interpreter.
:func:`read_log` reads a log back as ``{topic: [(t_ns, message dict), ...]}``.

Topics (``t_ns``: the controller's monotonic clock [ns], each message's log time):

=================  ================================================================================
``/cmd``           each CMD frame sent: ``seq``, ``mode``, ``ack_state_seq``, per joint ``q``, ``dq``,
                   ``kp``, ``kd``, ``tau_ff`` (FL, FR, HL, HR x abad, hip, knee)
``/state``         each STATE frame accepted: ``seq``, ``robot_tick``, ``fault_bits``, ``q``, ``dq``,
                   ``tau_est``, ``temp``, ``quat_wxyz``, ``gyro``, ``acc``, ``vbus``, ``ibus``
``/state_reject``  each STATE datagram refused: ``reason``, ``size``
``/estimate``      each stack step's body estimate in {S}: ``p_com_world``, ``v_com_world``,
                   ``R_world_from_body`` (row-major), ``omega_body``
``/mpc``           each new MPC solution: ``forces_world`` (4 x 3 [N], FL, FR, HL, HR)
``/supervisor``    each change: ``mode``, ``faults`` (names)
=================  ================================================================================
"""

from __future__ import annotations

import fcntl
import json
import multiprocessing
import os
import struct
from pathlib import Path

import numpy as np

from deploy.protocol import MSG_CMD, MSG_STATE, Accept, FrameDecoder

_NUMBERS = {"type": "array", "items": {"type": "number"}}
_INTEGER = {"type": "integer"}
_STATE_ARRAYS = ("q", "dq", "tau_est", "temp", "quat_wxyz", "gyro", "acc")
SCHEMAS = {
    "/cmd": {"seq": {"type": "integer"}, "mode": {"type": "integer"}, "ack_state_seq": {"type": "integer"},
             **{k: _NUMBERS for k in ("q", "dq", "kp", "kd", "tau_ff")}},
    "/state": {"seq": _INTEGER, "robot_tick": _INTEGER, "fault_bits": _INTEGER,
               **dict.fromkeys(_STATE_ARRAYS, _NUMBERS),
               "vbus": {"type": "number"}, "ibus": {"type": "number"}},
    "/state_reject": {"reason": {"type": "string"}, "size": {"type": "integer"}},
    "/estimate": {k: _NUMBERS for k in ("p_com_world", "v_com_world", "R_world_from_body", "omega_body")},
    "/mpc": {"forces_world": _NUMBERS},
    "/supervisor": {"mode": {"type": "string"}, "faults": {"type": "array", "items": {"type": "string"}}},
}  # fmt: skip


def _numbers(array) -> list[float]:
    return np.round(np.asarray(array, dtype=float).ravel(), 6).tolist()


_RECORD = struct.Struct("<HBQ")  # payload bytes, topic index, t_ns
_TOPICS = tuple(SCHEMAS)
_MAX_PAYLOAD = 2048  # below PIPE_BUF with the record header: a pipe write is whole or refused


class FlightLog:
    """An MCAP file written by a child process (see the module docstring).

    The loop's side costs one non-blocking write to a pipe per record (the frame's bytes, or a few
    packed floats); the child encodes and writes. A record the pipe cannot take now (the child is
    behind) is dropped and counted, so the loop never waits for the log.

    Args:
        path: the file to write (its folder is made).
        lossless: wait for the child instead of dropping a record (for lockstep runs, which have
            no deadline to keep and must log every frame).

    Attributes:
        dropped: records not written because the pipe was full.
    """

    def __init__(self, path: str | Path, lossless: bool = False) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        context = multiprocessing.get_context("spawn")
        reader, writer = context.Pipe(duplex=False)
        self._process = context.Process(target=_write_log, args=(reader, str(self.path)), name="flight-log")
        self._process.start()
        reader.close()
        self._pipe = writer
        self._fd = writer.fileno()
        os.set_blocking(self._fd, lossless)
        try:  # room for about a second of records while the child is busy (Linux: F_SETPIPE_SZ)
            fcntl.fcntl(self._fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), 1 << 20)
        except OSError:
            pass
        self.dropped = 0

    def _put(self, topic: str, t_ns: int, payload: bytes) -> None:
        if len(payload) > _MAX_PAYLOAD:
            self.dropped += 1
            return
        try:
            os.write(self._fd, _RECORD.pack(len(payload), _TOPICS.index(topic), t_ns) + payload)
        except (BlockingIOError, BrokenPipeError):
            self.dropped += 1

    def command(self, t_ns: int, data: bytes) -> None:
        """A CMD frame sent at ``t_ns``."""
        self._put("/cmd", t_ns, bytes(data))

    def state(self, t_ns: int, data: bytes, result) -> None:
        """A STATE datagram received at ``t_ns`` and the decoder's verdict on it."""
        if isinstance(result, Accept):
            self._put("/state", t_ns, bytes(data))
        else:
            self._put(
                "/state_reject", t_ns, json.dumps({"reason": result.reason, "size": len(data)}).encode()
            )

    def estimate(self, t_ns: int, body) -> None:
        """The stack's body estimate (:class:`rfmpc.srb.BodyState`) after a step at ``t_ns``."""
        arrays = (body.p_com_world, body.v_com_world, body.R_world_from_body, body.omega_body)
        self._put("/estimate", t_ns, np.concatenate([np.ravel(a) for a in arrays]).astype("<f8").tobytes())

    def mpc(self, t_ns: int, forces_world: np.ndarray) -> None:
        """A new MPC solution's (4, 3) forces [N] at ``t_ns``."""
        self._put("/mpc", t_ns, np.asarray(forces_world, dtype="<f8").tobytes())

    def supervisor(self, t_ns: int, mode: str, faults: list[str]) -> None:
        """The supervisor's mode or faults changed at ``t_ns``."""
        self._put("/supervisor", t_ns, json.dumps({"mode": mode, "faults": faults}).encode())

    def close(self) -> None:
        """Let the child write what is in the pipe and the file's summary; wait for it."""
        self._pipe.close()
        self._process.join(timeout=60)


def _message(topic: str, payload: bytes, decoders: dict) -> dict | None:
    """The JSON message of a record (None for a frame that no longer decodes)."""
    if topic in ("/cmd", "/state"):
        decoder = decoders[MSG_CMD if topic == "/cmd" else MSG_STATE]
        decoder.reset()  # each frame alone: the log keeps what was sent or accepted
        result = decoder.decode(payload)
        if not isinstance(result, Accept):
            return None
        f = result.frame
        if topic == "/cmd":
            return {"seq": f.header.seq, "mode": f.mode, "ack_state_seq": f.ack_state_seq,
                    **{k: _numbers(getattr(f, k)) for k in ("q", "dq", "kp", "kd", "tau_ff")}}  # fmt: skip
        return {"seq": f.header.seq, "robot_tick": f.robot_tick, "fault_bits": f.fault_bits,
                **{k: _numbers(getattr(f, k)) for k in _STATE_ARRAYS}, "vbus": float(f.vbus),
                "ibus": float(f.ibus)}  # fmt: skip
    if topic == "/estimate":
        values = np.frombuffer(payload, dtype="<f8")
        parts = (values[:3], values[3:6], values[6:15], values[15:18])
        return dict(zip(SCHEMAS["/estimate"], (_numbers(a) for a in parts), strict=True))
    if topic == "/mpc":
        return {"forces_world": _numbers(np.frombuffer(payload, dtype="<f8"))}
    return json.loads(payload)


def _write_log(reader, path: str) -> None:
    """The child process: records from ``reader`` (until the parent closes it) into the MCAP file,
    in the idle scheduling class (Linux's SCHED_IDLE; elsewhere at nice 19), so that it takes the
    CPU only from what the loop and its robot leave."""
    from mcap.writer import CompressionType, Writer

    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        try:
            os.nice(19)
        except OSError:
            pass
    with open(path, "wb") as file:
        writer = Writer(file, compression=CompressionType.NONE)
        writer.start(profile="", library="rfmpc.deploy")
        channels = {}
        for topic, properties in SCHEMAS.items():
            schema = {"type": "object", "title": topic.strip("/"), "properties": properties}
            schema_id = writer.register_schema(topic.strip("/"), "jsonschema", json.dumps(schema).encode())
            channels[topic] = writer.register_channel(topic, "json", schema_id)
        decoders = {MSG_CMD: FrameDecoder(MSG_CMD), MSG_STATE: FrameDecoder(MSG_STATE)}
        buffer, fd = b"", reader.fileno()
        while chunk := os.read(fd, 1 << 16):
            buffer += chunk
            offset = 0
            while len(buffer) - offset >= _RECORD.size:
                size, index, t_ns = _RECORD.unpack_from(buffer, offset)
                end = offset + _RECORD.size + size
                if end > len(buffer):
                    break
                topic = _TOPICS[index]
                message = _message(topic, buffer[offset + _RECORD.size : end], decoders)
                if message is not None:
                    writer.add_message(channels[topic], t_ns, json.dumps(message).encode(), t_ns)
                offset = end
            buffer = buffer[offset:]
        writer.finish()


def read_log(path: str | Path, topics: tuple[str, ...] | None = None) -> dict[str, list[tuple[int, dict]]]:
    """``{topic: [(t_ns, message), ...]}`` of an MCAP flight log, in log-time order."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, dict]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=topics):
            out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return out
