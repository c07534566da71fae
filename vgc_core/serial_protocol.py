"""The wire protocol between the host and the motor-controller board, version 1.

The board drives six DC motors with encoders (the rods) and reads an electromagnetic
tip tracker. This module is the protocol and nothing else: bytes in, bytes out. It
opens no port and imports nothing outside the standard library, so the serial backend,
a board emulator and the tests all share one definition, and importing ``vgc_core``
never loads pyserial. The document a firmware engineer implements the board from is
``docs/serial-protocol.md``; the two must say the same thing.

Design, in the convention of ODrive, Dynamixel 2.0 and MAVLink: an explicit frame
delimiter (COBS + 0x00) so a receiver resynchronises after any noise, a CRC-16 on every
frame, a sequence number per sender so lost frames are counted, and a watchdog on the
board so a dead host stops the motors.

Raw frame (before COBS), little-endian::

    version u8 (=1) | type u8 | seq u16 | payload (0..MAX_PAYLOAD bytes) | crc u16

with ``crc`` = CRC-16/CCITT-FALSE over version..payload.
"""

from __future__ import annotations

import binascii
import contextlib
import math
import numbers
import operator
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar, SupportsIndex, TypeAlias, cast

__all__ = [
    "PROTOCOL_VERSION",
    "MAX_PAYLOAD",
    "HEADER_SIZE",
    "CRC_SIZE",
    "MIN_FRAME",
    "MAX_FRAME",
    "MAX_ENCODED_FRAME",
    "MOTORS",
    "FIRMWARE_SIZE",
    "MAX_FAULT_TEXT",
    "DEFAULT_WATCHDOG_MS",
    "TYPE_HELLO",
    "TYPE_SET_VOLTAGES",
    "TYPE_SET_ROD_SETPOINTS",
    "TYPE_HEARTBEAT",
    "TYPE_CLEAR_FAULT",
    "TYPE_HOME",
    "TYPE_HELLO_ACK",
    "TYPE_TELEMETRY",
    "TYPE_FAULT",
    "TYPE_ACK",
    "CAP_VOLTAGE",
    "CAP_SETPOINT",
    "CAP_TRACKER",
    "CAP_HOMING",
    "ST_HOMED",
    "ST_TRACKER_VALID",
    "ST_FAULT",
    "ST_WATCHDOG",
    "ST_OUTPUTS_ON",
    "FaultCode",
    "FrameError",
    "CrcError",
    "Hello",
    "SetVoltages",
    "SetRodSetpoints",
    "Heartbeat",
    "ClearFault",
    "Home",
    "HelloAck",
    "Telemetry",
    "Fault",
    "Ack",
    "Message",
    "MESSAGE_TYPES",
    "crc16_ccitt_false",
    "cobs_encode",
    "cobs_decode",
    "encode_frame",
    "decode_frame",
    "FrameDecoder",
    "SeqCounter",
    "rod_lengths",
    "counts_for",
]

# -- sizes ------------------------------------------------------------------------------

PROTOCOL_VERSION = 1
"""The message set and frame layout of this module; also the frame's version byte."""
MAX_PAYLOAD = 128
"""Largest payload any frame may carry (the messages of version 1 use at most 66)."""
HEADER_SIZE = 4
CRC_SIZE = 2
MIN_FRAME = HEADER_SIZE + CRC_SIZE
"""Shortest raw frame: header and CRC around an empty payload."""
MAX_FRAME = HEADER_SIZE + MAX_PAYLOAD + CRC_SIZE
"""Longest raw frame (134 bytes)."""
MAX_ENCODED_FRAME = MAX_FRAME + MAX_FRAME // 254 + 1
"""Longest COBS encoding of a raw frame, delimiter excluded (135 bytes): a receiver
never needs to buffer more than this, so anything longer is noise and is dropped."""
MOTORS = 6
"""Slots in every per-motor array on the wire (volts, setpoints, counts, rod zeros)."""
FIRMWARE_SIZE = 16
"""Bytes of the NUL-padded ASCII firmware field of HelloAck."""
MAX_FAULT_TEXT = 64
"""Most ASCII bytes of a Fault frame's text."""
DEFAULT_WATCHDOG_MS = 50
"""The board's watchdog timeout until a Hello sets another."""

