"""The wire protocol between the controller and the robot: fixed-layout UDP frames.

Every frame is little-endian, its floats float32, and ends in a CRC-32 (``zlib.crc32`` over every
byte before it)::

    header  (24 B)  magic u32 = 0x52464D50 | version u16 = 1 | msg_type u8 (1 CMD, 2 STATE) |
                    flags u8 | session u32 | seq u32 | t_send_ns u64
    CMD     (248 B) ack_state_seq u32 | mode u8 (0 OFF, 1 DAMP, 2 ACTIVE) | pad[3] |
                    12 x {q, dq, kp, kd, tau_ff}
    STATE   (252 B) ack_cmd_seq u32 | fault_bits u32 | 12 x {q, dq, tau_est, temp} |
                    imu {quat w x y z, gyro xyz, acc xyz} | vbus | ibus | robot_tick u32
    trailer (4 B)   crc32 u32

A CMD frame is 276 bytes, a STATE frame 280. Joints are in the order FL, FR, HL, HR, each (abad,
hip, knee), with the URDF's signs; units: rad, rad/s, N m/rad, N m s/rad, N m, deg C; the IMU's
gyro [rad/s] and specific force ``acc`` [m/s^2] in the body frame {B}; vbus [V], ibus [A].
``t_send_ns`` is the sender's monotonic clock; ``seq`` counts each sender's frames (it wraps at
2^32); ``ack_*_seq`` echoes the last sequence number received from the peer.

Modes: OFF commands zero torque; DAMP commands kp = 0, tau_ff = 0 and kd = kd_safe (the robot's
safe state); ACTIVE applies tau = kp (q_des - q) + kd (dq_des - dq) + tau_ff.

:class:`FrameDecoder` checks a received frame in this order: length, magic, version, message type,
CRC, session, sequence (newer than the last accepted, by serial-number arithmetic across the wrap),
finite and in range (:class:`FieldLimits`). It returns :class:`Accept` or :class:`Reject` with the
first failed check's reason, counts each, and never raises. :func:`encode_command` and
:func:`encode_state` refuse (:class:`ProtocolError`) what would not decode: a non-finite value, one
beyond float32, an integer out of its field.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np

MAGIC = 0x52464D50
VERSION = 1
MSG_CMD, MSG_STATE = 1, 2
MODE_OFF, MODE_DAMP, MODE_ACTIVE = 0, 1, 2
MODES = (MODE_OFF, MODE_DAMP, MODE_ACTIVE)
N_JOINTS = 12

HEADER = struct.Struct("<IHBBIIQ")
CMD_PAYLOAD = struct.Struct("<IB3x60f")
STATE_PAYLOAD = struct.Struct("<II48f10f2fI")
TRAILER = struct.Struct("<I")
CMD_PAYLOAD_INTS = struct.Struct("<IB")
STATE_PAYLOAD_INTS = struct.Struct("<II")
TICK = struct.Struct("<I")
CMD_SIZE = HEADER.size + CMD_PAYLOAD.size + TRAILER.size
STATE_SIZE = HEADER.size + STATE_PAYLOAD.size + TRAILER.size
FRAME_SIZES = {MSG_CMD: CMD_SIZE, MSG_STATE: STATE_SIZE}

FLOAT32_MAX = float(np.finfo(np.float32).max)
U32 = 1 << 32
HALF_U32 = 1 << 31

_CMD_JOINT_FIELDS = ("q", "dq", "kp", "kd", "tau_ff")
_STATE_JOINT_FIELDS = ("q", "dq", "tau_est", "temp")
_STATE_OTHER_FIELDS = ("quat_wxyz", "gyro", "acc", "vbus", "ibus")

REASONS = (
    "length", "magic", "version", "msg_type", "crc", "session", "duplicate", "stale", "not_finite",
    "out_of_range",
)  # fmt: skip
"""Why :meth:`FrameDecoder.decode` rejects a frame, in the order it checks."""


class ProtocolError(ValueError):
    """A frame that cannot be encoded (a non-finite value, one beyond float32, an integer field out
    of range, an array of the wrong shape)."""


@dataclass(frozen=True)
class Header:
    """The fields every frame carries besides its type (see the module docstring).

    Attributes:
        session: the controller's session id (u32); the robot echoes it.
        seq: the sender's sequence number (u32, wraps).
        t_send_ns: the sender's monotonic clock at sending [ns] (u64).
        flags: u8, reserved for the sender's status bits.
    """

    session: int
    seq: int
    t_send_ns: int = 0
    flags: int = 0


@dataclass(frozen=True)
class CommandFrame:
    """A CMD frame: the joint servo targets, controller to robot.

    Attributes:
        header: session, sequence, send time, flags.
        mode: MODE_OFF, MODE_DAMP or MODE_ACTIVE.
        q, dq: (12,) joint position [rad] and velocity [rad/s] targets.
        kp, kd: (12,) joint stiffness [N m/rad] and damping [N m s/rad].
        tau_ff: (12,) feed-forward torques [N m].
        ack_state_seq: the last STATE sequence number the controller received.
    """

    header: Header
    mode: int
    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau_ff: np.ndarray
    ack_state_seq: int = 0


@dataclass(frozen=True)
class StateFrame:
    """A STATE frame: what the robot measured, robot to controller.

    Attributes:
        header: session (the controller's, echoed), sequence, send time, flags.
        q, dq, tau_est: (12,) joint positions [rad], velocities [rad/s], estimated torques [N m].
        temp: (12,) motor temperatures [deg C].
        quat_wxyz: (4,) IMU orientation, body to world; gyro: (3,) body rate [rad/s] in {B};
        acc: (3,) specific force [m/s^2] in {B}.
        vbus, ibus: battery voltage [V] and current [A].
        robot_tick: the robot's own tick counter (u32).
        fault_bits: the robot's fault flags (u32).
        ack_cmd_seq: the last CMD sequence number the robot received.
    """

    header: Header
    q: np.ndarray
    dq: np.ndarray
    tau_est: np.ndarray
    temp: np.ndarray
    quat_wxyz: np.ndarray
    gyro: np.ndarray
    acc: np.ndarray
    vbus: float
    ibus: float
    robot_tick: int = 0
    fault_bits: int = 0
    ack_cmd_seq: int = 0


@dataclass(frozen=True)
class FieldLimits:
    """Symmetric magnitude bounds a decoded frame's fields must keep (sanity bounds of the wire;
    the safety supervisor's own limits are tighter). Every bound finite and > 0.

    Attributes:
        q_rad, dq_radps, tau_nm: joint angles [rad], velocities [rad/s], torques [N m] (commanded
            or estimated).
        kp, kd: stiffness [N m/rad] and damping [N m s/rad], each in [0, bound].
        temp_c: motor temperature [deg C].
        quat: each quaternion component.
        gyro_radps, acc_mps2: IMU rate [rad/s] and specific force [m/s^2].
        vbus_v, ibus_a: battery voltage [V] (in [0, bound]) and current [A].
    """

    q_rad: float = 4.0 * math.pi
    dq_radps: float = 500.0
    tau_nm: float = 200.0
    kp: float = 1000.0
    kd: float = 100.0
    temp_c: float = 300.0
    quat: float = 2.0
    gyro_radps: float = 1.0e4
    acc_mps2: float = 1.0e4
    vbus_v: float = 200.0
    ibus_a: float = 1000.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not (math.isfinite(value) and value > 0.0)
            ):
                raise ProtocolError(f"FieldLimits.{f.name} must be a finite number > 0, got {value!r}")

    def bounds(self, msg_type: int) -> tuple[np.ndarray, np.ndarray]:
        """(60,) lower and upper bounds of the 60 floats of a frame of ``msg_type``, in wire order."""
        if msg_type == MSG_CMD:
            low = np.tile([-self.q_rad, -self.dq_radps, 0.0, 0.0, -self.tau_nm], N_JOINTS)
            high = np.tile([self.q_rad, self.dq_radps, self.kp, self.kd, self.tau_nm], N_JOINTS)
            return low, high
        joints = np.tile([self.q_rad, self.dq_radps, self.tau_nm, self.temp_c], N_JOINTS)
        high = np.concatenate(
            [joints, [self.quat] * 4, [self.gyro_radps] * 3, [self.acc_mps2] * 3, [self.vbus_v, self.ibus_a]]
        )
        low = -high
        low[-2] = 0.0  # the battery voltage
        return low, high


class Accept(NamedTuple):
    """A frame that passed every check."""

    frame: CommandFrame | StateFrame


class Reject(NamedTuple):
    """A frame refused, with the first check it failed (one of :data:`REASONS`)."""

    reason: str


def newer(seq: int, last: int) -> bool:
    """Whether u32 sequence number ``seq`` comes after ``last`` (serial-number arithmetic: within
    half the range ahead, across the wrap)."""
    return 0 < (seq - last) % U32 < HALF_U32


# --- encoding -------------------------------------------------------------------------------------
def _u(value, bits: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 0 <= value < (1 << bits):
        raise ProtocolError(f"{name} must be an integer in [0, 2^{bits}), got {value!r}")
    return int(value)


def _float_fields(frame, names: tuple[str, ...], shapes: tuple[tuple[int, ...], ...]) -> list[np.ndarray]:
    """The fields ``names`` of ``frame`` as float arrays of ``shapes``, each finite within float32."""
    arrays = []
    for name, shape in zip(names, shapes, strict=True):
        try:
            array = np.asarray(getattr(frame, name), dtype=float)
        except (TypeError, ValueError):
            raise ProtocolError(f"{name} must be numbers of shape {shape}") from None
        if array.shape != shape:
            raise ProtocolError(f"{name} must have shape {shape}, got {array.shape}")
        arrays.append(array)
    return arrays


def _float32_checked(values: list[float], names: tuple[str, ...]) -> list[float]:
    """``values``, once all are finite within float32 (a NaN or an infinity makes the float64 sum
    of at most a few hundred values not finite; only values beyond float32 make it overflow)."""
    if not (math.isfinite(sum(values)) and -FLOAT32_MAX <= min(values) and max(values) <= FLOAT32_MAX):
        raise ProtocolError(f"{', '.join(names)} must be finite float32 values, got {values}")
    return values


def _header_bytes(header: Header, msg_type: int) -> bytes:
    return HEADER.pack(
        MAGIC, VERSION, msg_type, _u(header.flags, 8, "flags"), _u(header.session, 32, "session"),
        _u(header.seq, 32, "seq"), _u(header.t_send_ns, 64, "t_send_ns"),
    )  # fmt: skip


def _sealed(body: bytes) -> bytes:
    return body + TRAILER.pack(zlib.crc32(body))


def encode_command(frame: CommandFrame) -> bytes:
    """The 276 bytes of a CMD frame.

    Raises:
        ProtocolError: a field that would not decode (see the module docstring).
    """
    if isinstance(frame.mode, bool) or frame.mode not in MODES:
        raise ProtocolError(f"mode must be one of {MODES}, got {frame.mode!r}")
    columns = [a.tolist() for a in _float_fields(frame, _CMD_JOINT_FIELDS, ((N_JOINTS,),) * 5)]
    floats = _float32_checked([v for joint in zip(*columns) for v in joint], _CMD_JOINT_FIELDS)
    payload = CMD_PAYLOAD.pack(_u(frame.ack_state_seq, 32, "ack_state_seq"), int(frame.mode), *floats)
    return _sealed(_header_bytes(frame.header, MSG_CMD) + payload)


def encode_state(frame: StateFrame) -> bytes:
    """The 280 bytes of a STATE frame.

    Raises:
        ProtocolError: a field that would not decode (see the module docstring).
    """
    columns = [a.tolist() for a in _float_fields(frame, _STATE_JOINT_FIELDS, ((N_JOINTS,),) * 4)]
    rest = [a.ravel().tolist() for a in _float_fields(frame, _STATE_OTHER_FIELDS, ((4,), (3,), (3,), (), ()))]
    values = [v for joint in zip(*columns) for v in joint] + [v for part in rest for v in part]
    floats = _float32_checked(values, _STATE_JOINT_FIELDS + _STATE_OTHER_FIELDS)
    payload = STATE_PAYLOAD.pack(
        _u(frame.ack_cmd_seq, 32, "ack_cmd_seq"), _u(frame.fault_bits, 32, "fault_bits"), *floats,
        _u(frame.robot_tick, 32, "robot_tick"),
    )  # fmt: skip
    return _sealed(_header_bytes(frame.header, MSG_STATE) + payload)


# --- decoding -------------------------------------------------------------------------------------
@dataclass
class FrameDecoder:
    """Checks and decodes the frames of one message type from one peer (see the module docstring).

    Args:
        msg_type: MSG_CMD (the robot's decoder) or MSG_STATE (the controller's).
        session: the session to accept; None adopts the session of the first frame accepted (the
            robot's side: the first controller to reach it owns it until :meth:`reset`).
        limits: the bounds of :meth:`decode`'s range check.

    Attributes:
        counters: frames accepted, rejected per reason (:data:`REASONS`), and ``lost``: the
            sequence numbers skipped between accepted frames.
        last_seq: the sequence number of the last accepted frame (None before the first).
    """

    msg_type: int
    session: int | None = None
    limits: FieldLimits = field(default_factory=FieldLimits)
    counters: dict[str, int] = field(init=False)
    last_seq: int | None = field(init=False, default=None)
    _low: np.ndarray = field(init=False, repr=False)
    _high: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.msg_type not in FRAME_SIZES:
            raise ProtocolError(
                f"msg_type must be {MSG_CMD} (CMD) or {MSG_STATE} (STATE), got {self.msg_type!r}"
            )
        if self.session is not None:
            _u(self.session, 32, "session")
        if not isinstance(self.limits, FieldLimits):
            raise ProtocolError(f"limits must be a FieldLimits, got {self.limits!r}")
        self.counters = dict.fromkeys(("accepted", "lost", *REASONS), 0)
        self._low, self._high = self.limits.bounds(self.msg_type)

    def reset(self, session: int | None = None) -> None:
        """Forget the last sequence number; accept ``session`` from now on (None: adopt again).
        The counters are kept."""
        if session is not None:
            _u(session, 32, "session")
        self.session, self.last_seq = session, None

    def decode(self, data) -> Accept | Reject:
        """Check ``data`` (bytes-like) and decode it; never raises (anything that is not bytes-like
        is rejected by length)."""
        try:
            view = memoryview(data).cast("B")
        except (TypeError, ValueError):
            return self._reject("length")
        verdict = self._check(view)
        if isinstance(verdict, Reject):
            return self._reject(verdict.reason)
        header, frame = verdict
        if self.last_seq is not None:
            self.counters["lost"] += (header.seq - self.last_seq) % U32 - 1
        if self.session is None:
            self.session = header.session
        self.last_seq = header.seq
        self.counters["accepted"] += 1
        return Accept(frame)

    def _reject(self, reason: str) -> Reject:
        self.counters[reason] += 1
        return Reject(reason)

    def _check(self, view: memoryview) -> Reject | tuple[Header, CommandFrame | StateFrame]:
        size = FRAME_SIZES[self.msg_type]
        if view.nbytes != size:
            return Reject("length")
        magic, version, msg_type, flags, session, seq, t_send_ns = HEADER.unpack_from(view)
        if magic != MAGIC:
            return Reject("magic")
        if version != VERSION:
            return Reject("version")
        if msg_type != self.msg_type:
            return Reject("msg_type")
        if zlib.crc32(view[: size - TRAILER.size]) != TRAILER.unpack_from(view, size - TRAILER.size)[0]:
            return Reject("crc")
        if self.session is not None and session != self.session:
            return Reject("session")
        if self.last_seq is not None and not newer(seq, self.last_seq):
            return Reject("duplicate" if seq == self.last_seq else "stale")
        floats = np.frombuffer(view, dtype="<f4", count=60, offset=HEADER.size + 8).astype(float)
        if not ((floats >= self._low) & (floats <= self._high)).all():  # NaN fails both comparisons
            return Reject("out_of_range" if np.isfinite(floats).all() else "not_finite")
        header = Header(session, seq, t_send_ns, flags)
        if self.msg_type == MSG_CMD:
            ack, mode = CMD_PAYLOAD_INTS.unpack_from(view, HEADER.size)
            if mode not in MODES:
                return Reject("out_of_range")
            q, dq, kp, kd, tau_ff = floats.reshape(N_JOINTS, 5).T.copy()
            return header, CommandFrame(header, mode, q, dq, kp, kd, tau_ff, ack_state_seq=ack)
        ack, fault_bits = STATE_PAYLOAD_INTS.unpack_from(view, HEADER.size)
        (robot_tick,) = TICK.unpack_from(view, size - TRAILER.size - TICK.size)
        q, dq, tau_est, temp = floats[:48].reshape(N_JOINTS, 4).T.copy()
        frame = StateFrame(
            header, q, dq, tau_est, temp, floats[48:52], floats[52:55], floats[55:58], float(floats[58]),
            float(floats[59]), robot_tick=robot_tick, fault_bits=fault_bits, ack_cmd_seq=ack,
        )  # fmt: skip
        return header, frame
