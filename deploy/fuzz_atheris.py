"""Coverage-guided fuzzing of the CMD and STATE decoders with atheris (libFuzzer).

::

    python -m deploy.fuzz_atheris -atheris_runs=100000 [-seed=1] [CORPUS_DIR ...]

Any libFuzzer flag may follow. Without a corpus folder, the run starts from a seed corpus of one
valid CMD and one valid STATE frame (in a temporary folder). The first byte of each input chooses:

* bit 0: the decoder, CMD or STATE;
* bit 1: the bytes as they are (the length, magic, version and CRC checks), or given a valid
  magic, version and message type, this decoder's session and a valid CRC, so that the inputs
  reach the sequence, finite and range checks;
* bit 2 (with bit 1): the frame cut or zero-padded to its exact length.

The property, checked on every input: the decoder never raises, and it accepts a frame exactly when
the frame has a valid header, length and CRC and every value is finite and in range, and then
decodes to the very values the bytes hold (:func:`deploy.fuzz.in_range`). A violation stops the run
with a traceback (exit status 1). The outcome counts are printed at the end.
"""

from __future__ import annotations

import struct
import sys
import tempfile
import zlib
from collections import Counter
from pathlib import Path

import numpy as np

try:
    import atheris
except ImportError:  # the module still imports; main() says what is missing
    atheris = None

if atheris is not None:
    with atheris.instrument_imports():  # coverage feedback from the decoder's branches
        from deploy import protocol
else:
    from deploy import protocol

from deploy.fuzz import decoded_floats, in_range

SESSION = 0x5EED
OUTCOMES: Counter[str] = Counter()
_SIZES = protocol.FRAME_SIZES
_FLOATS_AT = protocol.HEADER.size + 8  # both payloads start with 8 bytes of integers
_CMD_MODE_AT = protocol.HEADER.size + 4


def _frame(data: bytes) -> tuple[int, bytes, bool]:
    """The decoder's message type, the frame to decode, and whether its header and CRC are valid."""
    choice, body = (data[0], data[1:]) if data else (0, b"")
    kind = protocol.MSG_CMD if choice & 1 else protocol.MSG_STATE
    if not choice & 2:
        return kind, body, False
    size = _SIZES[kind]
    if choice & 4:
        body = body[: size - 4].ljust(size - 4, b"\0")
    header = struct.pack("<IHB", protocol.MAGIC, protocol.VERSION, kind)
    body = header + body[len(header) :]
    if len(body) >= protocol.HEADER.size:
        body = body[:8] + struct.pack("<I", SESSION) + body[12:]
    return kind, body + struct.pack("<I", zlib.crc32(body)), True


def check_one_input(data: bytes) -> None:
    """Decode one fuzzer input (see the module docstring); AssertionError on a violation."""
    kind, frame, sealed = _frame(data)
    decoder = protocol.FrameDecoder(kind, session=SESSION)
    result = decoder.decode(frame)  # a raise here is a violation: atheris reports it
    accepted = isinstance(result, protocol.Accept)
    OUTCOMES["accepted" if accepted else result.reason] += 1
    expected = False
    if sealed and len(frame) == _SIZES[kind]:
        values = np.array(struct.unpack_from("<60f", frame, _FLOATS_AT), dtype=float)
        mode = frame[_CMD_MODE_AT] if kind == protocol.MSG_CMD else 0
        expected = in_range(kind, values, mode, decoder.limits)
        if accepted:
            assert np.array_equal(decoded_floats(result.frame), values), "accepted, decoded to other values"
    assert accepted == expected, f"accepted={accepted}, expected {expected}: {frame.hex()}"


def seed_inputs() -> list[bytes]:
    """Inputs that decode to a valid CMD and a valid STATE frame (bits 1 and 2 set)."""
    header = protocol.Header(SESSION, 1, 0)
    command = protocol.CommandFrame(header, protocol.MODE_ACTIVE, *[[0.1] * 12] * 5)
    state = protocol.StateFrame(header, *[[0.1] * 12] * 3, [40.0] * 12, [1.0, 0.0, 0.0, 0.0], [0.0] * 3,
                                [0.0, 0.0, 9.8], 24.0, 1.0)  # fmt: skip
    return [
        bytes([0b111]) + protocol.encode_command(command)[:-4],
        bytes([0b110]) + protocol.encode_state(state)[:-4],
    ]


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``python -m deploy.fuzz_atheris``: libFuzzer's flags and corpus folders in
    ``argv`` (its first item the program's name)."""
    if atheris is None:
        sys.exit("python -m deploy.fuzz_atheris needs atheris: pip install atheris (Linux)")
    argv = list(sys.argv if argv is None else argv)
    with tempfile.TemporaryDirectory(prefix="rfmpc-fuzz-corpus-") as corpus:
        if not any(not a.startswith("-") for a in argv[1:]):
            for k, data in enumerate(seed_inputs()):
                (Path(corpus) / f"seed{k}").write_bytes(data)
            argv.append(corpus)
        atheris.Setup(argv, check_one_input)
        try:
            atheris.Fuzz()
        finally:
            print("outcomes:", dict(sorted(OUTCOMES.items())), flush=True)


if __name__ == "__main__":
    main()
