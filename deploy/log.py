"""The controller's flight record in MCAP: every frame in and out, the estimate, the MPC solution and
the supervisor's mode, on JSON channels with JSON schemas (Foxglove opens them as they are).

:class:`FlightLog` takes records from the control loop at the cost of a queue put (the frame's
bytes, or small copies) and encodes and writes them on its own thread, while the loop sleeps.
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

import json
import queue
import threading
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


class FlightLog:
    """An MCAP file written on a background thread (see the module docstring).

    Args:
        path: the file to write (its folder is made).

    Attributes:
        dropped: records not written because the queue was full (the loop never waits for the log).
    """

    def __init__(self, path: str | Path, max_queue: int = 200_000) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, compression=CompressionType.NONE)
        self._writer.start(profile="", library="rfmpc.deploy")
        self._channels = {}
        for topic, properties in SCHEMAS.items():
            schema = {"type": "object", "title": topic.strip("/"), "properties": properties}
            schema_id = self._writer.register_schema(
                topic.strip("/"), "jsonschema", json.dumps(schema).encode()
            )
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)
        self._queue: queue.Queue = queue.Queue(max_queue)
        self._decoders = {MSG_CMD: FrameDecoder(MSG_CMD), MSG_STATE: FrameDecoder(MSG_STATE)}
        self.dropped = 0
        self._thread = threading.Thread(target=self._drain, name="flight-log", daemon=True)
        self._thread.start()

    def _put(self, item) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def command(self, t_ns: int, data: bytes) -> None:
        """A CMD frame sent at ``t_ns``."""
        self._put(("/cmd", t_ns, data))

    def state(self, t_ns: int, data: bytes, result) -> None:
        """A STATE datagram received at ``t_ns`` and the decoder's verdict on it."""
        if isinstance(result, Accept):
            self._put(("/state", t_ns, bytes(data)))
        else:
            self._put(("/state_reject", t_ns, {"reason": result.reason, "size": len(data)}))

    def estimate(self, t_ns: int, body) -> None:
        """The stack's body estimate (:class:`rfmpc.srb.BodyState`) after a step at ``t_ns``."""
        arrays = (body.p_com_world, body.v_com_world, body.R_world_from_body, body.omega_body)
        self._put(("/estimate", t_ns, tuple(np.array(a, dtype=float) for a in arrays)))

    def mpc(self, t_ns: int, forces_world: np.ndarray) -> None:
        """A new MPC solution's (4, 3) forces [N] at ``t_ns``."""
        self._put(("/mpc", t_ns, {"forces_world": _numbers(forces_world)}))

    def supervisor(self, t_ns: int, mode: str, faults: list[str]) -> None:
        """The supervisor's mode or faults changed at ``t_ns``."""
        self._put(("/supervisor", t_ns, {"mode": mode, "faults": faults}))

    def _message(self, topic: str, payload) -> dict | None:
        if topic == "/cmd":
            self._decoders[MSG_CMD].reset()  # each frame alone: the log keeps what was sent
            result = self._decoders[MSG_CMD].decode(payload)
            if not isinstance(result, Accept):
                return None
            f = result.frame
            return {"seq": f.header.seq, "mode": f.mode, "ack_state_seq": f.ack_state_seq,
                    **{k: _numbers(getattr(f, k)) for k in ("q", "dq", "kp", "kd", "tau_ff")}}  # fmt: skip
        if topic == "/state":
            self._decoders[MSG_STATE].reset()
            result = self._decoders[MSG_STATE].decode(payload)
            if not isinstance(result, Accept):
                return None
            f = result.frame
            return {"seq": f.header.seq, "robot_tick": f.robot_tick, "fault_bits": f.fault_bits,
                    **{k: _numbers(getattr(f, k)) for k in _STATE_ARRAYS},
                    "vbus": float(f.vbus), "ibus": float(f.ibus)}  # fmt: skip
        if topic == "/estimate":
            return dict(zip(SCHEMAS["/estimate"], (_numbers(a) for a in payload), strict=True))
        return payload

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            topic, t_ns, payload = item
            message = self._message(topic, payload)
            if message is not None:
                self._writer.add_message(self._channels[topic], t_ns, json.dumps(message).encode(), t_ns)

    def close(self) -> None:
        """Write what is queued, then the file's summary, and close it."""
        self._queue.put(None)
        self._thread.join()
        self._writer.finish()
        self._file.close()


def read_log(path: str | Path, topics: tuple[str, ...] | None = None) -> dict[str, list[tuple[int, dict]]]:
    """``{topic: [(t_ns, message), ...]}`` of an MCAP flight log, in log-time order."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, dict]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=topics):
            out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return out