# -- message types ----------------------------------------------------------------------

TYPE_HELLO = 0x01
TYPE_SET_VOLTAGES = 0x02
TYPE_SET_ROD_SETPOINTS = 0x03
TYPE_HEARTBEAT = 0x04
TYPE_CLEAR_FAULT = 0x05
TYPE_HOME = 0x06
TYPE_HELLO_ACK = 0x81
TYPE_TELEMETRY = 0x82
TYPE_FAULT = 0x83
TYPE_ACK = 0x84

# -- bit fields -------------------------------------------------------------------------

CAP_VOLTAGE = 1 << 0
"""The board accepts SetVoltages."""
CAP_SETPOINT = 1 << 1
"""The board accepts SetRodSetpoints (it runs its own rod-length loop)."""
CAP_TRACKER = 1 << 2
"""The board has a tip tracker: Telemetry.tip_m can be valid."""
CAP_HOMING = 1 << 3
"""The board implements Home."""

ST_HOMED = 1 << 0
"""Counts are relative to the rest position: rod lengths can be computed."""
ST_TRACKER_VALID = 1 << 1
"""Telemetry.tip_m and tip_time_us hold a valid tracker sample."""
ST_FAULT = 1 << 2
"""A fault is latched: outputs are zero until ClearFault."""
ST_WATCHDOG = 1 << 3
"""The latched fault is the watchdog."""
ST_OUTPUTS_ON = 1 << 4
"""The motor drivers are enabled and applying the commanded outputs."""


class FaultCode(IntEnum):
    """Why the board latched a fault (Fault.code). Unknown codes mean OTHER."""

    WATCHDOG = 1
    OVER_TRAVEL = 2
    DRIVE = 3
    BAD_FRAMES = 4
    NOT_HOMED = 5
    TRACKER_LOST = 6
    OTHER = 255


class FrameError(ValueError):
    """A frame (or a COBS block) cannot be decoded: the receiver drops it."""


class CrcError(FrameError):
    """A frame's CRC does not match its contents: it was corrupted on the way."""


# -- messages ---------------------------------------------------------------------------
# Plain records in SI units; encode_frame validates them, so a bad value fails where the
# frame is built and never reaches the wire.

Floats6: TypeAlias = tuple[float, float, float, float, float, float]
Ints6: TypeAlias = tuple[int, int, int, int, int, int]
Vec3: TypeAlias = tuple[float, float, float]


@dataclass(frozen=True)
class Hello:
    """Host -> board: open a session. Zeroes the outputs and sets the watchdog timeout."""

    TYPE: ClassVar[int] = TYPE_HELLO
    protocol_version: int = PROTOCOL_VERSION
    watchdog_ms: int = DEFAULT_WATCHDOG_MS


@dataclass(frozen=True)
class SetVoltages:
    """Host -> board: the six motor voltages in V. Feeds the watchdog."""

    TYPE: ClassVar[int] = TYPE_SET_VOLTAGES
    volts: Floats6


@dataclass(frozen=True)
class SetRodSetpoints:
    """Host -> board: six rod lengths in m (CAP_SETPOINT boards only). Feeds the watchdog."""

    TYPE: ClassVar[int] = TYPE_SET_ROD_SETPOINTS
    lengths_m: Floats6


@dataclass(frozen=True)
class Heartbeat:
    """Host -> board: feeds the watchdog without commanding motion (outputs unchanged)."""

    TYPE: ClassVar[int] = TYPE_HEARTBEAT


@dataclass(frozen=True)
class ClearFault:
    """Host -> board: unlatch the fault; outputs stay zero until the next motion command."""

    TYPE: ClassVar[int] = TYPE_CLEAR_FAULT


@dataclass(frozen=True)
class Home:
    """Host -> board: the present encoder counts become the rest position (counts 0)."""

    TYPE: ClassVar[int] = TYPE_HOME


@dataclass(frozen=True)
class HelloAck:
    """Board -> host: the answer to Hello, describing the board and the settings in effect."""

    TYPE: ClassVar[int] = TYPE_HELLO_ACK
    protocol_version: int
    motors: int
    capabilities: int
    counts_per_m: int
    rod_zero_m: Floats6
    watchdog_ms: int
    voltage_limit_v: float
    firmware: str


