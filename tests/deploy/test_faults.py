"""deploy.faults: fault specs are parsed or refused clearly; the link injector is seeded and its
faults reach the decoders as the reasons they should (loss counted exactly, bit flips, NaN,
replays, reordering and a foreign session all rejected, never applied)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deploy.faults import FaultSpecError, LinkFaultInjector, parse_fault
from deploy.protocol import MODE_DAMP, MSG_CMD, Accept, CommandFrame, FrameDecoder, Header, encode_command
from deploy.transport import AddressError, parse_address

HEADER_OR_CRC = {"crc", "magic", "version", "msg_type"}


def frames(n: int, session: int = 7) -> list[bytes]:
    zeros = np.zeros(12)
    return [
        encode_command(
            CommandFrame(Header(session, seq), MODE_DAMP, zeros, zeros, zeros, np.full(12, 0.5), zeros)
        )
        for seq in range(1, n + 1)
    ]


def through(faults: list[str], data: list[bytes], seed: int = 0, dt: float = 0.002):
    injector = LinkFaultInjector([parse_fault(f) for f in faults], seed)
    decoder, delivered = FrameDecoder(MSG_CMD), []
    for k, frame in enumerate(data):
        injector.send("cmd", frame, k * dt)
        delivered += [d for _, d in injector.due(k * dt)]
    delivered += [d for _, d in injector.due(math.inf)]
    results = [decoder.decode(d) for d in delivered]
    return injector, decoder, delivered, results


def test_fault_specs_parse_with_defaults_and_bad_ones_say_why():
    spec = parse_fault("drop,p=0.01,dir=cmd,at=2,for=0.05")
    assert (spec.kind, spec.params, spec.direction, spec.at_s, spec.for_s) == (
        "drop",
        {"p": 0.01},
        "cmd",
        2.0,
        0.05,
    )
    assert spec.active(2.02) and not spec.active(2.05) and not spec.applies_to("state")
    assert parse_fault("encoder_jump,at=1").params == {"joint": 0, "rad": 0.3}
    for bad, words in (("nope", "unknown fault kind"), ("drop,p=2", "p must be"), ("drop,q=1", "KEY=VALUE"),
                       ("nan,index=60", "index"), ("delay,ms=x", "must be a number"), ("drop,dir=up", "dir"),
                       ("imu_freeze,dir=cmd", "KEY=VALUE"), ("", "KIND")):  # fmt: skip
        with pytest.raises(FaultSpecError, match=words):
            parse_fault(bad)
    assert parse_address("udp://127.0.0.1:9000") == ("127.0.0.1", 9000)
    for bad in ("tcp://h:1", "h", ":9", "h:0", "h:70000", "h:x"):
        with pytest.raises(AddressError):
            parse_address(bad)


def test_random_loss_is_seeded_and_the_decoder_counts_exactly_the_frames_dropped():
    data = frames(5000)
    injector, decoder, delivered, _ = through(["drop,p=0.01"], data, seed=3)
    dropped = injector.counters["drop:cmd"]
    assert 20 < dropped < 90 and len(delivered) == 5000 - dropped
    assert decoder.counters["accepted"] == len(delivered)
    last_dropped = data.index(delivered[-1]) < 4999 and (4999 - data.index(delivered[-1]))
    assert decoder.counters["lost"] == dropped - (last_dropped or 0)  # trailing drops are not yet seen lost
    again, *_ = through(["drop,p=0.01"], data, seed=3)
    assert again.counters == injector.counters


@pytest.mark.parametrize(
    ("fault", "reason"),
    [("bitflip,bits=1", HEADER_OR_CRC), ("bitflip,bits=3", HEADER_OR_CRC),
     ("nan,index=7", {"not_finite"}), ("foreign,session=99", {"session"}), ("replay,lag=5", {"stale"}),
     ("duplicate", {"duplicate"})],
)  # fmt: skip
def test_corrupted_replayed_and_foreign_frames_are_rejected_for_their_reason_and_none_applied(fault, reason):
    data = frames(300)
    injector, _, _, results = through([f"{fault},at=0.2,for=0.2"], data)
    bad = [r for r in results if not isinstance(r, Accept)]
    assert (
        len(bad) == injector.counters[f"{fault.split(',')[0]}:cmd"] == 100
        and {r.reason for r in bad} <= reason
    )
    accepted = [r.frame for r in results if isinstance(r, Accept)]
    assert all(f.header.session == 7 and np.isfinite(f.kd).all() for f in accepted)
    seqs = [f.header.seq for f in accepted]
    assert seqs == sorted(set(seqs))  # nothing applied twice or out of order


def test_delay_reorder_and_pause_deliver_late_and_a_reordered_frame_is_refused_as_stale():
    data = frames(100)
    injector = LinkFaultInjector([parse_fault("delay,ms=10")])
    injector.send("cmd", data[0], 0.0)
    assert injector.due(0.0099) == [] and injector.due(0.0101) == [("cmd", data[0])]
    _, decoder, _, _ = through(["reorder,p=0.2"], data, seed=1)
    assert decoder.counters["stale"] > 5 and decoder.counters["accepted"] + decoder.counters["stale"] == 100
    pause = LinkFaultInjector([parse_fault("pause,at=0.01,for=0.05")])
    for k, frame in enumerate(data[:40]):
        pause.send("cmd", frame, k * 0.002)
    # the 25 frames sent in the pause arrive together at its end, with the one sent then
    assert len(pause.due(0.059)) == 5 and len(pause.due(0.0601)) == 26
