"""deploy.protocol: the frames' byte layout, the decoder's checks in their order, sequence numbers
across the wrap, every single-bit flip refused, and fuzzing of decoder and encoder."""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from deploy.protocol import (
    CMD_SIZE,
    FLOAT32_MAX,
    MAGIC,
    MODE_ACTIVE,
    MODE_DAMP,
    MSG_CMD,
    MSG_STATE,
    REASONS,
    STATE_SIZE,
    Accept,
    CommandFrame,
    FieldLimits,
    FrameDecoder,
    Header,
    ProtocolError,
    Reject,
    StateFrame,
    encode_command,
    encode_state,
    newer,
)  # fmt: skip
from tests.fuzzing import FUZZ

SESSION = 0xC0FFEE


def command(seq: int = 1, session: int = SESSION, **changes) -> CommandFrame:
    rng = np.random.default_rng(seq % 1000)
    values = {
        "mode": MODE_ACTIVE, "q": rng.uniform(-1, 1, 12), "dq": rng.uniform(-5, 5, 12),
        "kp": np.full(12, 20.0), "kd": np.full(12, 0.5), "tau_ff": rng.uniform(-3, 3, 12),
        "ack_state_seq": 7,
    }  # fmt: skip
    values.update(changes)
    return CommandFrame(Header(session, seq, t_send_ns=123_456_789, flags=0), **values)


def state(seq: int = 1, session: int = SESSION, **changes) -> StateFrame:
    rng = np.random.default_rng(seq % 1000)
    values = {
        "q": rng.uniform(-1, 1, 12), "dq": rng.uniform(-5, 5, 12), "tau_est": rng.uniform(-3, 3, 12),
        "temp": np.full(12, 35.0), "quat_wxyz": np.array([1.0, 0.0, 0.0, 0.0]),
        "gyro": rng.uniform(-1, 1, 3), "acc": np.array([0.0, 0.0, 9.81]), "vbus": 24.0, "ibus": 1.5,
        "robot_tick": 99, "fault_bits": 0, "ack_cmd_seq": 5,
    }  # fmt: skip
    values.update(changes)
    return StateFrame(Header(session, seq, t_send_ns=42), **values)


def f32(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float32).astype(float)


def resealed(data: bytes) -> bytes:
    """``data`` with its CRC recomputed (a frame changed on purpose, not corrupted)."""
    return data[:-4] + struct.pack("<I", zlib.crc32(data[:-4]))


def test_the_frames_have_the_documented_layout():
    assert (CMD_SIZE, STATE_SIZE) == (276, 280)
    data = encode_command(command(seq=0x01020304))
    magic, version, msg_type, flags, session, seq, t_ns = struct.unpack_from("<IHBBIIQ", data)
    assert (magic, version, msg_type, flags, session, seq, t_ns) == (
        0x52464D50, 1, 1, 0, SESSION, 0x01020304, 123_456_789
    )  # fmt: skip
    ack, mode = struct.unpack_from("<IB", data, 24)
    assert (ack, mode) == (7, MODE_ACTIVE) and data[29:32] == b"\0\0\0"
    joints = np.array(struct.unpack_from("<60f", data, 32)).reshape(12, 5)
    frame = command(seq=0x01020304)
    np.testing.assert_array_equal(
        joints, f32(np.stack([frame.q, frame.dq, frame.kp, frame.kd, frame.tau_ff], 1))
    )
    assert struct.unpack_from("<I", data, 272)[0] == zlib.crc32(data[:272])
    data = encode_state(state())
    assert len(data) == 280 and data[6] == MSG_STATE
    ack, faults = struct.unpack_from("<II", data, 24)
    assert (ack, faults) == (5, 0)
    floats = struct.unpack_from("<60f", data, 32)
    assert floats[48:52] == (1.0, 0.0, 0.0, 0.0) and floats[55:60] == (0.0, 0.0, f32(9.81), 24.0, 1.5)
    assert struct.unpack_from("<I", data, 280 - 8)[0] == 99  # robot_tick before the CRC


