"""The board wire protocol: CRC, COBS, every message's encoding, the streaming decoder's
behaviour on good, split, noisy and corrupted streams, sequence gaps and rod scaling.

Expected bytes are derived by hand from the definitions (comments show how), not taken
from the code under test, so a wrong encoder fails here rather than agreeing with itself.
"""

from __future__ import annotations

import math
import struct
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir

from vgc_core import serial_protocol as sp
from vgc_core.serial_protocol import (
    MAX_ENCODED_FRAME,
    Ack,
    ClearFault,
    CrcError,
    Fault,
    FaultCode,
    FrameDecoder,
    FrameError,
    Heartbeat,
    Hello,
    HelloAck,
    Home,
    SeqCounter,
    SetRodSetpoints,
    SetVoltages,
    Telemetry,
    cobs_decode,
    cobs_encode,
    counts_for,
    crc16_ccitt_false,
    decode_frame,
    encode_frame,
    rod_lengths,
)

# No example database, and hypothesis's caches outside the repository (not .hypothesis/).
set_hypothesis_home_dir(Path(tempfile.gettempdir()) / "vgc-lab-hypothesis")
PROPERTY = settings(database=None, deadline=None)
MANY = settings(PROPERTY, max_examples=150)

I32_MIN, I32_MAX = -(2**31), 2**31 - 1
F32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]


def f32(x: float) -> float:
    """x rounded to the nearest float32, as the wire carries it."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def crc_bitwise(data: bytes) -> int:
    """CRC-16/CCITT-FALSE one bit at a time, straight from its parameters."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def raw_frame(version: int, type_id: int, seq: int, payload: bytes) -> bytes:
    """A raw frame built by hand, with a correct CRC."""
    body = bytes([version, type_id]) + seq.to_bytes(2, "little") + payload
    return body + crc_bitwise(body).to_bytes(2, "little")


def wire(raw: bytes) -> bytes:
    return cobs_encode(raw) + b"\x00"


# One of every message, with edge values; every float is exactly representable in f32.
SAMPLES = [
    (0, Hello(protocol_version=1, watchdog_ms=50)),
    (1, Hello(protocol_version=255, watchdog_ms=65535)),
    (2, SetVoltages(volts=(0.0, -0.0, 1.5, -24.0, F32_MAX, -F32_MAX))),
    (3, SetRodSetpoints(lengths_m=(0.25, 0.5, 0.125, 0.0, 1.0, -0.375))),
    (4, Heartbeat()),
    (5, ClearFault()),
    (6, Home()),
    (
        7,
        HelloAck(
            protocol_version=1,
            motors=6,
            capabilities=sp.CAP_VOLTAGE | sp.CAP_TRACKER | sp.CAP_HOMING,
            counts_per_m=2**32 - 1,
            rod_zero_m=(0.5, 0.25, 0.75, 0.5, 0.25, 0.75),
            watchdog_ms=1,
            voltage_limit_v=24.0,
            firmware="vgc-board 1.2.34",  # exactly 16 bytes: no NUL left
        ),
    ),
    (8, HelloAck(1, 6, 0xFFFF, 1, (0.0,) * 6, 50, 12.0, "")),
    (
        9,
        Telemetry(
            board_time_us=2**32 - 1,
            ack_seq=65535,
            counts=(I32_MIN, I32_MAX, 0, -1, 1, 123456),
            tip_m=(0.0625, -0.03125, 0.5),
            tip_time_us=0,
            status=sp.ST_HOMED | sp.ST_TRACKER_VALID | sp.ST_OUTPUTS_ON,
        ),
    ),
    (10, Fault(FaultCode.WATCHDOG, "watchdog")),
    (11, Fault(FaultCode.OTHER, "x" * 64)),
    (12, Fault(0xFFFF, "")),
    (13, Ack(acked_seq=65535, acked_type=sp.TYPE_HOME)),
    (65535, Ack(0, 0)),
]


def sample_stream() -> bytes:
    return b"".join(encode_frame(m, s) for s, m in SAMPLES)


