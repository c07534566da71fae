"""The C board firmware (firmware/): built once per session with ``make -C firmware host``
(make rebuilds what is stale, so a changed C file is always what is tested), its core
loaded with ctypes (``libvgcboard.so``), and the ``vgc-board`` program run on its pty.

The ctypes structures mirror firmware/include/vgc_protocol.h; their sizes are checked
against the library's own sizeof, so a layout that drifts fails loudly.
"""

from __future__ import annotations

import ctypes
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests.processes import end_process, first_line

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
HOST_BUILD = FIRMWARE / "build" / "host"
BOARD = HOST_BUILD / "vgc-board"
LIBRARY = HOST_BUILD / "libvgcboard.so"

u8, u16, u32, i32, f32 = (ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32, ctypes.c_int32,
                          ctypes.c_float)  # fmt: skip


class CHello(ctypes.Structure):
    _fields_ = [("protocol_version", u8), ("watchdog_ms", u16)]


class CSixF32(ctypes.Structure):
    _fields_ = [("values", f32 * 6)]


class CHelloAck(ctypes.Structure):
    _fields_ = [("protocol_version", u8), ("motors", u8), ("capabilities", u16),
                ("counts_per_m", u32), ("rod_zero_m", f32 * 6), ("watchdog_ms", u16),
                ("voltage_limit_v", f32), ("firmware", u8 * 16)]  # fmt: skip


class CTelemetry(ctypes.Structure):
    _fields_ = [("board_time_us", u32), ("ack_seq", u16), ("counts", i32 * 6),
                ("tip_m", f32 * 3), ("tip_time_us", u32), ("status", u16)]  # fmt: skip


class CFault(ctypes.Structure):
    _fields_ = [("code", u16), ("text_len", u8), ("text", u8 * 64)]


class CAck(ctypes.Structure):
    _fields_ = [("acked_seq", u16), ("acked_type", u8)]


class CBody(ctypes.Union):
    _fields_ = [("hello", CHello), ("set_voltages", CSixF32), ("set_rod_setpoints", CSixF32),
                ("hello_ack", CHelloAck), ("telemetry", CTelemetry), ("fault", CFault),
                ("ack", CAck)]  # fmt: skip


class CMessage(ctypes.Structure):
    _fields_ = [("type", u8), ("seq", u16), ("u", CBody)]


class CReceiver(ctypes.Structure):
    _fields_ = [("buf", u8 * 135), ("len", u16), ("overlong", u8), ("frames_ok", u32),
                ("crc_errors", u32), ("framing_errors", u32), ("bytes_discarded", u32),
                ("bytes_received", u32)]  # fmt: skip


# Results (enum vgc_result and the receiver's extra two)
VGC_OK, VGC_ERR_COBS, VGC_ERR_CRC, VGC_ERR_FIELD, VGC_ERR_SPACE = 0, -1, -3, -7, -9
VGC_RX_PENDING, VGC_RX_IDLE = 1, 2

_P = ctypes.POINTER


def _declare(lib: ctypes.CDLL) -> None:
    buf = ctypes.c_char_p
    size = ctypes.c_size_t
    for name, restype, argtypes in (
        ("vgc_crc16", u16, [buf, size]),
        ("vgc_cobs_encode", i32, [buf, size, ctypes.c_void_p, size]),
        ("vgc_cobs_decode", i32, [buf, size, ctypes.c_void_p, size]),
        ("vgc_encode_frame", i32, [_P(CMessage), ctypes.c_void_p, size]),
        ("vgc_decode_frame", ctypes.c_int, [buf, size, _P(CMessage)]),
        ("vgc_decode_raw", ctypes.c_int, [buf, size, _P(CMessage)]),
        ("vgc_receiver_init", None, [_P(CReceiver)]),
        ("vgc_receiver_push", ctypes.c_int, [_P(CReceiver), u8, _P(CMessage)]),
        ("vgc_message_size", size, []),
        ("vgc_receiver_size", size, []),
    ):
        function = getattr(lib, name)
        function.restype = restype
        function.argtypes = argtypes


def build_firmware() -> None:
    """``make -C firmware host``: builds what is missing or stale (a no-op otherwise)."""
    try:
        done = subprocess.run(["make", "-C", str(FIRMWARE), "host"], capture_output=True,
                              text=True, timeout=300)  # fmt: skip
    except FileNotFoundError:
        pytest.fail("make is not installed: the firmware tests build firmware/ with make and "
                    "a C compiler (Debian: apt-get install make gcc)")  # fmt: skip
    if done.returncode != 0:
        pytest.fail(f"make -C firmware host failed:\n{done.stdout}\n{done.stderr}")


@pytest.fixture(scope="session")
def firmware_built() -> None:
    build_firmware()


@pytest.fixture(scope="session")
def lib(firmware_built: None) -> ctypes.CDLL:
    library = ctypes.CDLL(str(LIBRARY))
    _declare(library)
    assert library.vgc_message_size() == ctypes.sizeof(CMessage), "vgc_message_t layout"
    assert library.vgc_receiver_size() == ctypes.sizeof(CReceiver), "vgc_receiver_t layout"
    return library


@contextmanager
def board_process(*args: str) -> Iterator[tuple[str, subprocess.Popen]]:
    """``vgc-board ARGS`` running: (its pty path, the process). Terminated and waited for
    on the way out, its pipes closed (pytest turns leaked resources into errors)."""
    proc = subprocess.Popen([str(BOARD), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        yield first_line(proc, 10.0, "vgc-board printed no path"), proc
    finally:
        end_process(proc)
