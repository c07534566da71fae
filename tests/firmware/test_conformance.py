"""The C reference of the protocol (firmware/src, through libvgcboard.so) against the
Python one (vgc_core.serial_protocol) on the same inputs: CRC, COBS, every message kind
both ways (field by field, and byte-identical encodings), invalid frames, and streams
with bit flips, cuts, noise and overlong runs fed to both streaming receivers.

Seeded random inputs, about 2000 cases per test: the same cases on every run.
"""

from __future__ import annotations

import ctypes
import random
import struct

import pytest

from tests.firmware.conftest import (
    VGC_ERR_COBS,
    VGC_ERR_CRC,
    VGC_ERR_FIELD,
    VGC_OK,
    VGC_RX_IDLE,
    VGC_RX_PENDING,
    CMessage,
    CReceiver,
)
from vgc_core import serial_protocol as sp

CASES = 2000


# -- Python message <-> C message ----------------------------------------------------------


def to_c(message: sp.Message, seq: int) -> CMessage:
    m = CMessage(type=message.TYPE, seq=seq)
    match message:
        case sp.Hello():
            m.u.hello.protocol_version = message.protocol_version
            m.u.hello.watchdog_ms = message.watchdog_ms
        case sp.SetVoltages():
            m.u.set_voltages.values[:] = message.volts
        case sp.SetRodSetpoints():
            m.u.set_rod_setpoints.values[:] = message.lengths_m
        case sp.HelloAck():
            a = m.u.hello_ack
            a.protocol_version, a.motors = message.protocol_version, message.motors
            a.capabilities, a.counts_per_m = message.capabilities, message.counts_per_m
            a.rod_zero_m[:] = message.rod_zero_m
            a.watchdog_ms, a.voltage_limit_v = message.watchdog_ms, message.voltage_limit_v
            a.firmware[:] = message.firmware.encode("ascii").ljust(16, b"\0")
        case sp.Telemetry():
            t = m.u.telemetry
            t.board_time_us, t.ack_seq = message.board_time_us, message.ack_seq
            t.counts[:] = message.counts
            t.tip_m[:] = message.tip_m
            t.tip_time_us, t.status = message.tip_time_us, message.status
        case sp.Fault():
            text = message.text.encode("ascii")
            m.u.fault.code, m.u.fault.text_len = message.code, len(text)
            m.u.fault.text[: len(text)] = text
        case sp.Ack():
            m.u.ack.acked_seq, m.u.ack.acked_type = message.acked_seq, message.acked_type
    return m


def _text(raw: bytes) -> str:
    """What the Python decoder shows of wire text: up to its first NUL, lenient."""
    return raw.split(b"\0", 1)[0].decode("ascii", errors="replace")


def from_c(m: CMessage) -> tuple[int, sp.Message]:
    """(seq, message) of a C message, as the Python decoder would build it."""
    u, kind = m.u, sp.MESSAGE_TYPES[m.type]
    if kind is sp.Hello:
        message: sp.Message = sp.Hello(u.hello.protocol_version, u.hello.watchdog_ms)
    elif kind is sp.SetVoltages:
        message = sp.SetVoltages(tuple(u.set_voltages.values))
    elif kind is sp.SetRodSetpoints:
        message = sp.SetRodSetpoints(tuple(u.set_rod_setpoints.values))
    elif kind in (sp.Heartbeat, sp.ClearFault, sp.Home):
        message = kind()
    elif kind is sp.HelloAck:
        a = u.hello_ack
        message = sp.HelloAck(a.protocol_version, a.motors, a.capabilities, a.counts_per_m,
                              tuple(a.rod_zero_m), a.watchdog_ms, a.voltage_limit_v,
                              _text(bytes(a.firmware)))  # fmt: skip
    elif kind is sp.Telemetry:
        t = u.telemetry
        message = sp.Telemetry(t.board_time_us, t.ack_seq, tuple(t.counts), tuple(t.tip_m),
                               t.tip_time_us, t.status)  # fmt: skip
    elif kind is sp.Fault:
        message = sp.Fault(u.fault.code, _text(bytes(u.fault.text[: u.fault.text_len])))
    else:
        message = sp.Ack(u.ack.acked_seq, u.ack.acked_type)
    return m.seq, message


