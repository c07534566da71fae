"""Reading recordings: summaries, indexed time-range reads, numpy arrays, recovery.

A complete file is read through its MCAP summary and indexes (``mcap``'s seeking
reader), so opening and seeking cost the same for a short or a 30-minute trial. A file
without a summary (the writer was killed) or with damage is read by a linear scan of
its records that keeps every complete, intact chunk and skips a damaged one; such a
recording is marked ``incomplete`` and says where and why. That scan decompresses the
chunks only when messages are first asked for: a summary, the metadata and the
attachments lie outside them, so listing a folder of cut-short files stays cheap.
``recover`` rewrites what can be read into a new, fully indexed file and never touches
the original.

Files are hostile input (see ``names``): a recording is opened once, and everything
after that (the magic, the CRC checks, the summary, a scan, the size) is read from
that one descriptor, so a file renamed, replaced or deleted meanwhile cannot mix two
files' contents. Every failure to read is NotARecording or UnknownRecording with a
sentence that names the file, never its folder.
"""

from __future__ import annotations

import io
import json
import math
import os
import stat
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
import orjson
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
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
from mcap.summary import Summary
from mcap.writer import CompressionType, Writer

from ..backends.base import SampleBlock
from ..errors import NotARecording, UnknownRecording
from ..fluctuation import WINDOW, sample_stride
from . import format as fmt
from .checks import (
    EndFacts,
    TrialFacts,
    parse_columns,
    parse_end,
    parse_plan,
    parse_trial,
    plan_problem,
    rows_limit,
)
from .integrity import (
    CRC_CHECK_MAX_BYTES,
    MAGIC,
    data_problem,
    read_footer,
    remembered,
    summary_problem,
)
from .integrity import Footer as DataFooter
from .legacy import lacks_osc, osc_at_steps, v1_state_columns
from .names import display_name, open_recording_file, resolve_recording

__all__ = ["Recording", "RecordingSummary", "list_recordings", "recover"]

_STATE_VECTORS = {"x_desired": 3, "x_actual": 3, "rods_actual": 6, "voltage": 6, "config": 4}
"""The vectors of a format-2 /control/state message (and their widths)."""
_STATE_SCALARS = ("lambda_norm", "kp", "kd", "S", "S_osc")
_TEXT_LIMIT = 200
"""Longest metadata text a summary repeats (a crafted file may hold megabytes)."""
_COLUMNS_DAMAGED = "its columns.npz attachment"
_PLAN_DAMAGED = "its plan.npz attachment"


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
    mean_S_osc: float | None
    """As recorded in trial_end; None when undefined, and for files written before S_osc
    existed (``trial_series`` recomputes it from the samples)."""
    status: str
    """completed, stopped, aborted, incomplete (no clean end was written, or damage was
    found), or unreadable (listings only: not a recording that can be read)."""
    steps: int | None
    size_bytes: int
    problem: str | None = None
    """For incomplete, damaged or unreadable files: what was found."""
    experiment: str | None = None
    """The experiment it belongs to (its ``labels`` record), if any."""
    condition: str | None = None
    """Its condition's label in that experiment."""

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
    first_log_time: int = 0
    last_log_time: int = 0
    kept_messages: bool = True
    """False for a summary-only scan: chunks were not decompressed (their headers give
    the times), so there are no messages, schemas or channels from inside them."""

    def saw(self, start_ns: int, end_ns: int) -> None:
        """Messages were found from start_ns to end_ns."""
        if start_ns <= 0 or end_ns < start_ns:
            return
        self.first_log_time = min(self.first_log_time or start_ns, start_ns)
        self.last_log_time = max(self.last_log_time, end_ns)