@dataclass(frozen=True)
class Telemetry:
    """Board -> host: the answer to SetVoltages / SetRodSetpoints; one measurement."""

    TYPE: ClassVar[int] = TYPE_TELEMETRY
    board_time_us: int
    ack_seq: int
    counts: Ints6
    tip_m: Vec3
    tip_time_us: int
    status: int


@dataclass(frozen=True)
class Fault:
    """Board -> host: a fault latched (code, and a short text for the operator)."""

    TYPE: ClassVar[int] = TYPE_FAULT
    code: int
    text: str = ""


@dataclass(frozen=True)
class Ack:
    """Board -> host: the answer to Heartbeat, ClearFault and Home."""

    TYPE: ClassVar[int] = TYPE_ACK
    acked_seq: int
    acked_type: int


Message: TypeAlias = (
    Hello
    | SetVoltages
    | SetRodSetpoints
    | Heartbeat
    | ClearFault
    | Home
    | HelloAck
    | Telemetry
    | Fault
    | Ack
)

MESSAGE_TYPES: dict[int, type] = {
    cls.TYPE: cls
    for cls in (
        Hello,
        SetVoltages,
        SetRodSetpoints,
        Heartbeat,
        ClearFault,
        Home,
        HelloAck,
        Telemetry,
        Fault,
        Ack,
    )
}
"""Type byte -> message class."""