def test_a_frame_decodes_to_its_float32_fields():
    decoder = FrameDecoder(MSG_CMD)
    sent = command(seq=3)
    result = decoder.decode(encode_command(sent))
    assert (
        isinstance(result, Accept) and result.frame.header == sent.header and result.frame.mode == MODE_ACTIVE
    )
    for name in ("q", "dq", "kp", "kd", "tau_ff"):
        np.testing.assert_array_equal(getattr(result.frame, name), f32(getattr(sent, name)))
    assert decoder.session == SESSION and decoder.counters["accepted"] == 1
    states = FrameDecoder(MSG_STATE, session=SESSION)
    sent = state(seq=9)
    got = states.decode(bytearray(encode_state(sent))).frame
    np.testing.assert_array_equal(got.gyro, f32(sent.gyro))
    assert (got.vbus, got.ibus, got.robot_tick, got.ack_cmd_seq) == (24.0, 1.5, 99, 5)


def test_checks_run_in_the_documented_order_and_each_reason_is_counted():
    good = encode_command(command(seq=10))
    decoder = FrameDecoder(MSG_CMD, session=SESSION)
    assert isinstance(decoder.decode(good), Accept)
    nan = command(seq=11)
    nan_bytes = bytearray(encode_command(nan))
    struct.pack_into("<f", nan_bytes, 32, math.nan)
    cases = {
        "length": good[:-1],
        "magic": resealed(struct.pack("<I", MAGIC ^ 1) + good[4:]),
        "version": resealed(good[:4] + struct.pack("<H", 2) + good[6:]),
        "msg_type": resealed(good[:6] + bytes([MSG_STATE]) + good[7:]),
        "crc": good[:-1] + bytes([good[-1] ^ 0x80]),
        "session": encode_command(command(seq=11, session=SESSION + 1)),
        "duplicate": good,
        "stale": encode_command(command(seq=9)),
        "not_finite": resealed(bytes(nan_bytes)),
        "out_of_range": encode_command(command(seq=11, kp=np.full(12, -1.0))),
    }
    assert tuple(cases) == REASONS
    for reason, data in cases.items():
        assert decoder.decode(data) == Reject(reason)
        assert decoder.counters[reason] == 1
    bad_mode = bytearray(encode_command(command(seq=12)))
    bad_mode[28] = 3
    assert decoder.decode(resealed(bytes(bad_mode))) == Reject("out_of_range")
    for garbage in (None, "a string", [1, 2, 3], 3.0, b""):
        assert decoder.decode(garbage) == Reject("length")
    assert decoder.counters["accepted"] == 1 and decoder.last_seq == 10  # nothing rejected moved it


def test_sequence_numbers_count_losses_and_stay_ordered_across_the_wrap():
    decoder = FrameDecoder(MSG_STATE, session=SESSION)
    for seq in (2**32 - 3, 2**32 - 1, 0, 3):  # two numbers skipped, then two more
        assert isinstance(decoder.decode(encode_state(state(seq=seq))), Accept), seq
    assert decoder.counters["lost"] == 3
    for old in (2**32 - 1, 0, 2, 3 - 2**31 + 2**32):  # before 3, and exactly half the range back
        assert decoder.decode(encode_state(state(seq=old))) in (Reject("stale"), Reject("duplicate"))
    assert newer(0, 2**32 - 1) and newer(2**31 - 1, 0) and not newer(2**31, 0) and not newer(5, 5)
    decoder.reset()
    assert isinstance(decoder.decode(encode_state(state(seq=1, session=7))), Accept)  # re-adopted
    assert decoder.decode(encode_state(state(seq=2))) == Reject("session")


def test_a_second_session_is_refused_and_the_first_keeps_its_place():
    robot = FrameDecoder(MSG_CMD)  # adopts the first controller
    assert isinstance(robot.decode(encode_command(command(seq=1))), Accept)
    for seq in range(2, 50):
        assert robot.decode(encode_command(command(seq=seq + 1000, session=SESSION + 99))) == Reject(
            "session"
        )
        assert isinstance(robot.decode(encode_command(command(seq=seq))), Accept)
    assert robot.counters["session"] == 48 and robot.counters["lost"] == 0