def _scan(fd: int, size: int, keep_messages: bool = True) -> _Scan:
    """Read the top-level records of the data section in order from the open file's
    first ``size`` bytes; stop at truncation or at the end of the data section, skip
    damaged records and chunks. Without ``keep_messages`` a chunk's body is not even
    read (its header gives its times): what a summary needs lies outside the chunks."""
    scan = _Scan(kept_messages=keep_messages)
    pos = len(MAGIC)
    while pos < size:
        head = os.pread(fd, 9, pos)
        if len(head) < 9:
            scan.problems.append(f"the file ends inside a record header at byte {pos}")
            break
        opcode = head[0]
        (length,) = struct.unpack_from("<Q", head, 1)
        body_start = pos + 9
        if length > size - body_start:
            scan.problems.append(
                f"the file ends inside a record at byte {pos} (the writer was interrupted, "
                "or a length is damaged)"
            )
            break
        if opcode == Opcode.CHUNK and not keep_messages:
            times = os.pread(fd, 16, body_start)
            if len(times) == 16:
                scan.saw(*struct.unpack("<QQ", times))
        elif not _read_record(scan, fd, opcode, body_start, length, keep_messages):
            break
        pos = body_start + length
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):  # the summary repeats what was read
            break
    return scan


def _read_record(scan: _Scan, fd: int, opcode: int, at: int, length: int, keep: bool) -> bool:
    """Take one record into the scan; False if the file ended inside it meanwhile."""
    body = os.pread(fd, length, at)
    if len(body) < length:
        scan.problems.append(f"the file ends inside a record at byte {at - 9} (it was cut)")
        return False
    try:
        _take(scan, opcode, body, keep, at - 9)
    except Exception as err:  # noqa: BLE001 - mcap's parsers are not made for hostile bytes
        scan.problems.append(f"damaged record at byte {at - 9} skipped ({type(err).__name__})")
    return True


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
        scan.attachments.append(_checked_attachment(body, Attachment.read(stream)))
    elif opcode == Opcode.MESSAGE:
        m = Message.read(stream, len(body))
        scan.saw(m.log_time, m.log_time)
        if keep:
            scan.messages.append(m)
    elif opcode == Opcode.CHUNK:
        chunk = Chunk.read(stream)
        try:
            records = breakup_chunk(chunk, validate_crc=True)
        except Exception as err:  # noqa: BLE001 - zstd errors have no common base class
            scan.problems.append(f"damaged chunk at byte {pos} skipped ({err.__class__.__name__})")
            return
        for r in records:
            if isinstance(r, Schema):
                scan.schemas[r.id] = r
            elif isinstance(r, Channel):
                scan.channels[r.id] = r
            elif isinstance(r, Message):
                scan.saw(r.log_time, r.log_time)
                scan.messages.append(r)
    elif opcode == Opcode.FOOTER:
        Footer.read(stream)
        scan.footer = True


def _checked_attachment(body: bytes, attachment: Attachment) -> Attachment:
    """``attachment`` if its CRC (the last 4 bytes of its record) holds, else ValueError."""
    (crc,) = struct.unpack_from("<I", body, len(body) - 4)
    if crc and zlib.crc32(memoryview(body)[:-4]) != crc:
        raise ValueError(f"attachment {attachment.name!r} fails its CRC check")
    return attachment


def _decode(data: bytes) -> dict | None:
    """A JSON object message, or None for anything else."""
    try:
        msg = orjson.loads(data)
    except orjson.JSONDecodeError:
        return None
    return msg if isinstance(msg, dict) else None


def _short(text: str) -> str:
    return text if len(text) <= _TEXT_LIMIT else text[: _TEXT_LIMIT - 3] + "..."


