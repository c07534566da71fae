"""Reading recordings: summaries, indexed time-range reads, numpy arrays, recovery.

A complete file is read through its MCAP summary and indexes (``mcap``'s seeking
reader), so opening and seeking cost the same for a short or a 30-minute trial. A file
without a summary (the writer was killed) or with damage is read by a linear scan of
its records that keeps every complete, intact chunk and skips a damaged one; such a
recording is marked ``incomplete`` and says where and why. ``recover`` rewrites what
can be read into a new, fully indexed file and never touches the original.
"""

from __future__ import annotations

import io
import json
import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import orjson
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from ..backends.base import SampleBlock
from ..errors import NotARecording
from . import format as fmt

__all__ = ["Recording", "RecordingSummary", "list_recordings", "recover"]

MAGIC = b"\x89MCAP0\r\n"
_STATE_VECTORS = {
    "x_desired": 3, "x_actual": 3, "rods_desired": 6, "rods_actual": 6, "voltage": 6,
    "config": 4, "lambda": 3,
}  # fmt: skip
_STATE_SCALARS = ("t", "lambda_norm", "kp", "ki", "kd", "S")


@dataclass(frozen=True)
class RecordingSummary:
    """What `vgc recordings ls` shows of one file."""

    name: str
    path: str
    start_time: str
    duration_s: float | None
    backend: str
    controller: str
    path_kind: str
    mean_S: float | None
    status: str
    """completed, stopped, aborted, or incomplete (no clean end was written)."""
    steps: int | None
    size_bytes: int
    problem: str | None = None
    """For incomplete or damaged files: what was found."""

    def to_dict(self) -> dict[str, object]:
        return dict(self.__dict__)


@dataclass
class _Scan:
    """Everything a linear scan found in a file."""

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    footer: bool = False
    problems: list[str] = field(default_factory=list)
    last_log_time: int = 0


def _check_magic(path: Path) -> None:
    try:
        with open(path, "rb") as f:
            start = f.read(len(MAGIC))
    except OSError as err:
        raise NotARecording(f"cannot open {path}: {err.strerror or err}") from err
    if start != MAGIC:
        raise NotARecording(f"{path} is not an MCAP file (it does not start with the MCAP magic)")


def _scan(path: Path, keep_messages: bool = True) -> _Scan:
    """Read every top-level record in order; stop at truncation, skip damaged chunks."""
    scan = _Scan()
    data = path.read_bytes()
    pos = len(MAGIC)
    end = len(data)
    while pos < end:
        if end - pos < 9:
            scan.problems.append(f"the file ends inside a record header at byte {pos}")
            break
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body_start = pos + 9
        if length > end - body_start:
            scan.problems.append(
                f"the file ends inside a record at byte {pos} (the writer was interrupted)"
            )
            break
        body = data[body_start : body_start + length]
        try:
            _take(scan, opcode, body, keep_messages, pos)
        except (McapError, ValueError, struct.error, EOFError, UnicodeDecodeError) as err:
            scan.problems.append(f"damaged record at byte {pos} skipped ({type(err).__name__})")
        pos = body_start + length
        if opcode == Opcode.FOOTER:
            break
    return scan


def _take(scan: _Scan, opcode: int, body: bytes, keep: bool, pos: int) -> None:
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.HEADER:
        scan.header = Header.read(stream)
    elif opcode == Opcode.SCHEMA:
        s = Schema.read(stream)
        scan.schemas[s.id] = s
    elif opcode == Opcode.CHANNEL:
        c = Channel.read(stream)
        scan.channels[c.id] = c
    elif opcode == Opcode.METADATA:
        scan.metadata.append(Metadata.read(stream))
    elif opcode == Opcode.ATTACHMENT:
        scan.attachments.append(Attachment.read(stream))
    elif opcode == Opcode.MESSAGE:
        m = Message.read(stream, len(body))
        scan.last_log_time = max(scan.last_log_time, m.log_time)
        if keep:
            scan.messages.append(m)
    elif opcode == Opcode.CHUNK:
        chunk = Chunk.read(stream)
        try:
            records = breakup_chunk(chunk, validate_crc=True)
        except Exception as err:  # zstd errors have no common base class
            scan.problems.append(f"damaged chunk at byte {pos} skipped ({err.__class__.__name__})")
            return
        for r in records:
            if isinstance(r, Schema):
                scan.schemas[r.id] = r
            elif isinstance(r, Channel):
                scan.channels[r.id] = r
            elif isinstance(r, Message):
                scan.last_log_time = max(scan.last_log_time, r.log_time)
                if keep:
                    scan.messages.append(r)
    elif opcode == Opcode.FOOTER:
        Footer.read(stream)
        scan.footer = True