# -- CRC and COBS -----------------------------------------------------------------------


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0.

    ``binascii.crc_hqx`` is exactly this polynomial, unreflected and without a final
    xor, so seeding it with 0xFFFF gives CCITT-FALSE at C speed (the tests check it
    against a bitwise reference and the "123456789" -> 0x29B1 vector).
    """
    return binascii.crc_hqx(bytes(data), 0xFFFF)


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data``: the result has no 0x00 byte, so 0x00 can delimit frames.

    Each block is a code byte n followed by n - 1 non-zero bytes; n < 0xFF means a zero
    followed in the input, n = 0xFF means 254 bytes and no zero. Canonical form: input
    that ends with a full 254-byte block gets no empty trailing block.
    """
    out = bytearray()
    segments = bytes(data).split(b"\x00")
    last = len(segments) - 1
    for k, segment in enumerate(segments):
        start = 0
        while len(segment) - start >= 254:
            out.append(0xFF)
            out += segment[start : start + 254]
            start += 254
        rest = segment[start:]
        if k == last and start > 0 and not rest:
            break
        out.append(len(rest) + 1)
        out += rest
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Invert ``cobs_encode``; raises FrameError on anything no encoder could produce.

    Malformed: empty input (the encoding of b"" is b"\\x01"), a 0x00 byte anywhere, or
    a block that runs past the end. A redundant empty block after a final 0xFF block is
    accepted, since some other encoders emit it.
    """
    data = bytes(data)
    n = len(data)
    if n == 0:
        raise FrameError("empty COBS data (the encoding of b'' is b'\\x01')")
    out = bytearray()
    i = 0
    while i < n:
        code = data[i]
        if code == 0:
            raise FrameError(f"COBS data has a 0x00 byte at offset {i}")
        end = i + code
        if end > n:
            raise FrameError(
                f"COBS block at offset {i} needs {code - 1} bytes, only {n - i - 1} remain"
            )
        block = data[i + 1 : end]
        if 0 in block:
            raise FrameError(f"COBS data has a 0x00 byte at offset {i + 1 + block.index(0)}")
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


# -- field validation (encode side) -----------------------------------------------------

_F32 = struct.Struct("<f")


def _integer(where: str, value: object) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{where} = {value!r} is a bool; an integer is expected")
    try:
        # int and numpy integers, not floats (any other object: TypeError, caught below)
        return operator.index(cast(SupportsIndex, value))
    except TypeError:
        raise ValueError(f"{where} = {value!r} is not an integer") from None


def _uint(where: str, value: object, bits: int, low: int = 0) -> int:
    n = _integer(where, value)
    high = (1 << bits) - 1
    if not low <= n <= high:
        raise ValueError(f"{where} = {n} is outside {low}..{high} (u{bits})")
    return n


def _i32(where: str, value: object) -> int:
    n = _integer(where, value)
    if not -(1 << 31) <= n < (1 << 31):
        raise ValueError(f"{where} = {n} is outside i32 ({-(1 << 31)}..{(1 << 31) - 1})")
    return n


def _f32(where: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{where} = {value!r} is not a real number")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{where} = {x!r} is not finite: nan and inf cannot be encoded")
    try:
        _F32.pack(x)
    except OverflowError:
        raise ValueError(f"{where} = {x!r} is outside the f32 range (about 3.4e38)") from None
    return x


def _array(where: str, values: object, n: int, item: Callable[[str, object], object]) -> list:
    if isinstance(values, str | bytes):
        raise ValueError(f"{where} = {values!r} is not a sequence of {n} numbers")
    if not isinstance(values, Sequence):
        try:
            values = list(values)  # type: ignore[call-overload]  # numpy arrays, iterators
        except TypeError:
            raise ValueError(f"{where} = {values!r} is not a sequence of {n} values") from None
    if len(values) != n:
        raise ValueError(f"{where} has {len(values)} values; exactly {n} are expected")
    return [item(f"{where}[{i}]", v) for i, v in enumerate(values)]


def _ascii(where: str, text: object, size: int) -> bytes:
    if not isinstance(text, str):
        raise ValueError(f"{where} = {text!r} is not a str")
    try:
        raw = text.encode("ascii")
    except UnicodeEncodeError:
        raise ValueError(f"{where} = {text!r} is not ASCII") from None
    if b"\x00" in raw:
        raise ValueError(f"{where} = {text!r} contains NUL, which ends the string on the wire")
    if len(raw) > size:
        raise ValueError(f"{where} = {text!r} is {len(raw)} bytes; at most {size} fit")
    return raw


# -- payloads ---------------------------------------------------------------------------

_HEADER = struct.Struct("<BBH")
_CRC = struct.Struct("<H")
_HELLO = struct.Struct("<BH")
_SIX_F32 = struct.Struct("<6f")
_HELLO_ACK = struct.Struct("<BBHI6fHf16s")
_TELEMETRY = struct.Struct("<IH6i3fIH")
_FAULT_CODE = struct.Struct("<H")
_ACK = struct.Struct("<HB")


def _encode_payload(message: Message) -> bytes:
    """The payload bytes of ``message``, every field checked against its wire range."""
    name = type(message).__name__
    match message:
        case Hello():
            return _HELLO.pack(
                _uint(f"{name}.protocol_version", message.protocol_version, 8),
                _uint(f"{name}.watchdog_ms", message.watchdog_ms, 16, low=1),
            )
        case SetVoltages():
            return _SIX_F32.pack(*_array(f"{name}.volts", message.volts, MOTORS, _f32))
        case SetRodSetpoints():
            return _SIX_F32.pack(*_array(f"{name}.lengths_m", message.lengths_m, MOTORS, _f32))
        case Heartbeat() | ClearFault() | Home():
            return b""
        case HelloAck():
            return _HELLO_ACK.pack(
                _uint(f"{name}.protocol_version", message.protocol_version, 8),
                _uint(f"{name}.motors", message.motors, 8),
                _uint(f"{name}.capabilities", message.capabilities, 16),
                _uint(f"{name}.counts_per_m", message.counts_per_m, 32, low=1),
                *_array(f"{name}.rod_zero_m", message.rod_zero_m, MOTORS, _f32),
                _uint(f"{name}.watchdog_ms", message.watchdog_ms, 16, low=1),
                _f32(f"{name}.voltage_limit_v", message.voltage_limit_v),
                _ascii(f"{name}.firmware", message.firmware, FIRMWARE_SIZE),  # struct pads NUL
            )
        case Telemetry():
            return _TELEMETRY.pack(
                _uint(f"{name}.board_time_us", message.board_time_us, 32),
                _uint(f"{name}.ack_seq", message.ack_seq, 16),
                *_array(f"{name}.counts", message.counts, MOTORS, _i32),
                *_array(f"{name}.tip_m", message.tip_m, 3, _f32),
                _uint(f"{name}.tip_time_us", message.tip_time_us, 32),
                _uint(f"{name}.status", message.status, 16),
            )
        case Fault():
            return _FAULT_CODE.pack(_uint(f"{name}.code", message.code, 16)) + _ascii(
                f"{name}.text", message.text, MAX_FAULT_TEXT
            )
        case Ack():
            return _ACK.pack(
                _uint(f"{name}.acked_seq", message.acked_seq, 16),
                _uint(f"{name}.acked_type", message.acked_type, 8),
            )
    raise ValueError(f"{message!r} is not a protocol message (one of {_names()})")


def _names() -> str:
    return ", ".join(cls.__name__ for cls in MESSAGE_TYPES.values())


def _unpack(layout: struct.Struct, payload: bytes, name: str) -> tuple:
    if len(payload) != layout.size:
        raise FrameError(f"{name} payload is {len(payload)} bytes; it must be {layout.size}")
    return layout.unpack(payload)


def _finite(name: str, values: Sequence[float]) -> tuple[float, ...]:
    """Reject non-finite floats on decode too: a valid frame is one encode_frame can make."""
    for x in values:
        if not math.isfinite(x):
            raise FrameError(f"{name} carries a non-finite float ({x!r})")
    return tuple(values)


def _text(raw: bytes) -> str:
    """Wire text up to its first NUL. Lenient (bad bytes become U+FFFD) so that a typo
    in firmware text never costs the host a fault frame or a board description."""
    return raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")


def _decode_payload(type_id: int, payload: bytes) -> Message:
    if type_id == TYPE_HELLO:
        version, watchdog_ms = _unpack(_HELLO, payload, "Hello")
        if watchdog_ms == 0:
            raise FrameError("Hello.watchdog_ms is 0; the watchdog cannot be disabled")
        return Hello(version, watchdog_ms)
    if type_id == TYPE_SET_VOLTAGES:
        values = _unpack(_SIX_F32, payload, "SetVoltages")
        return SetVoltages(_finite("SetVoltages.volts", values))  # type: ignore[arg-type]
    if type_id == TYPE_SET_ROD_SETPOINTS:
        lengths = _finite(
            "SetRodSetpoints.lengths_m", _unpack(_SIX_F32, payload, "SetRodSetpoints")
        )
        return SetRodSetpoints(lengths)  # type: ignore[arg-type]
    if type_id in (TYPE_HEARTBEAT, TYPE_CLEAR_FAULT, TYPE_HOME):
        cls = MESSAGE_TYPES[type_id]
        if payload:
            raise FrameError(f"{cls.__name__} payload is {len(payload)} bytes; it must be 0")
        return cls()
    if type_id == TYPE_HELLO_ACK:
        f = _unpack(_HELLO_ACK, payload, "HelloAck")
        if f[10] == 0:
            raise FrameError("HelloAck.watchdog_ms is 0; the watchdog cannot be disabled")
        if f[3] == 0:
            raise FrameError("HelloAck.counts_per_m is 0; rod lengths would be undefined")
        return HelloAck(
            protocol_version=f[0],
            motors=f[1],
            capabilities=f[2],
            counts_per_m=f[3],
            rod_zero_m=_finite("HelloAck.rod_zero_m", f[4:10]),  # type: ignore[arg-type]
            watchdog_ms=f[10],
            voltage_limit_v=_finite("HelloAck.voltage_limit_v", f[11:12])[0],
            firmware=_text(f[12]),
        )
    if type_id == TYPE_TELEMETRY:
        f = _unpack(_TELEMETRY, payload, "Telemetry")
        return Telemetry(
            board_time_us=f[0],
            ack_seq=f[1],
            counts=tuple(f[2:8]),
            tip_m=_finite("Telemetry.tip_m", f[8:11]),  # type: ignore[arg-type]
            tip_time_us=f[11],
            status=f[12],
        )
    if type_id == TYPE_FAULT:
        if not _FAULT_CODE.size <= len(payload) <= _FAULT_CODE.size + MAX_FAULT_TEXT:
            raise FrameError(
                f"Fault payload is {len(payload)} bytes; it must be 2..{2 + MAX_FAULT_TEXT}"
            )
        (code,) = _FAULT_CODE.unpack_from(payload)
        with contextlib.suppress(ValueError):
            code = FaultCode(code)  # the enum when known; other codes stay plain ints
        return Fault(code, _text(payload[_FAULT_CODE.size :]))
    if type_id == TYPE_ACK:
        acked_seq, acked_type = _unpack(_ACK, payload, "Ack")
        return Ack(acked_seq, acked_type)
    raise FrameError(f"unknown message type 0x{type_id:02X}")


# -- frames -----------------------------------------------------------------------------


def encode_frame(message: Message, seq: int) -> bytes:
    """One frame on the wire: COBS(version, type, seq, payload, crc) + b"\\x00".

    Raises ValueError, naming the field, for anything the wire cannot carry: an integer
    outside its field (a count outside i32, a seq outside u16, ...), a non-finite or
    out-of-f32-range float, an array of the wrong length, a non-ASCII or too long string.
    """
    seq = _uint("seq", seq, 16)
    payload = _encode_payload(message)
    if len(payload) > MAX_PAYLOAD:  # unreachable for version 1 messages; kept as the rule
        raise ValueError(f"payload is {len(payload)} bytes; at most {MAX_PAYLOAD} fit")
    body = _HEADER.pack(PROTOCOL_VERSION, message.TYPE, seq) + payload
    raw = body + _CRC.pack(crc16_ccitt_false(body))
    return cobs_encode(raw) + b"\x00"


def _decode_raw(raw: bytes) -> tuple[int, Message]:
    """(seq, message) of one raw frame; CrcError before any field is trusted."""
    if not MIN_FRAME <= len(raw) <= MAX_FRAME:
        raise FrameError(f"frame is {len(raw)} bytes; it must be {MIN_FRAME}..{MAX_FRAME}")
    (crc,) = _CRC.unpack_from(raw, len(raw) - CRC_SIZE)
    body = raw[:-CRC_SIZE]
    actual = crc16_ccitt_false(body)
    if actual != crc:
        raise CrcError(f"CRC is 0x{crc:04X}; the contents give 0x{actual:04X}")
    version, type_id, seq = _HEADER.unpack_from(body)
    if version != PROTOCOL_VERSION:
        raise FrameError(f"frame version is {version}; this receiver speaks {PROTOCOL_VERSION}")
    return seq, _decode_payload(type_id, body[HEADER_SIZE:])


def decode_frame(frame: bytes) -> tuple[int, Message]:
    """(seq, message) of one encoded frame, with or without its trailing 0x00.

    For one frame in hand (tests, tools); a byte stream goes through FrameDecoder.
    Raises CrcError or FrameError.
    """
    frame = bytes(frame)
    if frame.endswith(b"\x00"):
        frame = frame[:-1]
    return _decode_raw(cobs_decode(frame))


class FrameDecoder:
    """Turns a byte stream into (seq, message) pairs, whatever the stream holds.

    ``feed`` never raises on any bytes: a link delivers noise, and one bad frame must
    cost exactly that frame. Every 0x00 ends a frame; an empty frame (0x00 right after
    0x00 or at the start) is idle fill and counts as nothing. Each non-empty frame is
    counted once: ``frames_ok``, ``crc_errors`` or ``framing_errors`` (bad COBS, too
    short or too long, wrong version, unknown type, wrong payload length for the type,
    a malformed field). ``bytes_discarded`` counts the bytes of rejected frames,
    delimiter included. At most MAX_ENCODED_FRAME bytes are ever buffered: a longer
    frame is dropped as it arrives and counted when its 0x00 comes.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self._overlong = False
        self.frames_ok = 0
        self.crc_errors = 0
        self.framing_errors = 0
        self.bytes_discarded = 0
        self.bytes_received = 0

    @property
    def bytes_pending(self) -> int:
        """Bytes of an unfinished frame held until its 0x00 arrives."""
        return len(self._buffer)

    def reset(self) -> None:
        """Forget any partial frame (after reopening a port); counters are kept."""
        self.bytes_discarded += len(self._buffer)
        self._buffer.clear()
        self._overlong = False

    def feed(self, data: bytes) -> list[tuple[int, Message]]:
        """(seq, message) of each good frame completed by ``data``, in order."""
        data = bytes(data)
        self.bytes_received += len(data)
        out: list[tuple[int, Message]] = []
        start = 0
        while start < len(data):
            end = data.find(0, start)
            if end < 0:
                self._hold(data[start:])
                break
            self._hold(data[start:end])
            if self._overlong:
                self._overlong = False
                self.framing_errors += 1
                self.bytes_discarded += 1
            elif self._buffer:
                frame = bytes(self._buffer)
                self._buffer.clear()
                decoded = self._decode(frame)
                if decoded is not None:
                    out.append(decoded)
            start = end + 1
        return out

    def _hold(self, chunk: bytes) -> None:
        """Buffer part of a frame, or drop it once the frame is too long to be valid."""
        if self._overlong:
            self.bytes_discarded += len(chunk)
        elif len(self._buffer) + len(chunk) > MAX_ENCODED_FRAME:
            self.bytes_discarded += len(self._buffer) + len(chunk)
            self._buffer.clear()
            self._overlong = True
        else:
            self._buffer += chunk

    def _decode(self, frame: bytes) -> tuple[int, Message] | None:
        try:
            decoded = _decode_raw(cobs_decode(frame))
        except CrcError:
            self.crc_errors += 1
        except (ValueError, struct.error):  # FrameError, or a bug that must not escape
            self.framing_errors += 1
        else:
            self.frames_ok += 1
            return decoded
        self.bytes_discarded += len(frame) + 1
        return None