class Recording:
    """One recording file, complete or not. Use ``Recording.open(path)`` for a file a
    person names, ``Recording.open_in(folder, name)`` for an entry of a recordings
    folder (links refused)."""

    def __init__(self, path: Path, name: str | None = None) -> None:
        self.path = Path(path)
        self.name = name or self.path.name
        """The file name every message uses."""
        self.metadata: dict[str, str] = {}
        self.end: dict[str, str] | None = None
        self.labels: dict[str, str] = {}
        """The ``labels`` record: an experiment's id, condition and repeat (empty if none)."""
        self.incomplete = False
        self.problems: list[str] = []
        self.size_bytes = 0
        """The file's size when it was opened (what was read)."""
        self._facts: TrialFacts | None = None
        self._end_facts: EndFacts | None = None
        self._scan: _Scan | None = None
        self._summary: Summary | None = None
        self._footer: DataFooter | None = None
        self._topics: dict[str, int] = {}
        self._file: BinaryIO | None = None
        self._reader: SeekingReader | None = None
        self._columns_bad = False
        """The columns.npz attachment was found damaged: read the messages instead."""
        self._plan: dict[str, np.ndarray] | None = None
        """A format-2 file's plan.npz, decoded as far as state() has needed it."""
        self._plan_rows = 0
        """Rows of the plan asked for so far (-1: it is missing or damaged)."""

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
    def open(cls, path: Path | str, *, verify: bool = False) -> Recording:
        """Open ``path`` (links followed: a person named it); refuses files that are not
        MCAP, not ours, or too new. ``verify`` checks the whole file's CRC (once per
        version of the file, up to integrity.CRC_CHECK_MAX_BYTES) and the columns, so
        that the summary reports any damage."""
        path = Path(path)
        f, st = open_recording_file(path, path.name, follow=True)
        return cls._load(path, path.name, f, st, verify)

    @classmethod
    def open_in(cls, folder: Path | str, name: str, *, verify: bool = False) -> Recording:
        """Open recording ``name`` of the recordings ``folder``; the name must be a
        recording name and the entry a regular file, never a link (``names``).
        UnknownRecording when it is not there (404), NotARecording when it is not a
        readable recording (422)."""
        path = resolve_recording(Path(folder), name)
        f, st = open_recording_file(path, name, follow=False)
        return cls._load(path, name, f, st, verify)

    @classmethod
    def _load(
        cls, path: Path, name: str, f: BinaryIO, st: os.stat_result, verify: bool
    ) -> Recording:
        rec = cls(path, name)
        rec._file, rec.size_bytes = f, st.st_size
        try:
            rec._read(st, verify)
        except BaseException:
            rec.close()
            raise
        return rec

    def _read(self, st: os.stat_result, verify: bool) -> None:
        self._check_magic()
        metas = self._open_indexed()
        if metas is not None and verify:
            whole = self.size_bytes <= CRC_CHECK_MAX_BYTES
            indexed = metas
            for problem in remembered(st, lambda: self._verification(indexed, whole), whole):
                if problem.startswith(_COLUMNS_DAMAGED):
                    self._note(problem)
                    self._columns_bad = True
                elif self._scan is None:
                    self._fall_back_to_scan(problem)
            if self._scan is not None:
                metas = None
        if metas is None:
            if self._scan is None:
                self._fall_back_to_scan(None)
            metas = self._scanned().metadata
        self._take_metadata(metas)

    def _fd(self) -> int:
        assert self._file is not None
        return self._file.fileno()

    def _scanned(self) -> _Scan:
        scan = self._scan
        assert scan is not None  # set by _fall_back_to_scan
        return scan

    @property
    def _trial(self) -> TrialFacts:
        facts = self._facts
        assert facts is not None  # read with the metadata when the file is opened
        return facts

    def _check_magic(self) -> None:
        if self.size_bytes == 0:
            raise NotARecording(f"{self.name} is empty (0 bytes): not a recording")
        if os.pread(self._fd(), len(MAGIC), 0) != MAGIC:
            raise NotARecording(
                f"{self.name} is not an MCAP file (it does not start with the MCAP magic)"
            )

    def _open_indexed(self) -> list[Metadata] | None:
        """The metadata records through the summary, or None (then the file is scanned
        and the reason is a problem)."""
        footer = read_footer(self._fd(), self.size_bytes)
        if footer is None or footer.summary_start == 0:
            return None
        bad = summary_problem(self._fd(), self.size_bytes, footer)
        if bad is not None:
            self._fall_back_to_scan(bad)
            return None
        f = self._file
        assert f is not None  # _fd() above needed it
        try:
            f.seek(0)
            reader = SeekingReader(f, validate_crcs=True,
                                   record_size_limit=self.size_bytes)  # fmt: skip
            summary = reader.get_summary()
            metas = list(reader.iter_metadata()) if summary is not None else None
        except Exception as err:  # noqa: BLE001 - mcap's parsers are not made for hostile bytes
            self._fall_back_to_scan(f"its summary cannot be read ({type(err).__name__})")
            return None
        if metas is None:
            return None
        assert summary is not None  # metas are read only with a summary
        self._summary, self._reader, self._footer = summary, reader, footer
        self._topics = {c.topic: c.id for c in summary.channels.values()}
        return metas

    def _verification(self, metas: list[Metadata], whole: bool) -> list[str]:
        """Problems a full check finds: the data CRC (if ``whole``), then the columns."""
        assert self._footer is not None  # only after _open_indexed read the summary
        bad = data_problem(self._fd(), self._footer, check_crc=whole)
        if bad is not None:
            return [bad]
        ends = [dict(m.metadata) for m in metas if m.name == "trial_end"]
        trials = [dict(m.metadata) for m in metas if m.name == "trial"]
        version = parse_trial(trials[-1] if trials else {}, self.name).version
        problems = []
        if version >= 2:
            plan = self.attachment(fmt.PLAN_ATTACHMENT)
            problem = "is missing" if plan is None else plan_problem(plan)
            if problem:
                problems.append(f"{_PLAN_DAMAGED} {problem}")
        data = self.attachment(fmt.COLUMNS_ATTACHMENT) if ends else None
        if data is not None:
            steps = parse_end(ends[-1], self.name)[0].steps
            _, problem = parse_columns(data, steps, version, rows_limit(self.size_bytes))
            if problem:
                problems.append(f"{_COLUMNS_DAMAGED} {problem}")
        return problems

    def _take_metadata(self, metas: list[Metadata]) -> None:
        for m in metas:
            if m.name == "trial":
                self.metadata = dict(m.metadata)
            elif m.name == "trial_end":
                self.end = dict(m.metadata)
            elif m.name == "labels":
                self.labels = {str(k)[:100]: str(v)[:1000] for k, v in m.metadata.items()}
        self._facts = parse_trial(self.metadata, self.name)
        if self.end is None:
            if not self.problems:
                self._note("it has no trial_end record: the trial did not end cleanly")
            self.incomplete = True
            return
        self._end_facts, problems = parse_end(self.end, self.name)
        self._note(*problems)

    def _note(self, *problems: str) -> None:
        """Record what was found wrong; a file with problems is incomplete."""
        for problem in problems:
            if problem not in self.problems:
                self.problems.append(problem)
            self.incomplete = True

    # -- what the file says ------------------------------------------------------
    @property
    def status(self) -> str:
        if self._end_facts is None or self.problems:
            return "incomplete"
        return self._end_facts.status

    @property
    def rate_hz(self) -> float:
        return self._trial.rate_hz

    @property
    def sample_period_s(self) -> float:
        return self._trial.sample_period_s

    def _time_range_ns(self) -> tuple[int, int]:
        if self._summary is not None and self._summary.statistics is not None:
            st = self._summary.statistics
            return st.message_start_time, st.message_end_time
        if self._scan is not None:
            return self._scan.first_log_time, self._scan.last_log_time
        return 0, 0

    @property
    def duration_s(self) -> float | None:
        if self._end_facts is not None and self._end_facts.duration_s is not None:
            return self._end_facts.duration_s
        _start, stop = self._time_range_ns()
        if stop == 0:
            return None
        return (stop - self._trial.start_time_ns) / 1e9 + 1.0 / self.rate_hz

    def summary(self) -> RecordingSummary:
        end = self._end_facts
        return RecordingSummary(
            name=self.name,
            path=display_name(str(self.path)),
            start_time=_short(self.metadata.get("start_time", "")),
            duration_s=self.duration_s,
            backend=_short(self.metadata.get("backend", "")),
            controller=_short(self.metadata.get("controller", "")),
            path_kind=_short(self.metadata.get("path_kind", "")),
            mean_S=end.mean_S if end else None,
            mean_S_osc=end.mean_S_osc if end else None,
            status=self.status,
            steps=end.steps if end else None,
            size_bytes=self.size_bytes,
            problem="; ".join(self.problems) if self.problems else None,
            experiment=self.labels.get("experiment"),
            condition=self.labels.get("condition"),
        )

    def attachment(self, name: str) -> bytes | None:
        """The bytes of attachment ``name`` (e.g. 'path.json'), or None."""
        if self._scan is None:
            try:
                return self._indexed_attachment(name)
            except Exception as err:  # noqa: BLE001 - a damaged index or record: scan
                self._fall_back_to_scan(f"reading the attachments failed ({type(err).__name__})")
        found = [a for a in self._scanned().attachments if a.name == name]
        return found[0].data if found else None

    def _indexed_attachment(self, name: str) -> bytes | None:
        """Attachment ``name`` through the summary's index, CRC checked; ValueError if
        the index does not point at an attachment record of its length."""
        summary = self._summary
        assert summary is not None  # read through the index only while there is one
        for index in summary.attachment_indexes:
            if index.name != name:
                continue
            record = os.pread(self._fd(), index.length, index.offset)
            if len(record) < 13 or len(record) != index.length or record[0] != Opcode.ATTACHMENT:
                raise ValueError("the attachment index points at something else")
            if struct.unpack_from("<Q", record, 1)[0] != index.length - 9:
                raise ValueError("the attachment index gives another length")
            body = record[9:]
            found = Attachment.read(ReadDataStream(io.BytesIO(body)))
            return _checked_attachment(body, found).data
        return None

    # -- messages ----------------------------------------------------------------
    def messages(
        self, topic: str, start_s: float | None = None, end_s: float | None = None
    ) -> Iterator[tuple[float, dict]]:
        """(t, message) on ``topic`` with start_s <= t < end_s, in time order.

        Complete files are read through the index: only chunks overlapping the range are
        decompressed, so a seek costs the same anywhere in any length of recording.
        Messages that are not JSON objects are skipped (and noted as a problem).
        """
        t0 = self._trial.start_time_ns
        start_ns = None if start_s is None else t0 + int(round(start_s * 1e9))
        end_ns = None if end_s is None else t0 + int(round(end_s * 1e9))
        if self._scan is not None:
            yield from self._scanned_messages(topic, start_ns, end_ns)
            return
        last = -1
        try:
            reader = self._reader
            assert reader is not None  # an indexed file (no scan) keeps its reader
            for _schema, _channel, m in reader.iter_messages(
                topics=[topic], starting_at=start_ns, ending_before=end_ns, log_time_order=True
            ):
                msg = self._message(m)
                last = m.log_time
                if msg is not None:
                    yield (m.log_time - t0) / 1e9, msg
        except Exception as err:  # noqa: BLE001 - a damaged chunk in an indexed file: scan the rest
            self._fall_back_to_scan(
                f"reading through the index failed ({type(err).__name__})", messages=True
            )
            for m_t, msg in self._scanned_messages(topic, start_ns, end_ns):
                if t0 + int(round(m_t * 1e9)) > last:
                    yield m_t, msg

    def _scanned_messages(
        self, topic: str, start_ns: int | None, end_ns: int | None
    ) -> Iterator[tuple[float, dict]]:
        self._scan_messages()
        t0 = self._trial.start_time_ns
        cid = self._topics.get(topic)
        for m in self._scanned().messages:
            if m.channel_id != cid:
                continue
            if (start_ns is None or m.log_time >= start_ns) and (
                end_ns is None or m.log_time < end_ns
            ):
                msg = self._message(m)
                if msg is not None:
                    yield (m.log_time - t0) / 1e9, msg

    def _message(self, m: Message) -> dict | None:
        msg = _decode(m.data)
        if msg is None:
            self._note("some messages are not JSON objects (skipped)")
        return msg

    def _fall_back_to_scan(self, why: str | None, messages: bool = False) -> None:
        """Read the whole file linearly from the open descriptor. Chunks are only
        decompressed with ``messages`` (a summary, the metadata and the attachments lie
        outside them): ``_scan_messages`` does that when messages are first asked for,
        and then releases the descriptor."""
        self._scan = _scan(self._fd(), self.size_bytes, keep_messages=messages)
        self._summary = self._reader = None
        problems = [why] if why else []
        problems += self._scan.problems
        self._note(*(problems or ["the file has no summary (it was not closed)"]))
        self._topics = {c.topic: c.id for c in self._scan.channels.values()}
        if messages:
            self.close()

    def _scan_messages(self) -> None:
        """Make a summary-only scan a full one (the first time messages are needed)."""
        if self._scan is not None and not self._scan.kept_messages:
            self._fall_back_to_scan(None, messages=True)

    def columns(self) -> dict[str, np.ndarray]:
        """t, x_desired, x_actual, lambda_norm, kp, kd of every step as arrays.

        From the ``columns.npz`` attachment of a cleanly ended file (fast), else from
        /control/state; both give the same numbers. A damaged attachment is a problem,
        and the messages are read instead.
        """
        data = None
        if self.end is not None and not self._columns_bad:
            data = self.attachment(fmt.COLUMNS_ATTACHMENT)
        if data is not None:
            steps = self._end_facts.steps if self._end_facts else None
            cols, problem = parse_columns(data, steps, self._trial.version,
                                          rows_limit(self.size_bytes))  # fmt: skip
            if cols is not None:
                return cols
            self._note(f"{_COLUMNS_DAMAGED} {problem}")
            self._columns_bad = True
        state = self.state()
        return {k: getattr(state, attr) for k, attr in fmt.COLUMNS.items()}

    def state(self, start_s: float | None = None, end_s: float | None = None) -> SampleBlock:
        """/control/state between start_s and end_s as numpy arrays: the SampleBlock
        the control loop produced, at the resolution the file keeps (S and S_osc are
        NaN where undefined). Format 2 leaves t, ki, rods_desired and Lambda out of the
        messages: they come from the log time, the trial's gains and plan.npz. A
        format-1 file written before S_osc existed has it recomputed from its samples."""
        pairs = list(self.messages(fmt.TOPIC_STATE, start_s, end_s))
        rows = [msg for _t, msg in pairs]
        v1 = self._trial.version < 2
        cols = self._columns_of(rows) if v1 else self._v2_columns(pairs)
        first = int(round(cols["t"][0] * self.rate_hz)) if rows else 0
        block = SampleBlock(first=first, **cols)
        if v1 and lacks_osc(rows):
            with np.errstate(all="ignore"):  # a crafted file's non-finite values: NaN
                block.S_osc[:] = self._recomputed_osc(block, start_s)
        return block

    def _columns_of(self, rows: list[dict]) -> dict[str, np.ndarray]:
        """A format-1 file's messages as SampleBlock columns."""
        try:
            return v1_state_columns(rows)
        except (KeyError, TypeError, ValueError) as err:
            raise self._not_steps(err) from None

    def _not_steps(self, err: Exception) -> NotARecording:
        return NotARecording(
            f"{self.name} has /control/state messages that are not control steps "
            f"({type(err).__name__})"
        )

    def _v2_columns(self, pairs: list[tuple[float, dict]]) -> dict[str, np.ndarray]:
        """A format-2 file's (t, message) pairs as SampleBlock columns, with what the
        messages leave out: ki from the gains, rods_desired and Lambda = |Lambda| times
        the direction from the plan at each row's step (NaN without a plan)."""
        try:
            cols = _state_columns(pairs)
        except (KeyError, TypeError, ValueError) as err:
            raise self._not_steps(err) from None
        n = len(pairs)
        rods, direction = np.full((n, 6), math.nan), np.full((n, 3), math.nan)
        steps = np.rint(cols["t"] * self.rate_hz).astype(np.int64)
        plan = self._plan_columns(int(steps.max()) + 1) if n else None
        if plan is not None:
            known = (steps >= 0) & (steps < plan["rods_desired"].shape[0])
            rods[known] = plan["rods_desired"][steps[known]]
            direction[known] = plan["direction"][steps[known]]
        cols["rods_desired"] = rods
        with np.errstate(all="ignore"):  # a non-finite |Lambda| of an aborted trial: NaN
            cols["lambda_vec"] = cols["lambda_norm"][:, None] * direction
        cols["ki"] = np.full(n, self._ki())
        return cols

    def _ki(self) -> float:
        """The trial's integral gain (format 2 does not repeat it per step), NaN if the
        gains record does not give a number."""
        try:
            ki = json.loads(self.metadata.get("gains", "{}")).get("ki")
        except (ValueError, AttributeError):
            return math.nan
        return float(ki) if isinstance(ki, (int, float)) and not isinstance(ki, bool) else math.nan

    def _plan_columns(self, rows: int) -> dict[str, np.ndarray] | None:
        """The first ``rows`` rows of plan.npz at least (decoded again only when a later
        read needs more: a crafted plan may claim any length); None, and a problem,
        when it is missing or damaged."""
        if self._plan_rows < 0 or rows <= self._plan_rows:
            return self._plan
        data = self.attachment(fmt.PLAN_ATTACHMENT)
        self._plan, problem = (None, "is missing") if data is None else parse_plan(data, rows)
        self._plan_rows = rows if self._plan is not None else -1
        if self._plan is None:
            self._note(f"{_PLAN_DAMAGED} {problem} (rods_desired and Lambda are NaN)")
        return self._plan

    def _recomputed_osc(self, block: SampleBlock, start_s: float | None) -> np.ndarray:
        """S_osc of ``block`` from its errors and, for a range that starts late, those
        of the window's samples before it (read from the file)."""
        stride = sample_stride(1.0 / self.rate_hz, self.sample_period_s)
        t, err = block.t, block.tracking_error
        earliest = (block.first // stride - (WINDOW - 1)) * stride
        if start_s is not None and earliest > 0:
            before = [msg for _t, msg in self.messages(
                fmt.TOPIC_STATE, (earliest - 0.5) / self.rate_hz, start_s)]  # fmt: skip
            if before:
                prev = self._columns_of(before)
                t = np.concatenate([prev["t"], t])
                err = np.vstack([prev["x_actual"] - prev["x_desired"], err])
        steps = np.round(t * self.rate_hz).astype(np.int64)
        return osc_at_steps(steps, err, stride, WINDOW)[-len(block) :]


def _state_columns(pairs: list[tuple[float, dict]]) -> dict[str, np.ndarray]:
    """The columns in format-2 /control/state messages, t from their log times."""
    n = len(pairs)
    rows = [msg for _t, msg in pairs]
    cols: dict[str, np.ndarray] = {"t": np.array([t for t, _msg in pairs], dtype=float)}
    for key, width in _STATE_VECTORS.items():
        cols[key] = np.array([r[key] for r in rows], dtype=float).reshape(n, width)
    for key in _STATE_SCALARS:
        cols[key] = np.array([r.get(key, math.nan) for r in rows], dtype=float).reshape(n)
    if n and (np.diff(cols["t"]) < 0).any():
        raise ValueError("times are not increasing")
    return cols


def _entries(folder: Path) -> list[str]:
    """Names in ``folder`` that look like recordings (hidden files left out), sorted."""
    try:
        with os.scandir(folder) as it:
            names = [entry.name for entry in it]
    except (FileNotFoundError, NotADirectoryError):
        return []
    return sorted(n for n in names if n.endswith(".mcap") and not n.startswith("."))


def _unreadable(folder: Path, name: str, problem: str) -> RecordingSummary:
    """The listing's row for an entry that cannot be read; its size only if it is a
    regular file (a link's target is never looked at)."""
    try:
        st = os.lstat(folder / name)
        size = st.st_size if stat.S_ISREG(st.st_mode) else 0
    except OSError:
        size = 0
    shown = display_name(name)
    return RecordingSummary(
        name=shown, path=display_name(str(folder / name)), start_time="", duration_s=None,
        backend="", controller="", path_kind="", mean_S=None, mean_S_osc=None,
        status="unreadable",
        steps=None, size_bytes=size, problem=problem,
    )  # fmt: skip


def _listed(folder: Path, name: str) -> RecordingSummary | None:
    """One entry's row, or None if it vanished before it could be read."""
    try:
        with Recording.open_in(folder, name, verify=True) as rec:
            return rec.summary()
    except UnknownRecording as err:
        if not os.path.lexists(folder / name):
            return None  # deleted between the listing of the folder and the open
        problem = str(err)
    except NotARecording as err:
        problem = str(err)
    except Exception as err:  # noqa: BLE001 - one file's surprise must not hide the others
        problem = (f"{display_name(name)} could not be read (unexpected {type(err).__name__}: "
                   "a bug in vgc-lab)")  # fmt: skip
    return _unreadable(folder, name, problem)


def list_recordings(folder: Path | str) -> list[RecordingSummary]:
    """Summaries of every ``*.mcap`` entry of ``folder``, newest first.

    Each entry appears once. Entries that cannot be read (not recordings, damaged
    beyond reading, links, folders, pipes, names the server cannot serve) are listed
    with status 'unreadable' and a problem sentence; files with damage that still
    hold data are 'incomplete'. A file deleted while the folder is read is left out;
    a folder that does not exist has no recordings.
    """
    folder = Path(folder)
    rows = [row for row in (_listed(folder, name) for name in _entries(folder)) if row]
    rows.sort(key=lambda s: s.start_time, reverse=True)
    return rows


def _scan_source(path: Path) -> _Scan:
    """Everything readable in a file to recover; NotARecording if it is not MCAP."""
    f, st = open_recording_file(path, path.name, follow=True)
    with f:
        if os.pread(f.fileno(), len(MAGIC), 0) != MAGIC:
            raise NotARecording(
                f"{path.name} is not an MCAP file (it does not start with the MCAP magic)"
            )
        return _scan(f.fileno(), st.st_size)


def _trial_time(scan: _Scan, message: Message) -> float:
    """Trial time of ``message``: its log time since the trial's start (format 1
    messages also say it as ``t``; format 2's do not)."""
    trial = next((m.metadata for m in scan.metadata if m.name == "trial"), {})
    start = trial.get("start_time_ns", "")
    if start.isascii() and start.isdigit() and len(start) <= 19:
        return (message.log_time - int(start)) / 1e9
    t = (_decode(message.data) or {}).get("t", 0.0)
    return float(t) if isinstance(t, (int, float)) else 0.0


def recover(source: Path | str, target: Path | str | None = None) -> Path:
    """Rewrite everything readable in ``source`` into a new, fully indexed file.

    The target defaults to ``<name>.recovered.mcap`` beside the source and is never an
    existing file; the source is only read. A ``trial_end`` record with status
    'incomplete' is added when the source had none, so readers know it was cut short.
    """
    src = Path(source)
    scan = _scan_source(src)
    if not any(
        m.name == "trial" and m.metadata.get("format") == fmt.FORMAT_NAME for m in scan.metadata
    ):
        raise NotARecording(f"{src.name} is not a vgc-lab recording: nothing to recover")
    dst = Path(target) if target is not None else src.with_name(src.stem + ".recovered.mcap")
    with open(dst, "xb") as out:
        w = Writer(out, chunk_size=256 * 1024, compression=CompressionType.ZSTD,
                   enable_data_crcs=True)  # fmt: skip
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
            last_t = _trial_time(scan, state[-1]) if state else 0.0
            w.add_metadata("trial_end", {
                "status": "incomplete",
                "reason": "recovered from an interrupted recording: " + "; ".join(
                    scan.problems or ["no summary"]),
                "steps": str(len(state)), "duration_s": repr(last_t), "mean_S": "",
                "mean_S_osc": "", "rms_error_m": "", "max_error_m": "",
            })  # fmt: skip
        w.finish()
    return dst