class Recording:
    """One recording file, complete or not. Use ``Recording.open(path)``."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.metadata: dict[str, str] = {}
        self.end: dict[str, str] | None = None
        self.incomplete = False
        self.problems: list[str] = []
        self._scan: _Scan | None = None
        self._summary = None
        self._topics: dict[str, int] = {}
        self._file = None
        self._reader = None

    def close(self) -> None:
        """Close the file handle kept for indexed reads (also done on garbage collection)."""
        if self._file is not None:
            self._file.close()
            self._file = self._reader = None

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()

    @classmethod
    def open(cls, path: Path | str) -> Recording:
        """Open ``path``; refuses files that are not MCAP, not ours, or too new."""
        rec = cls(Path(path))
        _check_magic(rec.path)
        summary = None
        try:
            f = open(rec.path, "rb")  # noqa: SIM115 - kept open for indexed reads
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            if summary is not None:
                metas = list(reader.iter_metadata())
                rec._file, rec._reader = f, reader
            else:
                f.close()
        except (McapError, ValueError, struct.error, EOFError, OSError):
            f.close()
            summary = None
        if summary is None:
            rec._scan = _scan(rec.path)
            rec.incomplete = True
            rec.problems = rec._scan.problems or ["the file has no summary (it was not closed)"]
            metas = rec._scan.metadata
            rec._topics = {c.topic: c.id for c in rec._scan.channels.values()}
        else:
            rec._summary = summary
            rec._topics = {c.topic: c.id for c in summary.channels.values()}
        for m in metas:
            if m.name == "trial":
                rec.metadata = dict(m.metadata)
            elif m.name == "trial_end":
                rec.end = dict(m.metadata)
        rec._check_ours()
        if rec.end is None:
            rec.incomplete = True
        return rec

    def _check_ours(self) -> None:
        if self.metadata.get("format") != fmt.FORMAT_NAME:
            raise NotARecording(
                f"{self.path} is an MCAP file but not a vgc-lab recording (no 'trial' metadata "
                f"with format {fmt.FORMAT_NAME})"
            )
        version = int(self.metadata.get("format_version", "0"))
        if version > fmt.FORMAT_VERSION:
            raise NotARecording(
                f"{self.path} has recording format {version}; this vgc-lab reads up to "
                f"format {fmt.FORMAT_VERSION}: upgrade vgc-lab"
            )

    # -- what the file says ------------------------------------------------------
    @property
    def status(self) -> str:
        return "incomplete" if self.end is None else self.end.get("status", "incomplete")

    @property
    def rate_hz(self) -> float:
        return float(self.metadata["rate_hz"])

    @property
    def sample_period_s(self) -> float:
        return float(self.metadata.get("sample_period_s", "0.01"))

    def _time_range_ns(self) -> tuple[int, int]:
        if self._summary is not None and self._summary.statistics is not None:
            st = self._summary.statistics
            return st.message_start_time, st.message_end_time
        times = [m.log_time for m in self._scan.messages] if self._scan else []
        return (min(times), max(times)) if times else (0, 0)

    @property
    def duration_s(self) -> float | None:
        if self.end is not None and self.end.get("duration_s"):
            return float(self.end["duration_s"])
        start, stop = self._time_range_ns()
        if stop == 0:
            return None
        return (stop - int(self.metadata["start_time_ns"])) / 1e9 + 1.0 / self.rate_hz

    def summary(self) -> RecordingSummary:
        mean_s = self.end.get("mean_S") if self.end else None
        steps = self.end.get("steps") if self.end else None
        return RecordingSummary(
            name=self.path.name,
            path=str(self.path),
            start_time=self.metadata.get("start_time", ""),
            duration_s=self.duration_s,
            backend=self.metadata.get("backend", ""),
            controller=self.metadata.get("controller", ""),
            path_kind=self.metadata.get("path_kind", ""),
            mean_S=float(mean_s) if mean_s else None,
            status=self.status,
            steps=int(steps) if steps else None,
            size_bytes=self.path.stat().st_size,
            problem="; ".join(self.problems) if self.problems else None,
        )

    def attachment(self, name: str) -> bytes | None:
        """The bytes of attachment ``name`` (e.g. 'path.json'), or None."""
        if self._scan is not None:
            found = [a for a in self._scan.attachments if a.name == name]
            return found[0].data if found else None
        for a in self._reader.iter_attachments():
            if a.name == name:
                return a.data
        return None

    # -- messages ----------------------------------------------------------------
    def messages(
        self, topic: str, start_s: float | None = None, end_s: float | None = None
    ) -> Iterator[tuple[float, dict]]:
        """(t, message) on ``topic`` with start_s <= t < end_s, in time order.

        Complete files are read through the index: only chunks overlapping the range are
        decompressed, so a seek costs the same anywhere in any length of recording.
        """
        t0 = int(self.metadata["start_time_ns"])
        start_ns = None if start_s is None else t0 + int(round(start_s * 1e9))
        end_ns = None if end_s is None else t0 + int(round(end_s * 1e9))
        if self._scan is not None:
            cid = self._topics.get(topic)
            for m in self._scan.messages:
                if m.channel_id != cid:
                    continue
                if (start_ns is None or m.log_time >= start_ns) and (
                    end_ns is None or m.log_time < end_ns
                ):
                    yield (m.log_time - t0) / 1e9, orjson.loads(m.data)
            return
        last = -1
        try:
            for _schema, _channel, m in self._reader.iter_messages(
                topics=[topic], starting_at=start_ns, ending_before=end_ns, log_time_order=True
            ):
                msg = orjson.loads(m.data)
                last = m.log_time
                yield (m.log_time - t0) / 1e9, msg
        except Exception as err:  # a damaged chunk in an indexed file: scan the rest
            self._fall_back_to_scan(f"reading through the index failed ({type(err).__name__})")
            for t, msg in self.messages(topic, start_s, end_s):
                if t0 + int(round(t * 1e9)) > last:
                    yield t, msg

    def _fall_back_to_scan(self, why: str) -> None:
        self.close()
        self._scan = _scan(self.path)
        self.incomplete = True
        self.problems = [why, *self._scan.problems]
        self._topics = {c.topic: c.id for c in self._scan.channels.values()}

    def columns(self) -> dict[str, np.ndarray]:
        """t, x_desired, x_actual, lambda_norm, kp, kd of every step as arrays.

        From the ``columns.npz`` attachment of a cleanly ended file (fast), else from
        /control/state; both give the same numbers.
        """
        data = self.attachment(fmt.COLUMNS_ATTACHMENT) if self.end is not None else None
        if data is not None:
            with np.load(io.BytesIO(data)) as npz:
                return {k: npz[k] for k in fmt.COLUMNS}
        state = self.state()
        return {k: getattr(state, attr) for k, attr in fmt.COLUMNS.items()}

    def state(self, start_s: float | None = None, end_s: float | None = None) -> SampleBlock:
        """/control/state between start_s and end_s as numpy arrays: the same
        SampleBlock the control loop produced (S is NaN where it was undefined)."""
        rows = [msg for _t, msg in self.messages(fmt.TOPIC_STATE, start_s, end_s)]
        n = len(rows)
        cols: dict[str, np.ndarray] = {}
        for key, width in _STATE_VECTORS.items():
            cols[key] = np.array([r[key] for r in rows], dtype=float).reshape(n, width)
        for key in _STATE_SCALARS:
            cols[key] = np.array([r.get(key, math.nan) for r in rows], dtype=float)
        cols["lambda_vec"] = cols.pop("lambda")
        first = int(round(cols["t"][0] * self.rate_hz)) if n else 0
        return SampleBlock(first=first, **cols)


def list_recordings(folder: Path | str) -> list[RecordingSummary]:
    """Summaries of every readable recording in ``folder``, newest first.

    Files that are not vgc-lab recordings are listed with status 'unreadable'.
    """
    out = []
    for path in sorted(Path(folder).glob("*.mcap")):
        try:
            out.append(Recording.open(path).summary())
        except NotARecording as err:
            out.append(RecordingSummary(
                name=path.name, path=str(path), start_time="", duration_s=None, backend="",
                controller="", path_kind="", mean_S=None, status="unreadable", steps=None,
                size_bytes=path.stat().st_size, problem=str(err),
            ))  # fmt: skip
    out.sort(key=lambda s: s.start_time, reverse=True)
    return out


def recover(source: Path | str, target: Path | str | None = None) -> Path:
    """Rewrite everything readable in ``source`` into a new, fully indexed file.

    The target defaults to ``<name>.recovered.mcap`` beside the source and is never an
    existing file; the source is only read. A ``trial_end`` record with status
    'incomplete' is added when the source had none, so readers know it was cut short.
    """
    src = Path(source)
    _check_magic(src)
    scan = _scan(src)
    if not any(
        m.name == "trial" and m.metadata.get("format") == fmt.FORMAT_NAME for m in scan.metadata
    ):
        raise NotARecording(f"{src} is not a vgc-lab recording: nothing to recover")
    dst = Path(target) if target is not None else src.with_name(src.stem + ".recovered.mcap")
    with open(dst, "xb") as out:
        w = Writer(out, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        w.start(profile=scan.header.profile if scan.header else "",
                library=scan.header.library if scan.header else "vgc-lab")  # fmt: skip
        schema_ids = {
            sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in scan.schemas.items()
        }
        channel_ids = {
            cid: w.register_channel(
                c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), dict(c.metadata)
            )  # fmt: skip
            for cid, c in scan.channels.items()
        }
        for meta in scan.metadata:
            w.add_metadata(meta.name, dict(meta.metadata))
        for a in scan.attachments:
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for m in sorted(scan.messages, key=lambda m: m.log_time):
            if m.channel_id in channel_ids:
                w.add_message(
                    channel_ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence
                )
        if not any(m.name == "trial_end" for m in scan.metadata):
            state = [m for m in scan.messages if scan.channels.get(m.channel_id) and
                     scan.channels[m.channel_id].topic == fmt.TOPIC_STATE]  # fmt: skip
            last_t = json.loads(state[-1].data)["t"] if state else 0.0
            w.add_metadata("trial_end", {
                "status": "incomplete",
                "reason": "recovered from an interrupted recording: " + "; ".join(
                    scan.problems or ["no summary"]),
                "steps": str(len(state)), "duration_s": repr(last_t), "mean_S": "",
                "rms_error_m": "", "max_error_m": "",
            })  # fmt: skip
        w.finish()
    return dst