@pytest.mark.parametrize("kind", ["cmd", "state"])
def test_every_single_bit_flip_of_a_valid_frame_is_refused(kind):
    if kind == "cmd":
        data, msg_type = encode_command(command(seq=5)), MSG_CMD
    else:
        data, msg_type = encode_state(state(seq=5)), MSG_STATE
    decoder = FrameDecoder(msg_type, session=SESSION)
    for bit in range(8 * len(data)):
        flipped = bytearray(data)
        flipped[bit // 8] ^= 1 << (bit % 8)
        assert isinstance(decoder.decode(bytes(flipped)), Reject), bit
    assert decoder.counters["accepted"] == 0 and isinstance(decoder.decode(data), Accept)
    crc_checked = sum(decoder.counters[r] for r in ("magic", "version", "msg_type", "crc"))
    assert crc_checked == 8 * len(data)


def test_the_encoder_refuses_what_would_not_decode():
    for changes in (
        {"q": np.full(12, math.nan)}, {"tau_ff": np.full(12, math.inf)}, {"kd": np.full(12, 3.5e38)},
        {"kp": np.zeros(11)}, {"dq": "fast"}, {"mode": 3}, {"mode": True}, {"ack_state_seq": -1},
    ):  # fmt: skip
        with pytest.raises(ProtocolError):
            encode_command(command(**changes))
    with pytest.raises(ProtocolError):
        encode_command(command(seq=2**32))
    with pytest.raises(ProtocolError):
        encode_state(state(vbus=math.nan))
    with pytest.raises(ProtocolError):
        encode_state(state(fault_bits=2**32))
    for bad in (0.0, -1.0, math.nan, math.inf, True, "1"):
        with pytest.raises(ProtocolError, match="q_rad"):
            FieldLimits(q_rad=bad)
    with pytest.raises(ProtocolError):
        FrameDecoder(3)


# --- fuzzing --------------------------------------------------------------------------------------
@FUZZ
@given(st.binary(min_size=0, max_size=600), st.sampled_from([MSG_CMD, MSG_STATE]))
def test_fuzz_arbitrary_bytes_never_raise_and_are_never_accepted(data, msg_type):
    decoder = FrameDecoder(msg_type)
    result = decoder.decode(data)
    assert isinstance(result, Reject) and result.reason in REASONS


float32s = st.floats(width=32, allow_nan=True, allow_infinity=True)
edits = st.lists(st.tuples(st.integers(0, 59), float32s), max_size=4)
"""Up to four of a frame's 60 floats replaced by any float32 (NaN, +-inf, -0, denormals, 3.4e38)."""


def _edited(base: np.ndarray, changes) -> np.ndarray:
    values = base.astype(np.float32)
    for index, value in changes:
        values[index] = value
    return values.astype(float)


@FUZZ
@given(edits, st.integers(0, 255), st.integers(0, 2**32 - 1), st.integers(0, 255))
def test_fuzz_valid_crc_command_frames_are_accepted_only_when_finite_and_in_range(changes, mode, seq, flags):
    sent = command()
    base = np.stack([sent.q, sent.dq, sent.kp, sent.kd, sent.tau_ff], axis=1).ravel()
    values = _edited(base, changes)
    body = struct.pack("<IHBBIIQ", MAGIC, 1, MSG_CMD, flags, SESSION, seq, 2**64 - 1)
    body += struct.pack("<IB3x60f", 2**32 - 1, mode, *values)
    result = FrameDecoder(MSG_CMD).decode(resealed(body + b"\0\0\0\0"))
    joints = values.reshape(12, 5)
    limits = FieldLimits()
    valid = (
        np.isfinite(joints).all() and mode <= MODE_ACTIVE
        and (np.abs(joints[:, 0]) <= limits.q_rad).all() and (np.abs(joints[:, 1]) <= limits.dq_radps).all()
        and ((joints[:, 2] >= 0) & (joints[:, 2] <= limits.kp)).all()
        and ((joints[:, 3] >= 0) & (joints[:, 3] <= limits.kd)).all()
        and (np.abs(joints[:, 4]) <= limits.tau_nm).all()
    )  # fmt: skip
    assert isinstance(result, Accept) == bool(valid)
    if valid:
        frame = result.frame
        got = np.stack([frame.q, frame.dq, frame.kp, frame.kd, frame.tau_ff], axis=1)
        np.testing.assert_array_equal(got, joints)
        assert frame.header.seq == seq and frame.header.flags == flags and frame.mode == mode
    else:
        assert result.reason == ("not_finite" if not np.isfinite(joints).all() else "out_of_range")


@FUZZ
@given(edits, st.integers(0, 2**32 - 1))
def test_fuzz_valid_crc_state_frames_never_pass_a_non_finite_or_out_of_range_value(changes, tick):
    sent = state()
    joints = np.stack([sent.q, sent.dq, sent.tau_est, sent.temp], axis=1).ravel()
    base = np.concatenate([joints, sent.quat_wxyz, sent.gyro, sent.acc, [sent.vbus, sent.ibus]])
    values = _edited(base, changes)
    body = struct.pack("<IHBBIIQ", MAGIC, 1, MSG_STATE, 0, SESSION, 1, 0)
    body += struct.pack("<II60fI", 0, 0, *values, tick)
    result = FrameDecoder(MSG_STATE, session=SESSION).decode(resealed(body + b"\0\0\0\0"))
    if not np.isfinite(values).all():
        assert result == Reject("not_finite")
    elif isinstance(result, Accept):
        frame = result.frame
        got = np.concatenate([np.stack([frame.q, frame.dq, frame.tau_est, frame.temp], axis=1).ravel(),
                              frame.quat_wxyz, frame.gyro, frame.acc, [frame.vbus, frame.ibus]])  # fmt: skip
        np.testing.assert_array_equal(got, values)
        assert frame.robot_tick == tick and np.abs(values).max() <= max(vars(FieldLimits()).values())
    else:
        assert result == Reject("out_of_range") and np.abs(values - base.astype(np.float32)).max() > 0


@FUZZ
@given(st.lists(st.tuples(st.integers(0, 59), st.floats()), max_size=4), st.sampled_from([0, 1, 2]))
def test_fuzz_the_encoder_refuses_or_round_trips_to_float32(changes, mode):
    joints = np.random.default_rng(0).uniform(-1.0, 1.0, 60)
    for index, value in changes:  # any float64: NaN, +-inf, beyond float32, denormals
        joints[index] = value
    joints = joints.reshape(5, 12)
    frame = command(mode=mode, q=joints[0], dq=joints[1], kp=np.abs(joints[2]), kd=np.abs(joints[3]),
                    tau_ff=joints[4])  # fmt: skip
    try:
        data = encode_command(frame)
    except ProtocolError:
        assert not (np.isfinite(joints).all() and (np.abs(joints) <= FLOAT32_MAX).all())
        return
    wide = FieldLimits(
        q_rad=FLOAT32_MAX, dq_radps=FLOAT32_MAX, tau_nm=FLOAT32_MAX, kp=FLOAT32_MAX, kd=FLOAT32_MAX
    )
    result = FrameDecoder(MSG_CMD, limits=wide).decode(data)
    assert isinstance(result, Accept)
    np.testing.assert_array_equal(result.frame.q, f32(joints[0]))
    np.testing.assert_array_equal(result.frame.kd, f32(np.abs(joints[3])))
    assert result.frame.mode == mode


def test_damping_mode_constant_is_the_wire_value():
    assert MODE_DAMP == 1 and encode_command(command(mode=MODE_DAMP))[28] == 1


def test_the_volume_fuzzer_runs_its_targets_and_finds_no_violation(capsys):
    from deploy.fuzz import main

    assert main(["--cases", "200", "--seed", "3"]) == 0
    table = capsys.readouterr().out
    for target in ("random bytes", "bit flips", "edited CMD", "edited STATE", "encoder"):
        assert target in table
    with pytest.raises(SystemExit):
        main(["--cases", "0"])
