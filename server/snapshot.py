"""Serving a file as one consistent snapshot of its bytes (recording downloads).

The file is opened once (links refused, see ``vgc_core.recording.names``), its size is
taken from the open descriptor, and exactly that many bytes are sent from that
descriptor with ``os.pread``. A deletion or a rename over the name after the open
changes nothing (the descriptor still holds the old file) and a file that grows is sent
as it was when opened, so the body always matches its Content-Length. Only another
program cutting the file short in place could take bytes away: then the transfer ends
early (a client sees it incomplete) rather than being padded with wrong bytes.

One byte range (``Range: bytes=a-b``) is honoured, so viewers can read a large file in
parts; anything else in a Range header is ignored and the whole file is sent.
"""

from __future__ import annotations

import os
import re
import threading
from collections.abc import Iterator
from typing import BinaryIO

from fastapi.responses import JSONResponse, Response, StreamingResponse
from starlette.background import BackgroundTask

__all__ = ["Snapshot", "snapshot_response"]

CHUNK_BYTES = 256 * 1024
_RANGE = re.compile(r"^bytes=(\d*)-(\d*)$")


class Snapshot:
    """The bytes of one open file as it was when opened; closes it once."""

    def __init__(self, file: BinaryIO, size: int) -> None:
        self._file = file
        self.size = size
        self._lock = threading.Lock()

    def chunks(self, start: int, stop: int) -> Iterator[bytes]:
        """Bytes [start, stop) in chunks; the file is closed when they are all sent."""
        try:
            pos = start
            while pos < stop:
                block = os.pread(self._file.fileno(), min(CHUNK_BYTES, stop - pos), pos)
                if not block:
                    return  # cut short in place by someone else: end, never pad
                yield block
                pos += len(block)
        finally:
            self.close()

    def close(self) -> None:
        """Close the file (safe to call more than once, from any thread)."""
        with self._lock:
            if not self._file.closed:
                self._file.close()


def byte_range(header: str | None, size: int) -> tuple[int, int] | None:
    """[start, stop) of a single satisfiable ``Range: bytes=...``; None to send the
    whole file (no header, or one we do not serve); ValueError if unsatisfiable."""
    match = _RANGE.match(header.strip()) if header else None
    if match is None:
        return None
    first, last = match.groups()
    if not first and not last:
        return None
    if not first:  # the last N bytes
        n = int(last)
        if n == 0:
            raise ValueError("an empty suffix range")
        return max(0, size - n), size
    start = int(first)
    stop = min(size, int(last) + 1) if last else size
    if start >= size or stop <= start:
        raise ValueError("the range starts beyond the end")
    return start, stop


def snapshot_response(
    snapshot: Snapshot, filename: str, range_header: str | None = None
) -> Response:
    """A 200 (or 206) response streaming the snapshot, or 416 for a bad range."""
    headers = {
        "Content-Disposition": f'attachment; filename="{filename}"',
        "Accept-Ranges": "bytes",
    }
    try:
        part = byte_range(range_header, snapshot.size)
    except ValueError as err:
        snapshot.close()
        headers["Content-Range"] = f"bytes */{snapshot.size}"
        body = {"error": "range_not_satisfiable",
                "message": f"{filename} has {snapshot.size} bytes: {err}"}  # fmt: skip
        return JSONResponse(body, status_code=416, headers=headers)
    start, stop = part or (0, snapshot.size)
    headers["Content-Length"] = str(stop - start)
    if part is not None:
        headers["Content-Range"] = f"bytes {start}-{stop - 1}/{snapshot.size}"
    return StreamingResponse(
        snapshot.chunks(start, stop),
        status_code=206 if part is not None else 200,
        media_type="application/octet-stream",
        headers=headers,
        background=BackgroundTask(snapshot.close),
    )