class SeqCounter:
    """Counts the frames lost between consecutive sequence numbers of one sender.

    Each sender numbers its frames 0, 1, ..., 65535, 0, ...; so the frames skipped
    before ``seq`` are (seq - previous - 1) mod 65536. A repeated seq therefore counts
    as 65535 lost: on a serial link it only happens when the sender restarted, which
    the host must treat as a broken session anyway.
    """

    def __init__(self) -> None:
        self.last: int | None = None
        self.frames = 0
        self.gaps_total = 0  # frames skipped in all, summed over every update

    def update(self, seq: int) -> int:
        """Frames skipped since the previous seq (0 when consecutive or on the first call)."""
        seq = _uint("seq", seq, 16)
        skipped = 0 if self.last is None else (seq - self.last - 1) & 0xFFFF
        self.last = seq
        self.frames += 1
        self.gaps_total += skipped
        return skipped

    def reset(self) -> None:
        """Start over (a new session): the next update is a first call again."""
        self.last = None
        self.frames = 0
        self.gaps_total = 0


# -- units ------------------------------------------------------------------------------


def _check_scale(counts_per_m: int, n: int, rod_zero_m: Sequence[float]) -> None:
    if isinstance(counts_per_m, bool) or not isinstance(counts_per_m, numbers.Real):
        raise ValueError(f"counts_per_m = {counts_per_m!r} is not a number")
    if not counts_per_m > 0 or not math.isfinite(counts_per_m):
        raise ValueError(f"counts_per_m = {counts_per_m!r} must be positive and finite")
    if n != len(rod_zero_m):
        raise ValueError(f"{n} values but {len(rod_zero_m)} rod zeros; they must match")


def rod_lengths(
    counts: Sequence[int], counts_per_m: int, rod_zero_m: Sequence[float]
) -> tuple[float, ...]:
    """Rod lengths in m: rod_zero_m[j] + counts[j] / counts_per_m (from HelloAck)."""
    _check_scale(counts_per_m, len(counts), rod_zero_m)
    return tuple(float(z) + c / counts_per_m for c, z in zip(counts, rod_zero_m, strict=True))


def counts_for(
    lengths: Sequence[float], counts_per_m: int, rod_zero_m: Sequence[float]
) -> tuple[int, ...]:
    """Encoder counts of rod lengths in m, rounded to the nearest count (the inverse of
    ``rod_lengths``). Raises ValueError for a non-finite length or one beyond i32."""
    _check_scale(counts_per_m, len(lengths), rod_zero_m)
    out = []
    for j, (length, zero) in enumerate(zip(lengths, rod_zero_m, strict=True)):
        x = (float(length) - float(zero)) * counts_per_m
        if not math.isfinite(x):
            raise ValueError(f"lengths[{j}] = {length!r} gives a non-finite count")
        out.append(_i32(f"counts for lengths[{j}]", round(x)))
    return tuple(out)