# -- CRC --------------------------------------------------------------------------------


def test_crc_check_value():
    assert crc16_ccitt_false(b"123456789") == 0x29B1
    assert crc_bitwise(b"123456789") == 0x29B1
    assert crc16_ccitt_false(b"") == 0xFFFF  # init, no xorout


@PROPERTY
@given(st.binary(max_size=300))
def test_crc_matches_bitwise_reference(data: bytes):
    assert crc16_ccitt_false(data) == crc_bitwise(data)


# -- COBS -------------------------------------------------------------------------------

NZ254 = bytes(range(1, 255))  # 01..FE: 254 non-zero bytes
NZ255 = bytes(range(1, 256))  # 01..FF: 255 non-zero bytes

COBS_VECTORS = [
    # Append a virtual 0x00; each block = (distance to the next zero) + the bytes before it.
    (b"", b"\x01"),  # [] 0 -> 01
    (b"\x00", b"\x01\x01"),  # [] 0 [] 0 -> 01 01
    (b"\x00\x00", b"\x01\x01\x01"),
    (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),  # [11 22] 0 [33] 0
    (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
    (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
    # 254 non-zero bytes fill one 0xFF block (no implied zero); nothing follows.
    (NZ254, b"\xff" + NZ254),
    # 255: a full 0xFF block of 01..FE, then [FF] before the virtual zero -> 02 FF.
    (NZ255, b"\xff" + NZ254 + b"\x02\xff"),
    # a leading zero is an empty block, then the 254 bytes as a full block.
    (b"\x00" + NZ254, b"\x01\xff" + NZ254),
    # 254 non-zero then a real zero: full block, empty block (the zero), empty final block.
    (NZ254 + b"\x00", b"\xff" + NZ254 + b"\x01\x01"),
]


@pytest.mark.parametrize(("data", "encoded"), COBS_VECTORS)
def test_cobs_known_vectors(data: bytes, encoded: bytes):
    assert cobs_encode(data) == encoded
    assert cobs_decode(encoded) == data


def test_cobs_decode_accepts_a_redundant_final_empty_block():
    assert cobs_decode(b"\xff" + NZ254 + b"\x01") == NZ254


@pytest.mark.parametrize(
    "bad",
    [b"", b"\x00", b"\x03\x11", b"\x02\x00", b"\x05\x11\x00\x22\x33", b"\x01\x00\x01"],
)
def test_cobs_decode_rejects_malformed(bad: bytes):
    with pytest.raises(FrameError):
        cobs_decode(bad)


@PROPERTY
@given(st.binary(max_size=700))
def test_cobs_round_trip_has_no_zero_and_bounded_overhead(data: bytes):
    encoded = cobs_encode(data)
    assert 0 not in encoded
    assert len(encoded) <= len(data) + len(data) // 254 + 1
    assert cobs_decode(encoded) == data


# -- frames -----------------------------------------------------------------------------


def test_worked_example_in_the_doc():
    # Heartbeat, seq 7: version 01, type 04, seq 07 00, no payload, CRC 0xB723 -> 23 B7.
    raw = bytes.fromhex("01 04 07 00 23 b7")
    assert crc_bitwise(raw[:4]) == 0xB723
    # COBS: [01 04 07] 0 [23 B7] -> 04 01 04 07 03 23 B7, then the 0x00 delimiter.
    assert encode_frame(Heartbeat(), 7) == bytes.fromhex("04 01 04 07 03 23 b7 00")
    assert cobs_decode(encode_frame(Heartbeat(), 7)[:-1]) == raw


def test_layouts_match_the_doc_byte_for_byte():
    # Hello: u8 version, u16 watchdog_ms.
    assert cobs_decode(encode_frame(Hello(1, 0x1234), 0x0201)[:-1]) == raw_frame(
        1, 0x01, 0x0201, b"\x01\x34\x12"
    )
    # Ack: u16 acked_seq, u8 acked_type.
    assert cobs_decode(encode_frame(Ack(0xBEEF, 0x05), 9)[:-1]) == raw_frame(
        1, 0x84, 9, b"\xef\xbe\x05"
    )
    # Fault: u16 code, then the text with no terminator.
    assert cobs_decode(encode_frame(Fault(2, "ab"), 1)[:-1]) == raw_frame(1, 0x83, 1, b"\x02\x00ab")
    # Telemetry: u32, u16, 6 x i32, 3 x f32, u32, u16 = 48 bytes.
    t = Telemetry(1, 2, (-1, 0, 0, 0, 0, 3), (1.0, 0.0, -2.0), 4, 5)
    payload = cobs_decode(encode_frame(t, 0)[:-1])[4:-2]
    assert len(payload) == 48
    assert payload[:6] == b"\x01\x00\x00\x00\x02\x00"
    assert payload[6:10] == b"\xff\xff\xff\xff" and payload[26:30] == b"\x03\x00\x00\x00"
    assert payload[30:34] == b"\x00\x00\x80\x3f"  # 1.0f
    assert payload[38:42] == b"\x00\x00\x00\xc0"  # -2.0f
    assert payload[42:] == b"\x04\x00\x00\x00\x05\x00"
    # HelloAck: 54 bytes, firmware NUL-padded at offset 38.
    h = HelloAck(1, 6, 0x000F, 100_000, (0.5,) * 6, 50, 24.0, "fw")
    payload = cobs_decode(encode_frame(h, 0)[:-1])[4:-2]
    assert len(payload) == 54
    assert payload[:8] == b"\x01\x06\x0f\x00\xa0\x86\x01\x00"
    assert payload[32:38] == b"\x32\x00\x00\x00\xc0\x41"  # 50, 24.0f
    assert payload[38:] == b"fw" + b"\x00" * 14


def test_every_message_type_round_trips():
    assert {type(m).TYPE for _, m in SAMPLES} == set(sp.MESSAGE_TYPES)
    decoder = FrameDecoder()
    for seq, message in SAMPLES:
        frame = encode_frame(message, seq)
        assert frame.endswith(b"\x00") and 0 not in frame[:-1]
        assert decoder.feed(frame) == [(seq, message)]
        assert decode_frame(frame) == (seq, message)
    assert decoder.frames_ok == len(SAMPLES)
    assert decoder.crc_errors == decoder.framing_errors == decoder.bytes_discarded == 0


def test_floats_arrive_as_their_f32_value():
    volts = (0.1, -1.1, 3.3, 1e-3, 12.345678, -23.9)
    ((_, got),) = FrameDecoder().feed(encode_frame(SetVoltages(volts), 0))
    assert got.volts == tuple(f32(v) for v in volts)
    assert got.volts == pytest.approx(volts, rel=1e-7)
    assert got != SetVoltages(volts)  # 0.1 is not a float32


def test_fault_codes_decode_to_the_enum_and_unknown_codes_stay_ints():
    ((_, known),) = FrameDecoder().feed(encode_frame(Fault(5, "not homed"), 0))
    assert known.code is FaultCode.NOT_HOMED
    ((_, unknown),) = FrameDecoder().feed(encode_frame(Fault(77, ""), 0))
    assert unknown.code == 77 and not isinstance(unknown.code, FaultCode)


def test_board_text_is_read_leniently():
    # A firmware that appends a C terminator or sends a non-ASCII byte still gets its
    # fault through: the text ends at the first NUL, bad bytes become U+FFFD.
    frame = wire(raw_frame(1, sp.TYPE_FAULT, 3, b"\x03\x00drive\x00junk"))
    assert FrameDecoder().feed(frame) == [(3, Fault(FaultCode.DRIVE, "drive"))]
    frame = wire(raw_frame(1, sp.TYPE_FAULT, 3, b"\x03\x00caf\xe9"))
    assert FrameDecoder().feed(frame) == [(3, Fault(FaultCode.DRIVE, "caf\ufffd"))]


# -- streaming --------------------------------------------------------------------------


def test_split_at_every_byte_boundary_decodes_identically():
    stream = sample_stream()
    expected = FrameDecoder().feed(stream)
    assert expected == SAMPLES
    for cut in range(len(stream) + 1):
        decoder = FrameDecoder()
        assert decoder.feed(stream[:cut]) + decoder.feed(stream[cut:]) == expected, cut
        assert decoder.bytes_discarded == 0
    decoder = FrameDecoder()
    one_by_one = [item for i in range(len(stream)) for item in decoder.feed(stream[i : i + 1])]
    assert one_by_one == expected


def test_idle_delimiters_are_not_errors():
    decoder = FrameDecoder()
    frame = encode_frame(Heartbeat(), 1)
    assert decoder.feed(b"\x00\x00" + frame + b"\x00\x00\x00" + frame) == [(1, Heartbeat())] * 2
    assert decoder.crc_errors == decoder.framing_errors == decoder.bytes_discarded == 0


def test_noise_before_and_between_frames_is_skipped():
    decoder = FrameDecoder()
    a, b = encode_frame(Heartbeat(), 1), encode_frame(Home(), 2)
    noise = b"\x13\x37\xff\x00\x42\x42"  # a bad frame, then a fragment that eats `a`
    out = decoder.feed(noise + a + b"\x55\x00" + b)
    assert out == [(2, Home())]
    assert decoder.framing_errors + decoder.crc_errors == 3
    assert decoder.bytes_discarded == 4 + (2 + len(a)) + 2


@PROPERTY
@given(
    noise=st.binary(max_size=400),
    seq=st.integers(0, 65535),
    cuts=st.lists(st.integers(0, 600), max_size=5),
)
def test_the_frame_after_noise_always_decodes(noise: bytes, seq: int, cuts: list[int]):
    first, second = encode_frame(Ack(seq, 4), seq), encode_frame(Heartbeat(), seq ^ 1)
    stream = noise + first + second
    out = feed_in_pieces(FrameDecoder(), stream, cuts)
    assert out[-1] == (seq ^ 1, Heartbeat())
    if not noise or noise.endswith(b"\x00"):
        assert out[-2] == (seq, Ack(seq, 4))


def test_single_bit_flips_are_all_caught():
    target = encode_frame(SAMPLES[9][1], 4321)  # the Telemetry frame
    after = encode_frame(Heartbeat(), 4322)
    body = len(target) - 1
    for bit in range(len(target) * 8):
        damaged = bytearray(target)
        damaged[bit // 8] ^= 1 << (bit % 8)
        decoder = FrameDecoder()
        out = decoder.feed(bytes(damaged) + after + after)
        errors = decoder.crc_errors + decoder.framing_errors
        assert errors >= 1, bit
        assert all(m == Heartbeat() for _, m in out), bit
        if bit < body * 8:  # delimiter intact: the next frame survives
            assert len(out) == 2, bit
        else:  # delimiter gone: the next frame is merged into the bad one and lost
            assert len(out) == 1, bit
        assert decoder.frames_ok == len(out)


def test_an_overlong_frame_is_dropped_without_buffering():
    decoder = FrameDecoder()
    for _ in range(100):
        assert decoder.feed(b"\x01" * 100) == []
        assert decoder.bytes_pending <= MAX_ENCODED_FRAME
    assert decoder.framing_errors == 0  # counted when its delimiter arrives
    frame = encode_frame(Heartbeat(), 9)
    assert decoder.feed(b"\x00" + frame) == [(9, Heartbeat())]
    assert decoder.framing_errors == 1
    assert decoder.bytes_discarded == 10_001


def test_reset_drops_a_partial_frame():
    decoder = FrameDecoder()
    frame = encode_frame(Home(), 3)
    assert decoder.feed(frame[:4]) == []
    decoder.reset()
    assert decoder.bytes_pending == 0 and decoder.bytes_discarded == 4
    assert decoder.feed(frame) == [(3, Home())]


def test_a_frame_of_exactly_the_maximum_length_is_buffered():
    # 135 encoded bytes is the largest a valid frame can need; it must not be cut short.
    decoder = FrameDecoder()
    decoder.feed(b"\x02" * MAX_ENCODED_FRAME)
    assert decoder.bytes_pending == MAX_ENCODED_FRAME
    decoder.feed(b"\x02")
    assert decoder.bytes_pending == 0


def _valid_crc_frame_errors():
    f32_nan = struct.pack("<f", math.nan)
    return [
        pytest.param(raw_frame(2, sp.TYPE_HEARTBEAT, 1, b""), id="wrong-version"),
        pytest.param(raw_frame(0, sp.TYPE_HEARTBEAT, 1, b""), id="version-0"),
        pytest.param(raw_frame(1, 0x07, 1, b""), id="unknown-type"),
        pytest.param(raw_frame(1, 0x80, 1, b""), id="unknown-board-type"),
        pytest.param(raw_frame(1, sp.TYPE_HEARTBEAT, 1, b"\x00"), id="heartbeat-with-payload"),
        pytest.param(raw_frame(1, sp.TYPE_HELLO, 1, b"\x01\x32"), id="short-hello"),
        pytest.param(raw_frame(1, sp.TYPE_SET_VOLTAGES, 1, bytes(25)), id="long-voltages"),
        pytest.param(raw_frame(1, sp.TYPE_TELEMETRY, 1, bytes(47)), id="short-telemetry"),
        pytest.param(raw_frame(1, sp.TYPE_FAULT, 1, b"\x01"), id="fault-without-code"),
        pytest.param(raw_frame(1, sp.TYPE_FAULT, 1, b"\x01\x00" + b"a" * 65), id="fault-long"),
        pytest.param(raw_frame(1, sp.TYPE_HELLO, 1, b"\x01\x00\x00"), id="watchdog-0"),
        pytest.param(
            raw_frame(
                1, sp.TYPE_HELLO_ACK, 1, b"\x01\x06\x01\x00" + bytes(28) + b"\x32" + bytes(21)
            ),
            id="counts-per-m-0",
        ),
        pytest.param(raw_frame(1, sp.TYPE_SET_VOLTAGES, 1, f32_nan + bytes(20)), id="nan-voltage"),
        pytest.param(
            raw_frame(1, sp.TYPE_TELEMETRY, 1, bytes(30) + struct.pack("<f", math.inf) + bytes(14)),
            id="inf-tip",
        ),
        pytest.param(b"\x01\x04\x07\x00\x23", id="too-short"),
        pytest.param(
            raw_frame(1, sp.TYPE_FAULT, 1, b"\x01\x00" + b"a" * 127), id="longer-than-max-frame"
        ),
    ]


@pytest.mark.parametrize("raw", _valid_crc_frame_errors())
def test_malformed_frames_are_framing_errors(raw: bytes):
    decoder = FrameDecoder()
    good = encode_frame(Heartbeat(), 2)
    assert decoder.feed(wire(raw) + good) == [(2, Heartbeat())]
    assert (decoder.framing_errors, decoder.crc_errors) == (1, 0)
    with pytest.raises(FrameError) as caught:
        decode_frame(wire(raw))
    assert not isinstance(caught.value, CrcError)


def test_a_bad_crc_is_a_crc_error():
    raw = bytearray(raw_frame(1, sp.TYPE_HEARTBEAT, 1, b""))
    raw[-1] ^= 0x01
    decoder = FrameDecoder()
    assert decoder.feed(wire(bytes(raw))) == []
    assert (decoder.framing_errors, decoder.crc_errors) == (0, 1)
    with pytest.raises(CrcError):
        decode_frame(wire(bytes(raw)))


# -- streams under hypothesis -----------------------------------------------------------

f32s = st.floats(width=32, allow_nan=False, allow_infinity=False)
u16s = st.integers(0, 65535)
messages = st.one_of(
    st.builds(Hello, st.integers(0, 255), st.integers(1, 65535)),
    st.builds(SetVoltages, st.tuples(*[f32s] * 6)),
    st.builds(SetRodSetpoints, st.tuples(*[f32s] * 6)),
    st.just(Heartbeat()),
    st.just(ClearFault()),
    st.just(Home()),
    st.builds(
        HelloAck,
        st.integers(0, 255),
        st.integers(0, 255),
        u16s,
        st.integers(1, 2**32 - 1),
        st.tuples(*[f32s] * 6),
        st.integers(1, 65535),
        f32s,
        st.text(st.characters(min_codepoint=1, max_codepoint=127), max_size=16),
    ),
    st.builds(
        Telemetry,
        st.integers(0, 2**32 - 1),
        u16s,
        st.tuples(*[st.integers(I32_MIN, I32_MAX)] * 6),
        st.tuples(f32s, f32s, f32s),
        st.integers(0, 2**32 - 1),
        u16s,
    ),
    st.builds(Fault, u16s, st.text(st.characters(min_codepoint=1, max_codepoint=127), max_size=64)),
    st.builds(Ack, u16s, st.integers(0, 255)),
)
frames = st.tuples(u16s, messages)


def feed_in_pieces(decoder: FrameDecoder, stream: bytes, cuts: list[int]) -> list:
    out = []
    start = 0
    for cut in sorted({min(c, len(stream)) for c in cuts}) + [len(stream)]:
        out += decoder.feed(stream[start:cut])
        start = cut
    return out


def reference(stream: bytes) -> dict:
    """What a decoder must report: split on 0x00 and decode each frame on its own."""
    ref = dict(results=[], frames_ok=0, crc_errors=0, framing_errors=0, bytes_discarded=0)
    *frames_, tail = stream.split(b"\x00")
    for frame in frames_:
        if not frame:
            continue
        try:
            if len(frame) > MAX_ENCODED_FRAME:
                raise FrameError("overlong")
            ref["results"].append(decode_frame(frame))
            ref["frames_ok"] += 1
            continue
        except CrcError:
            ref["crc_errors"] += 1
        except FrameError:
            ref["framing_errors"] += 1
        ref["bytes_discarded"] += len(frame) + 1
    overlong = len(tail) > MAX_ENCODED_FRAME
    ref["bytes_discarded"] += len(tail) if overlong else 0
    ref["bytes_pending"] = 0 if overlong else len(tail)
    return ref


def assert_matches_reference(decoder: FrameDecoder, out: list, stream: bytes) -> None:
    ref = reference(stream)
    assert out == ref["results"]
    for name in ("frames_ok", "crc_errors", "framing_errors", "bytes_discarded", "bytes_pending"):
        assert getattr(decoder, name) == ref[name], name
    assert decoder.bytes_received == len(stream)
    idle = sum(1 for i, b in enumerate(stream) if b == 0 and (i == 0 or stream[i - 1] == 0))
    counted = decoder.frames_ok + decoder.crc_errors + decoder.framing_errors
    assert counted == stream.count(0) - idle


@MANY
@given(
    pieces=st.lists(st.one_of(st.binary(max_size=300), frames), max_size=8),
    cuts=st.lists(st.integers(0, 3000), max_size=8),
)
def test_random_bytes_and_frames_never_raise_and_counters_add_up(pieces: list, cuts: list[int]):
    stream = b"".join(p if isinstance(p, bytes) else encode_frame(p[1], p[0]) for p in pieces)
    decoder = FrameDecoder()
    out = feed_in_pieces(decoder, stream, cuts)
    assert_matches_reference(decoder, out, stream)
    assert all(isinstance(seq, int) and 0 <= seq <= 65535 for seq, _ in out)


@MANY
@given(
    sent=st.lists(frames, min_size=1, max_size=6),
    data=st.data(),
    cuts=st.lists(st.integers(0, 1000), max_size=6),
)
def test_a_mutated_stream_never_raises_and_costs_only_the_damaged_frame(
    sent: list, data: st.DataObject, cuts: list[int]
):
    encoded = [encode_frame(m, s) for s, m in sent]
    k = data.draw(st.integers(0, len(sent) - 1), label="damaged frame")
    body = bytearray(encoded[k][:-1])  # its delimiter stays, so the others are intact
    for _ in range(data.draw(st.integers(1, 4), label="mutations")):
        kind = data.draw(st.sampled_from(["flip", "set", "insert", "delete"]))
        at = data.draw(st.integers(0, max(len(body) - 1, 0)))
        if kind == "flip" and body:
            body[at] ^= 1 << data.draw(st.integers(0, 7))
        elif kind == "set" and body:
            body[at] = data.draw(st.integers(0, 255))
        elif kind == "insert":
            body.insert(at, data.draw(st.integers(0, 255)))
        elif body:
            del body[at]
    encoded[k] = bytes(body) + b"\x00"
    stream = b"".join(encoded)
    decoder = FrameDecoder()
    out = feed_in_pieces(decoder, stream, cuts)
    assert_matches_reference(decoder, out, stream)
    survivors = iter(out)
    for i, frame in enumerate(sent):
        if i != k:
            assert frame in survivors  # every undamaged frame arrives, in order


# -- sequence numbers -------------------------------------------------------------------


def test_seq_counter_counts_skipped_frames_across_the_wrap():
    counter = SeqCounter()
    assert counter.update(65534) == 0  # first call
    assert counter.update(65535) == 0
    assert counter.update(0) == 0  # 65535 -> 0 is consecutive
    assert counter.update(2) == 1  # 1 lost
    assert counter.update(10) == 7
    assert counter.update(13) == 2  # 11 and 12 lost
    assert counter.update(65534) == 65520  # 14..65533
    assert counter.update(1) == 2  # 65535 and 0 lost
    assert counter.gaps_total == 1 + 7 + 2 + 65520 + 2
    assert counter.frames == 8 and counter.last == 1
    assert counter.update(1) == 65535  # a repeat looks like a full cycle lost
    counter.reset()
    assert counter.update(500) == 0 and counter.gaps_total == 0


@pytest.mark.parametrize("bad", [-1, 65536, 1.0, True])
def test_seq_counter_rejects_bad_seq(bad: object):
    with pytest.raises(ValueError):
        SeqCounter().update(bad)  # type: ignore[arg-type]


# -- units ------------------------------------------------------------------------------


def test_rod_lengths_and_counts_for():
    zero = (0.5, 0.5, 0.25, 0.25, 0.75, 0.75)
    counts = (0, 1000, -1000, 2500, -1, 1)
    lengths = rod_lengths(counts, 100_000, zero)
    assert lengths == pytest.approx((0.5, 0.51, 0.24, 0.275, 0.74999, 0.75001), abs=1e-12)
    assert counts_for(lengths, 100_000, zero) == counts
    # nearest, not truncated: 0.4 and 0.6 counts
    assert counts_for((0.5 + 0.4e-5, 0.5 - 0.6e-5), 100_000, zero[:2]) == (0, -1)


zeros = st.lists(st.floats(-10.0, 10.0, width=32), min_size=6, max_size=6)


@PROPERTY
@given(
    counts=st.lists(st.integers(I32_MIN, I32_MAX), min_size=6, max_size=6),
    counts_per_m=st.integers(1, 10_000_000),
    zero=zeros,
)
def test_counts_to_lengths_and_back_is_exact(counts: list[int], counts_per_m: int, zero: list):
    lengths = rod_lengths(counts, counts_per_m, zero)
    assert counts_for(lengths, counts_per_m, zero) == tuple(counts)


@PROPERTY
@given(
    lengths=st.lists(st.floats(-1.0, 2.0), min_size=6, max_size=6),
    counts_per_m=st.integers(1, 10_000_000),
    zero=zeros,
)
def test_lengths_to_counts_and_back_is_within_half_a_count(
    lengths: list[float], counts_per_m: int, zero: list
):
    back = rod_lengths(counts_for(lengths, counts_per_m, zero), counts_per_m, zero)
    assert back == pytest.approx(lengths, rel=0, abs=0.5 / counts_per_m + 1e-12)


@pytest.mark.parametrize(
    "call",
    [
        lambda: rod_lengths((0,) * 6, 0, (0.0,) * 6),
        lambda: rod_lengths((0,) * 6, 100, (0.0,) * 5),
        lambda: counts_for((math.nan,), 100, (0.0,)),
        lambda: counts_for((1e9,), 100, (0.0,)),  # 1e11 counts: beyond i32
    ],
)
def test_scaling_errors(call):
    with pytest.raises(ValueError):
        call()


# -- encode errors ----------------------------------------------------------------------

GOOD_ACK = SAMPLES[7][1]
GOOD_TELEMETRY = SAMPLES[9][1]


def _with(message, **changes):
    return type(message)(**{**message.__dict__, **changes})


@pytest.mark.parametrize(
    ("message", "seq", "match"),
    [
        (Heartbeat(), -1, r"seq = -1 is outside 0\.\.65535"),
        (Heartbeat(), 65536, r"seq = 65536"),
        (Heartbeat(), 1.0, r"seq = 1\.0 is not an integer"),
        (Hello(1, 0), 0, r"Hello\.watchdog_ms = 0"),
        (Hello(1, 65536), 0, r"Hello\.watchdog_ms = 65536"),
        (Hello(256, 50), 0, r"Hello\.protocol_version = 256"),
        (SetVoltages((0.0,) * 5), 0, r"volts has 5 values; exactly 6"),
        (SetVoltages((0.0,) * 5 + (math.nan,)), 0, r"volts\[5\] = nan is not finite"),
        (SetVoltages((math.inf,) + (0.0,) * 5), 0, r"volts\[0\] = inf is not finite"),
        (SetVoltages((1e39,) + (0.0,) * 5), 0, r"volts\[0\] = 1e\+39 is outside the f32 range"),
        (SetVoltages(("1",) + (0.0,) * 5), 0, r"volts\[0\] = '1' is not a real number"),
        (SetRodSetpoints((0.0,) * 6 + (0.0,)), 0, r"lengths_m has 7 values"),
        (_with(GOOD_TELEMETRY, counts=(2**31, 0, 0, 0, 0, 0)), 0, r"counts\[0\] = 2147483648"),
        (_with(GOOD_TELEMETRY, counts=(0, I32_MIN - 1, 0, 0, 0, 0)), 0, r"counts\[1\]"),
        (_with(GOOD_TELEMETRY, counts=(0.0,) * 6), 0, r"counts\[0\] = 0\.0 is not an integer"),
        (_with(GOOD_TELEMETRY, tip_m=(0.0, math.nan, 0.0)), 0, r"tip_m\[1\] = nan"),
        (_with(GOOD_TELEMETRY, board_time_us=2**32), 0, r"board_time_us"),
        (_with(GOOD_TELEMETRY, status=-1), 0, r"status = -1"),
        (_with(GOOD_ACK, firmware="x" * 17), 0, r"firmware = 'x+' is 17 bytes; at most 16"),
        (_with(GOOD_ACK, firmware="f\u00fcrmware"), 0, r"firmware = .* is not ASCII"),
        (_with(GOOD_ACK, firmware="a\x00b"), 0, r"contains NUL"),
        (_with(GOOD_ACK, counts_per_m=-1), 0, r"counts_per_m = -1"),
        (_with(GOOD_ACK, counts_per_m=0), 0, r"counts_per_m = 0 is outside 1\.\.4294967295"),
        (_with(GOOD_ACK, voltage_limit_v=math.inf), 0, r"voltage_limit_v = inf"),
        (_with(GOOD_ACK, rod_zero_m=(0.0,) * 6 + (1.0,)), 0, r"rod_zero_m has 7 values"),
        (Fault(1, "y" * 65), 0, r"text = 'y+' is 65 bytes; at most 64"),
        (Fault(65536, ""), 0, r"Fault\.code = 65536"),
        (Ack(0, 256), 0, r"Ack\.acked_type = 256"),
        (Ack(True, 1), 0, r"acked_seq = True is a bool"),
        ("Heartbeat", 0, r"not a protocol message"),
    ],
)
def test_encode_errors_name_the_field(message, seq, match: str):
    with pytest.raises(ValueError, match=match):
        encode_frame(message, seq)
