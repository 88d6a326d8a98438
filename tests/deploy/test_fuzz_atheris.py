"""deploy.fuzz_atheris: the coverage-guided decoder fuzzer runs, and its check can fail."""

from __future__ import annotations

import json
import struct
import subprocess
import sys

import pytest

atheris = pytest.importorskip("atheris")

from deploy import fuzz_atheris, protocol  # noqa: E402  (after the skip: it needs atheris)


def test_two_thousand_coverage_guided_inputs_violate_nothing_and_reach_every_verdict():
    run = subprocess.run(
        [sys.executable, "-m", "deploy.fuzz_atheris", "-atheris_runs=2000", "-seed=7"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    line = next(line for line in run.stdout.splitlines() if line.startswith("outcomes:"))
    outcomes = json.loads(line.removeprefix("outcomes:").strip().replace("'", '"'))
    assert sum(outcomes.values()) >= 2000
    assert outcomes.get("accepted", 0) > 0 and outcomes.get("length", 0) > 0
    assert outcomes.get("not_finite", 0) + outcomes.get("out_of_range", 0) > 0


def test_the_check_catches_a_decoder_that_accepts_a_non_finite_value(monkeypatch):
    nan_frame = bytearray(bytes([0b111]) + b"\0" * (protocol.CMD_SIZE - 4))  # CMD, sealed, exact length
    struct.pack_into("<f", nan_frame, 1 + protocol.HEADER.size + 8, float("nan"))  # q of the first joint
    fuzz_atheris.check_one_input(bytes(nan_frame))  # the real decoder refuses it: no violation
    zeros = protocol.CommandFrame(
        protocol.Header(fuzz_atheris.SESSION, 1), protocol.MODE_DAMP, *[[0.0] * 12] * 5
    )
    monkeypatch.setattr(protocol.FrameDecoder, "decode", lambda self, data: protocol.Accept(zeros))
    with pytest.raises(AssertionError):
        fuzz_atheris.check_one_input(bytes(nan_frame))