def c_encode(lib, m: CMessage) -> bytes | int:
    out = ctypes.create_string_buffer(200)
    n = lib.vgc_encode_frame(ctypes.byref(m), out, len(out))
    return out.raw[:n] if n > 0 else n


def c_decode(lib, frame: bytes) -> tuple[int, sp.Message] | int:
    m = CMessage()
    rc = lib.vgc_decode_frame(frame, len(frame), ctypes.byref(m))
    return from_c(m) if rc == VGC_OK else rc


# -- random inputs ---------------------------------------------------------------------------


def f32(x: float) -> float:
    """x rounded to the nearest f32, as the wire carries it."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def rand_f32(rng: random.Random) -> float:
    """A finite f32: special values often, else any finite bit pattern or a plain number."""
    pick = rng.random()
    if pick < 0.15:  # zeros of both signs, the smallest subnormal, the largest finite
        return f32(rng.choice([0.0, -0.0, 1.0, -1.0, 1e-45, -1e-45, 3.4028234e38, 24.0]))
    if pick < 0.6:
        while True:
            (x,) = struct.unpack("<f", rng.getrandbits(32).to_bytes(4, "little"))
            if x == x and abs(x) != float("inf"):
                return x
    return f32(rng.uniform(-30.0, 30.0))


def rand_ascii(rng: random.Random, most: int) -> str:
    return "".join(chr(rng.randrange(1, 128)) for _ in range(rng.randrange(most + 1)))


def rand_message(rng: random.Random, kind: type) -> sp.Message:
    u = rng.getrandbits
    six = tuple(rand_f32(rng) for _ in range(6))
    if kind is sp.Hello:
        return sp.Hello(u(8), rng.randrange(1, 65536))
    if kind is sp.SetVoltages:
        return sp.SetVoltages(six)
    if kind is sp.SetRodSetpoints:
        return sp.SetRodSetpoints(six)
    if kind in (sp.Heartbeat, sp.ClearFault, sp.Home):
        return kind()
    if kind is sp.HelloAck:
        counts_per_m = rng.choice([1, 2**32 - 1, rng.randrange(1, 2**32)])
        return sp.HelloAck(u(8), u(8), u(16), counts_per_m, six, rng.randrange(1, 65536),
                           rand_f32(rng), rand_ascii(rng, 16))  # fmt: skip
    if kind is sp.Telemetry:
        counts = tuple(rng.choice([-(2**31), 2**31 - 1, 0, u(32) - 2**31]) for _ in range(6))
        tip = tuple(rand_f32(rng) for _ in range(3))
        return sp.Telemetry(u(32), u(16), counts, tip, u(32), u(16))
    if kind is sp.Fault:
        return sp.Fault(u(16), rand_ascii(rng, 64))
    return sp.Ack(u(16), u(8))


KINDS = list(sp.MESSAGE_TYPES.values())


def raw_frame(type_id: int, payload: bytes, seq: int = 5, version: int = 1) -> bytes:
    """A frame on the wire with a correct CRC around any payload (to reach the checks
    behind the CRC: version, type, payload length, field values)."""
    body = struct.pack("<BBH", version, type_id, seq) + payload
    return sp.cobs_encode(body + struct.pack("<H", sp.crc16_ccitt_false(body))) + b"\0"


# -- CRC and COBS ---------------------------------------------------------------------------


def test_crc_of_random_bytes_matches(lib):
    assert lib.vgc_crc16(b"123456789", 9) == 0x29B1
    rng = random.Random(1)
    for _ in range(CASES):
        data = rng.randbytes(rng.randrange(300))
        assert lib.vgc_crc16(data, len(data)) == sp.crc16_ccitt_false(data), data.hex()


def rand_payload(rng: random.Random) -> bytes:
    """Zero-heavy, zero-free (0xFF blocks), exact block edges, the longest frame, or any."""
    n = rng.choice([0, 1, 133, 134, 135, 253, 254, 255, 508, 509, rng.randrange(700)])
    style = rng.randrange(4)
    if style == 0:
        return bytes(rng.choice([0, 0, 0, rng.randrange(256)]) for _ in range(n))
    if style == 1:
        return bytes(rng.randrange(1, 256) for _ in range(n))
    if style == 2:
        return bytes(n)
    return rng.randbytes(n)


def c_cobs(lib, function, data: bytes, cap: int) -> bytes | int:
    out = ctypes.create_string_buffer(max(cap, 1))
    n = function(data, len(data), out, cap)
    return out.raw[:n] if n >= 0 else n


def test_cobs_of_random_payloads_matches(lib):
    rng = random.Random(2)
    for _ in range(CASES):
        data = rand_payload(rng)
        encoded = sp.cobs_encode(data)
        assert c_cobs(lib, lib.vgc_cobs_encode, data, len(data) + len(data) // 254 + 1) == encoded
        assert c_cobs(lib, lib.vgc_cobs_decode, encoded, len(encoded)) == data
        # One byte short of room is refused, never overrun.
        assert c_cobs(lib, lib.vgc_cobs_encode, data, len(encoded) - 1) == -9


def test_cobs_decoding_of_garbage_accepts_and_refuses_alike(lib):
    rng = random.Random(3)
    accepted = 0
    for _ in range(CASES):
        if rng.random() < 0.5:  # a valid encoding, damaged
            garbage = bytearray(sp.cobs_encode(rand_payload(rng)))
            for _ in range(rng.randrange(1, 3)):
                garbage[rng.randrange(len(garbage))] = rng.randrange(256)
            garbage = garbage[: rng.randrange(len(garbage) + 1)]
        else:
            garbage = bytearray(rng.randbytes(rng.randrange(40)))
        try:
            expected: bytes | int = sp.cobs_decode(bytes(garbage))
            accepted += 1
        except sp.FrameError:
            expected = VGC_ERR_COBS
        assert c_cobs(lib, lib.vgc_cobs_decode, bytes(garbage), len(garbage)) == expected
    assert 100 < accepted < CASES - 100  # both branches were exercised


# -- messages --------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.__name__)
def test_every_message_kind_is_encoded_and_decoded_alike(lib, kind):
    rng = random.Random(f"messages {kind.__name__}")
    for _ in range(CASES // len(KINDS)):
        message, seq = rand_message(rng, kind), rng.getrandbits(16)
        wire = sp.encode_frame(message, seq)
        assert c_encode(lib, to_c(message, seq)) == wire, message  # byte-identical
        assert c_decode(lib, wire) == (seq, message)  # Python -> C, field by field
        assert c_decode(lib, wire[:-1]) == (seq, message)  # without the delimiter too
        assert sp.decode_frame(c_encode(lib, to_c(message, seq))) == (seq, message)  # C -> Py


def test_the_worked_example_is_the_same_bytes(lib):
    wire = bytes.fromhex("04 01 04 07 03 23 B7 00")
    assert c_encode(lib, to_c(sp.Heartbeat(), 7)) == wire == sp.encode_frame(sp.Heartbeat(), 7)
    assert c_decode(lib, wire) == (7, sp.Heartbeat())


NAN, INF = struct.pack("<f", float("nan")), struct.pack("<f", float("inf"))
F0 = struct.pack("<f", 0.0)
HELLO_ACK_REST = struct.pack("<6fHf16s", *(0.4,) * 6, 50, 24.0, b"x")
INVALID = {
    "version 2": raw_frame(0x04, b"", version=2),
    "unknown type": raw_frame(0x07, b""),
    "board type unknown": raw_frame(0x85, b"\0\0\0"),
    "Hello short": raw_frame(0x01, b"\x01\x32"),
    "Hello watchdog 0": raw_frame(0x01, b"\x01\0\0"),
    "SetVoltages NaN": raw_frame(0x02, F0 * 5 + NAN),
    "SetVoltages inf": raw_frame(0x02, INF + F0 * 5),
    "SetVoltages long": raw_frame(0x02, F0 * 7),
    "SetRodSetpoints NaN": raw_frame(0x03, NAN + F0 * 5),
    "Heartbeat payload": raw_frame(0x04, b"\0"),
    "Home payload": raw_frame(0x06, b"\x01"),
    "HelloAck counts_per_m 0": raw_frame(0x81, struct.pack("<BBHI", 1, 6, 1, 0) + HELLO_ACK_REST),
    "HelloAck watchdog 0": raw_frame(
        0x81, struct.pack("<BBHI6fHf16s", 1, 6, 1, 10, *(0.4,) * 6, 0, 24.0, b"x")
    ),
    "HelloAck limit NaN": raw_frame(
        0x81, struct.pack("<BBHI6fH", 1, 6, 1, 10, *(0.4,) * 6, 50) + NAN + bytes(16)
    ),
    "Telemetry tip inf": raw_frame(0x82, bytes(30) + INF + F0 * 2 + bytes(6)),
    "Telemetry short": raw_frame(0x82, bytes(47)),
    "Fault code only half": raw_frame(0x83, b"\x01"),
    "Fault text 65": raw_frame(0x83, b"\x01\0" + b"a" * 65),
    "Ack long": raw_frame(0x84, bytes(4)),
    "too short": sp.cobs_encode(b"\x01\x04\x07\x00\x23") + b"\0",
    "too long": sp.cobs_encode(bytes(range(1, 136))) + b"\0",
    "bad CRC": bytes.fromhex("04 01 04 07 03 23 B8 00"),
    "bad COBS": bytes.fromhex("05 01 04 07 03 00"),
}


@pytest.mark.parametrize("name", INVALID)
def test_invalid_frames_are_refused_alike(lib, name):
    frame = INVALID[name]
    with pytest.raises(sp.FrameError) as refused:
        sp.decode_frame(frame)
    expected = VGC_ERR_CRC if isinstance(refused.value, sp.CrcError) else "framing"
    got = c_decode(lib, frame)
    assert isinstance(got, int) and got < 0, got
    assert (got if got == VGC_ERR_CRC else "framing") == expected


def test_valid_frames_of_odd_content_are_accepted_alike(lib):
    """What the decoders must take, not refuse: any protocol_version in a Hello (the board
    answers it), a Fault text with a NUL or non-ASCII byte (shown, not dropped), an empty
    Fault text, a firmware name using all 16 bytes."""
    for frame in (
        raw_frame(0x01, b"\x09\x32\x00"),
        raw_frame(0x83, b"\x01\x00ab\x00cd"),
        raw_frame(0x83, b"\x02\x00\xffok"),
        raw_frame(0x83, b"\xff\x00"),
        raw_frame(0x81, struct.pack("<BBHI6fHf16s", 1, 6, 1, 10, *(0.4,) * 6, 50, 24.0, b"A" * 16)),
    ):
        assert c_decode(lib, frame) == sp.decode_frame(frame)


def test_encoding_refuses_what_the_wire_cannot_carry_alike(lib):
    nan = float("nan")
    for message in (
        sp.SetVoltages((0.0,) * 5 + (nan,)),
        sp.SetRodSetpoints((float("inf"),) + (0.0,) * 5),
        sp.Telemetry(0, 0, (0,) * 6, (0.0, nan, 0.0), 0, 0),
        sp.HelloAck(1, 6, 1, 0, (0.4,) * 6, 50, 24.0, "x"),
        sp.HelloAck(1, 6, 1, 10, (0.4,) * 6, 0, 24.0, "x"),
        sp.HelloAck(1, 6, 1, 10, (0.4,) * 6, 50, nan, "x"),
        sp.Hello(1, 0),
        sp.Fault(1, "\x7f" * 65),
    ):
        with pytest.raises(ValueError):
            sp.encode_frame(message, 0)
        if isinstance(message, sp.Fault):  # the C struct cannot hold 65: say 65 in text_len
            m = to_c(sp.Fault(1, "a" * 64), 0)
            m.u.fault.text_len = 65
        else:
            m = to_c(message, 0)
        assert c_encode(lib, m) == VGC_ERR_FIELD, message
    bad_text = to_c(sp.Fault(1, "ok"), 0)
    bad_text.u.fault.text[1] = 0xC3  # non-ASCII: Python refuses such a str too
    assert c_encode(lib, bad_text) == VGC_ERR_FIELD
    with pytest.raises(ValueError):
        sp.encode_frame(sp.Fault(1, "o\u00e9"), 0)


# -- streams ----------------------------------------------------------------------------------


def damaged(rng: random.Random, frame: bytes) -> bytes:
    """A valid frame (with its delimiter) flipped, cut, spliced with noise or left alone."""
    body = bytearray(frame[:-1])
    kind = rng.randrange(7)
    if kind == 0:  # bit flips (a flip may make a 0x00: one frame becomes two)
        for _ in range(rng.randrange(1, 4)):
            body[rng.randrange(len(body))] ^= 1 << rng.randrange(8)
    elif kind == 1:  # truncated: the rest lost, the delimiter kept
        del body[rng.randrange(len(body)) :]
    elif kind == 2:  # a noise burst before it, with or without zeros in it
        noise = rng.randbytes(rng.randrange(1, 60))
        body[0:0] = noise if rng.random() < 0.5 else noise.replace(b"\0", b"\x55")
    elif kind == 3:  # an overlong run: nothing may be buffered past 135 bytes
        body += bytes(rng.randrange(1, 256) for _ in range(rng.randrange(100, 400)))
    elif kind == 4:  # idle fill around it
        return b"\0" * rng.randrange(1, 4) + frame + b"\0" * rng.randrange(3)
    elif kind == 5:  # the delimiter lost: merges with the next frame
        return bytes(body)
    return bytes(body) + b"\0"


def random_stream(rng: random.Random) -> bytes:
    parts = []
    for _ in range(rng.randrange(1, 12)):
        frame = sp.encode_frame(rand_message(rng, rng.choice(KINDS)), rng.getrandbits(16))
        parts.append(damaged(rng, frame) if rng.random() < 0.5 else frame)
    if rng.random() < 0.3:
        parts.insert(0, rng.randbytes(rng.randrange(1, 200)))  # noise at the very start
    return b"".join(parts)


def c_events(lib, rx: CReceiver, stream: bytes) -> list:
    """What the C receiver says at each 0x00 of the stream (and never between)."""
    events, m = [], CMessage()
    for byte in stream:
        rc = lib.vgc_receiver_push(ctypes.byref(rx), byte, ctypes.byref(m))
        if byte != 0:
            assert rc == VGC_RX_PENDING and rx.len <= 135
        elif rc == VGC_OK:
            events.append(("ok", *from_c(m)))
        elif rc != VGC_RX_IDLE:
            events.append("crc" if rc == VGC_ERR_CRC else "framing")
        else:
            events.append("idle")
    return events


def python_events(decoder: sp.FrameDecoder, stream: bytes) -> list:
    """The same for the Python receiver, fed the stream one frame (up to a 0x00) at a time."""
    events, start = [], 0
    while (end := stream.find(b"\0", start)) >= 0:
        crc, framing = decoder.crc_errors, decoder.framing_errors
        frames = decoder.feed(stream[start : end + 1])
        if frames:
            events += [("ok", seq, message) for seq, message in frames]
        elif decoder.crc_errors > crc:
            events.append("crc")
        elif decoder.framing_errors > framing:
            events.append("framing")
        else:
            events.append("idle")
        start = end + 1
    decoder.feed(stream[start:])  # an unfinished frame stays pending in both
    return events


COUNTERS = ("frames_ok", "crc_errors", "framing_errors", "bytes_discarded", "bytes_received")


def test_damaged_streams_give_the_same_frames_and_errors(lib):
    rng = random.Random(4)
    rx, decoder = CReceiver(), sp.FrameDecoder()
    lib.vgc_receiver_init(ctypes.byref(rx))
    seen: dict[str, int] = {"ok": 0, "crc": 0, "framing": 0, "idle": 0}
    for _ in range(CASES // 4):  # one receiver pair for all: state carries across streams
        stream = random_stream(rng)
        expected = python_events(decoder, stream)
        assert c_events(lib, rx, stream) == expected, stream.hex()
        assert {k: getattr(rx, k) for k in COUNTERS} == {k: getattr(decoder, k) for k in COUNTERS}
        assert rx.len == decoder.bytes_pending
        for event in expected:
            seen[event if isinstance(event, str) else "ok"] += 1
    assert min(seen.values()) > 50, seen  # every outcome was exercised


def test_chunking_does_not_change_what_python_counts(lib):
    """The C receiver takes bytes one at a time; the Python one any chunks: same totals."""
    rng = random.Random(5)
    stream = b"".join(random_stream(rng) for _ in range(200))
    rx, whole, chunked = CReceiver(), sp.FrameDecoder(), sp.FrameDecoder()
    lib.vgc_receiver_init(ctypes.byref(rx))
    c_frames = [e for e in c_events(lib, rx, stream) if isinstance(e, tuple)]
    assert [("ok", *f) for f in whole.feed(stream)] == c_frames
    got, i = [], 0
    while i < len(stream):
        n = rng.randrange(1, 300)
        got += chunked.feed(stream[i : i + n])
        i += n
    assert [("ok", *f) for f in got] == c_frames
    for decoder in (whole, chunked):
        assert {k: getattr(rx, k) for k in COUNTERS} == {k: getattr(decoder, k) for k in COUNTERS}
