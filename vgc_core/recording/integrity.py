"""Is a closed recording still the file that was written? Its CRCs say so.

An MCAP file carries a CRC of its summary section (in the footer) and, when written
with data CRCs as vgc-lab writes them, one of its whole data section (in the DataEnd
record). Together they cover every byte, so a flipped bit anywhere is found without
decompressing anything: the summary's CRC on every open (it is small), the data
section's only when asked (``Recording.open(..., verify=True)``, which the listing
uses) and only for files up to ``CRC_CHECK_MAX_BYTES``, since it reads the whole file:
damage in a larger file is found when its chunks (which have CRCs of their own) or its
attachments (likewise) are read. Results are remembered per file version (device,
inode, size, mtime, ctime), so a server's listing reads each unchanged file once.

Everything here reads with ``os.pread`` on the descriptor the reader opened, so the
checks see the same file as the reads that follow, whatever happens to its name.
"""

from __future__ import annotations

import os
import struct
import threading
import zlib
from collections.abc import Callable
from dataclasses import dataclass

from mcap.opcode import Opcode

__all__ = [
    "MAGIC", "CRC_CHECK_MAX_BYTES", "Footer", "read_footer", "summary_problem", "data_problem",
    "remembered",
]  # fmt: skip

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_BYTES = 1 + 8 + 8 + 8 + 4
"""Opcode, length, summary_start, summary_offset_start, summary_crc."""
_TAIL_BYTES = _FOOTER_BYTES + len(MAGIC)
_DATA_END_BYTES = 1 + 8 + 4
_BLOCK = 1 << 20
_REMEMBERED = 4096
CRC_CHECK_MAX_BYTES = 64 * 2**20
"""Largest file whose data CRC is checked (about two minutes of a 1 kHz trial; reading
it costs well under a second from the page cache)."""


@dataclass(frozen=True)
class Footer:
    summary_start: int
    summary_crc: int


def read_footer(fd: int, size: int) -> Footer | None:
    """The footer of a file whose writer finished, or None (it did not, or the end
    of the file is damaged)."""
    if size < len(MAGIC) + _TAIL_BYTES:
        return None
    tail = os.pread(fd, _TAIL_BYTES, size - _TAIL_BYTES)
    if len(tail) != _TAIL_BYTES or tail[-len(MAGIC) :] != MAGIC or tail[0] != Opcode.FOOTER:
        return None
    length, start, _offsets, crc = struct.unpack_from("<QQQI", tail, 1)
    return Footer(start, crc) if length == _FOOTER_BYTES - 9 else None


def _crc(fd: int, start: int, stop: int, crc: int = 0) -> int | None:
    """CRC-32 of bytes [start, stop), or None if the file is shorter than that."""
    pos = start
    while pos < stop:
        block = os.pread(fd, min(_BLOCK, stop - pos), pos)
        if not block:
            return None
        crc = zlib.crc32(block, crc)
        pos += len(block)
    return crc


def summary_problem(fd: int, size: int, footer: Footer) -> str | None:
    """What is wrong with the summary section, or None (also when it has no CRC)."""
    if not len(MAGIC) + _DATA_END_BYTES <= footer.summary_start <= size - _TAIL_BYTES:
        return "its footer points outside the file"
    if footer.summary_crc == 0:
        return None
    stop = size - len(MAGIC) - 4  # up to the footer's summary_crc field
    if _crc(fd, footer.summary_start, stop) != footer.summary_crc:
        return "its summary section is damaged (CRC mismatch)"
    return None


def data_problem(fd: int, footer: Footer, check_crc: bool = True) -> str | None:
    """What is wrong with the data section, or None (also when it has no CRC: files
    written before vgc-lab wrote data CRCs). Without ``check_crc`` only its end is
    looked at."""
    end_at = footer.summary_start - _DATA_END_BYTES
    record = os.pread(fd, _DATA_END_BYTES, end_at)
    if (
        len(record) != _DATA_END_BYTES
        or record[0] != Opcode.DATA_END
        or struct.unpack_from("<Q", record, 1)[0] != 4
    ):
        return "its data section does not end where its summary says"
    (stored,) = struct.unpack_from("<I", record, 9)
    if stored == 0 or not check_crc:
        return None
    crc = _crc(fd, 0, end_at)
    # Writers differ on whether the DataEnd opcode and length are covered.
    if crc is not None and stored in (crc, zlib.crc32(record[:9], crc)):
        return None
    return "its data fails the CRC check: the file was damaged or changed after it was written"


_cache: dict[tuple, tuple[str, ...]] = {}
_lock = threading.Lock()


def remembered(st: os.stat_result, check: Callable[[], list[str]], how: object = None) -> list[str]:
    """``check()`` for this version of a file, computed once per version (and per
    ``how``, whatever changes what ``check`` does)."""
    key = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns, how)
    with _lock:
        if key in _cache:
            return list(_cache[key])
    found = tuple(check())
    with _lock:
        if len(_cache) >= _REMEMBERED:
            _cache.pop(next(iter(_cache)))
        _cache[key] = found
    return list(found)
