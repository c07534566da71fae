"""A chunked MCAP writer that compresses with a chosen zstd compressor.

Why not ``mcap.writer.Writer``: it compresses every chunk with zstd's default level 3
and offers no other, and level 3 is poor at vgc-lab's 1 kHz JSON stream: every number
in a message starts a new zstd sequence, and only the optimal parsers (``btopt`` and
above) code such short, regular sequences well. Measured on the 10 s VG circle (the
format-2 state stream alone in 0.5 s chunks, as a realtime trial flushes them, message
indexes included): level 3 gives 6.3 MB per minute, ``COMPRESSOR_PARAMETERS`` 4.2. The records written are the ones ``mcap``'s writer
writes, in the same order (``mcap``'s record classes serialise them): a header, schemas
and channels inside the first chunk, chunks each followed by its message indexes,
attachments and metadata outside chunks, DataEnd with the data section's CRC, then a
summary (schemas, channels, statistics, chunk, attachment and metadata indexes, summary
offsets) and a footer with the summary's CRC. The independent tests read the files with
the ``mcap`` package's own reader.

``add_messages`` adds many messages of one channel in one call (a block of control
steps): the per-message cost is one ``struct.pack`` instead of ``mcap``'s record objects.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping, Sequence
from typing import BinaryIO

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

__all__ = ["ChunkedWriter", "COMPRESSOR_PARAMETERS"]

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
"""Opcode, record length, channel id, sequence, log time, publish time."""
_MESSAGE_FIXED = 2 + 4 + 8 + 8

COMPRESSOR_PARAMETERS = zstandard.ZstdCompressionParameters(
    window_log=18, chain_log=16, hash_log=16, search_log=1, min_match=3, target_length=32,
    strategy=zstandard.STRATEGY_BTOPT,
)  # fmt: skip
"""zstd's optimal parser (btopt) with the shallowest search: on vgc-lab's fixed-width
messages a deeper search or btultra gains under 1 % for 1.2-2.5 times the time
(measured on the 10 s VG circle's chunks, 0.5 s each: 3.77 MB per minute of chunks at
28-40 ms of CPU per second of trial; level 3: 6.30 MB at 2.3 ms; level 9: 4.55 MB at
7.9 ms). zstd releases the GIL while it compresses. The window, 256 KiB, covers a
chunk."""


class _ChannelIndex:
    """The message index entries of one channel in the chunk being built."""

    __slots__ = ("times", "offsets")

    def __init__(self) -> None:
        self.times: list[int] = []
        self.offsets: list[int] = []

    def record(self, channel_id: int) -> bytes:
        n = len(self.times)
        pairs = [v for pair in zip(self.times, self.offsets, strict=True) for v in pair]
        body = struct.pack(f"<HI{2 * n}Q", channel_id, 16 * n, *pairs)
        return struct.pack("<BQ", Opcode.MESSAGE_INDEX, len(body)) + body


class ChunkedWriter:
    """Writes one MCAP file to ``stream`` (which it never closes).

    Same calls as ``mcap.writer.Writer`` (start, register_schema, register_channel,
    add_message, add_attachment, add_metadata, flush, finish), plus ``add_messages``.
    Errors of the stream (OSError) propagate: the caller decides what a full disk means.
    """

    def __init__(
        self,
        stream: BinaryIO,
        *,
        chunk_size: int,
        compressor: zstandard.ZstdCompressor | None = None,
    ) -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._zstd = compressor or zstandard.ZstdCompressor(
            compression_params=COMPRESSOR_PARAMETERS
        )
        self._pos = 0
        """Bytes written to the stream so far (offsets in indexes are from the start)."""
        self._data_crc = 0
        self._chunk = bytearray()
        self._chunk_index: dict[int, _ChannelIndex] = {}
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._messages = 0
        self._start_time = 0
        self._end_time = 0
        self._attachments = 0
        self._metadata = 0
        self._chunks = 0

    # -- output ------------------------------------------------------------------
    def _write(self, data: bytes | bytearray | memoryview) -> None:
        """Append to the data section (counted in its CRC)."""
        self._stream.write(data)
        self._data_crc = zlib.crc32(data, self._data_crc)
        self._pos += len(data)

    @staticmethod
    def _record(record) -> bytes:
        builder = RecordBuilder()
        record.write(builder)
        return builder.end()

    # -- records -----------------------------------------------------------------
    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC)
        self._write(self._record(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        schema = Schema(id=schema_id, data=data, encoding=encoding, name=name)
        self._schemas[schema_id] = schema
        self._chunk += self._record(schema)
        return schema_id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        channel_id = len(self._channels) + 1
        channel = Channel(id=channel_id, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata or {}))  # fmt: skip
        self._channels[channel_id] = channel
        self._chunk += self._record(channel)
        return channel_id

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        self._append(channel_id, (log_time,), (data,), (publish_time,), sequence)

    def add_messages(
        self,
        channel_id: int,
        log_times: Sequence[int],
        payloads: Sequence[bytes],
        first_sequence: int = 0,
    ) -> None:
        """Messages ``payloads`` of one channel with log time = publish time
        ``log_times`` and sequence numbers ``first_sequence``, ``first_sequence + 1``..."""
        self._append(channel_id, log_times, payloads, log_times, first_sequence)

    def _append(self, channel_id: int, log_times: Sequence[int], payloads: Sequence[bytes],
                publish_times: Sequence[int], sequence: int) -> None:  # fmt: skip
        """Add messages to the chunk being built, closing it whenever it outgrows the
        chunk size (between messages, as mcap's writer does)."""
        start, n = 0, len(payloads)
        while start < n:
            index = self._chunk_index.get(channel_id)
            if index is None:
                index = self._chunk_index[channel_id] = _ChannelIndex()
            chunk, pack, limit = self._chunk, _MESSAGE_HEAD.pack, self._chunk_size
            stop = start
            while stop < n:
                data, t = payloads[stop], log_times[stop]
                index.times.append(t)
                index.offsets.append(len(chunk))
                chunk += pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id,
                              (sequence + stop) & 0xFFFFFFFF, t, publish_times[stop])  # fmt: skip
                chunk += data
                stop += 1
                if len(chunk) > limit:
                    break
            self._count(channel_id, log_times[start:stop])
            if len(chunk) > limit:
                self._finish_chunk()
            start = stop

    def _count(self, channel_id: int, log_times: Sequence[int]) -> None:
        """Statistics and the chunk's time range for messages just added."""
        lo, hi, n = min(log_times), max(log_times), len(log_times)
        first_in_chunk, first_in_file = self._chunk_messages == 0, self._messages == 0
        self._chunk_start = lo if first_in_chunk else min(self._chunk_start, lo)
        self._chunk_end = hi if first_in_chunk else max(self._chunk_end, hi)
        self._start_time = lo if first_in_file else min(self._start_time, lo)
        self._end_time = hi if first_in_file else max(self._end_time, hi)
        self._chunk_messages += n
        self._messages += n
        self._counts[channel_id] = self._counts.get(channel_id, 0) + n

    def _finish_chunk(self) -> None:
        """Compress and write the chunk being built, then its message indexes. A chunk
        without messages is kept open (the schemas and channels wait for one)."""
        if self._chunk_messages == 0:
            return
        raw = bytes(self._chunk)
        compressed = self._zstd.compress(raw)
        chunk = self._record(Chunk(
            compression="zstd", data=compressed, message_start_time=self._chunk_start,
            message_end_time=self._chunk_end, uncompressed_crc=zlib.crc32(raw),
            uncompressed_size=len(raw),
        ))  # fmt: skip
        chunk_at = self._pos
        self._write(chunk)
        index_at = self._pos
        offsets: dict[int, int] = {}
        indexes = bytearray()
        for channel_id, entries in self._chunk_index.items():
            offsets[channel_id] = index_at + len(indexes)
            indexes += entries.record(channel_id)
        self._write(indexes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_at, chunk_length=len(chunk),
            message_index_offsets=offsets, message_index_length=len(indexes),
            compression="zstd", compressed_size=len(compressed), uncompressed_size=len(raw),
        ))  # fmt: skip
        self._chunks += 1
        self._chunk = bytearray()
        self._chunk_index = {}
        self._chunk_messages = 0

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        record = self._record(Attachment(create_time=create_time, log_time=log_time, name=name,
                                         media_type=media_type, data=data))  # fmt: skip
        self._attachment_indexes.append(AttachmentIndex(
            offset=self._pos, length=len(record), create_time=create_time, log_time=log_time,
            data_size=len(data), name=name, media_type=media_type,
        ))  # fmt: skip
        self._attachments += 1
        self._write(record)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        record = self._record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(record),
                                                    name=name))  # fmt: skip
        self._metadata += 1
        self._write(record)

    def flush(self) -> None:
        """Write the chunk in progress (if it holds messages) and flush the stream."""
        self._finish_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """The last chunk, DataEnd, the summary and the footer (the stream stays open)."""
        self._finish_chunk()
        self._write(self._record(DataEnd(data_section_crc=self._data_crc)))
        summary_start = self._pos
        groups = (
            (Opcode.SCHEMA, list(self._schemas.values())),
            (Opcode.CHANNEL, list(self._channels.values())),
            (Opcode.STATISTICS, [self._statistics()]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        )
        summary = bytearray()
        offsets = []
        for opcode, records in groups:
            begin = len(summary)
            for record in records:
                summary += self._record(record)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=len(summary) - begin))  # fmt: skip
        offset_start = summary_start + len(summary)
        for offset in offsets:
            summary += self._record(offset)
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        tail = self._record(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                                   summary_crc=crc))  # fmt: skip
        self._stream.write(bytes(summary) + tail + MAGIC)
        self._stream.flush()

    def _statistics(self) -> Statistics:
        return Statistics(
            message_count=self._messages, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=self._attachments,
            metadata_count=self._metadata, chunk_count=self._chunks,
            message_start_time=self._start_time, message_end_time=self._end_time,
            channel_message_counts=dict(self._counts),
        )  # fmt: skip
