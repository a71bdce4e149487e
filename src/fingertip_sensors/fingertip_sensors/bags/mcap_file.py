"""One MCAP file written fast: the message path packs each record with one ``struct.pack``.

The ``mcap`` library's ``Writer`` builds a record object, a message index entry and statistics
through several Python calls per message (about 30 µs each on the project's machine), which caps a
recorder at a few thousand messages a second. Here a message costs two list appends and a pack;
everything written once per chunk or per file (schemas, channels, chunk and message indexes,
statistics, summary, footer) goes through the ``mcap`` library's own record classes, so the layout
is the one its ``Writer`` produces and every MCAP reader (``mcap``, ``rosbags``, rosbag2) opens it.

Schemas and channels are written in the data section outside chunks, before any message that
uses them: a damaged chunk never takes the definitions of the other chunks with it.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from typing import IO, Any

import lz4.frame  # type: ignore[import-untyped]
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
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

__all__ = ["COMPRESSIONS", "McapFile"]

MAGIC = b"\x89MCAP0\r\n"
# opcode, record length, channel id, sequence, log time, publish time; then the data.
_MESSAGE = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = 2 + 4 + 8 + 8


def _compressor(name: str) -> Callable[[bytes], bytes]:
    if name == "zstd":
        return zstandard.ZstdCompressor(level=1).compress  # level 1: the recorder must keep up
    if name == "lz4":
        return lz4.frame.compress  # type: ignore[no-any-return]
    return bytes


COMPRESSIONS = ("none", "zstd", "lz4")


def _end(builder: RecordBuilder) -> bytes:
    return bytes(builder.end())  # type: ignore[no-untyped-call]  # mcap leaves it unannotated


class McapFile:
    """An MCAP file being written to ``stream``; ``finish()`` writes the summary and the footer."""

    def __init__(
        self, stream: IO[bytes], *, compression: str = "zstd", chunk_size: int = 1 << 20,
        profile: str = "ros2", library: str = "fingertip_sensors bag_writer",
    ) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression is {compression!r}; expected one of {', '.join(COMPRESSIONS)}")
        self._stream = stream
        self._compression = "" if compression == "none" else compression
        self._compress = _compressor(compression)
        self._chunk_size = chunk_size
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        # The open chunk: packed records, their byte count, per-channel (log time, offset) pairs.
        self._records: list[bytes] = []
        self._chunk_bytes = 0
        self._index: dict[int, list[int]] = {}
        self._chunk_start = 2**64 - 1
        self._chunk_end = 0
        self._start = 2**64 - 1
        self._end = 0
        self._message_count = 0
        self._written = 0
        self._finished = False
        self._emit(MAGIC)
        builder = RecordBuilder()
        Header(profile=profile, library=library).write(builder)
        self._emit(_end(builder))

    @property
    def size(self) -> int:
        """Bytes written to the stream plus the open chunk, uncompressed [B]."""
        return self._written + self._chunk_bytes

    @property
    def message_count(self) -> int:
        """Messages added so far."""
        return self._message_count

    @property
    def time_range(self) -> tuple[int, int]:
        """Log times of the earliest and the latest message [ns]; (0, 0) before the first."""
        if not self._message_count:
            return (0, 0)
        return (min(self._start, self._chunk_start), max(self._end, self._chunk_end))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Write a schema record; return its id (from 1)."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._write_record(schema)
        return int(schema.id)

    def add_channel(self, topic: str, encoding: str, schema_id: int, metadata: dict[str, str]) -> int:
        """Write a channel record; return its id (from 1)."""
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=encoding,
                          schema_id=schema_id, metadata=dict(metadata))
        self._channels.append(channel)
        self._counts[channel.id] = 0
        self._write_record(channel)
        return int(channel.id)

    def add_message(self, channel_id: int, log_time: int, publish_time: int, sequence: int,
                    data: bytes) -> None:
        """Append one message to the open chunk (written out once the chunk is full)."""
        size = len(data)
        self._records.append(_MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_FIXED + size, channel_id,
                                           sequence & 0xFFFFFFFF, log_time, publish_time))
        self._records.append(data)
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = []
        index.append(log_time)
        index.append(self._chunk_bytes)
        self._chunk_bytes += 9 + _MESSAGE_FIXED + size
        self._chunk_start = min(self._chunk_start, log_time)
        self._chunk_end = max(self._chunk_end, log_time)
        self._counts[channel_id] += 1
        self._message_count += 1
        if self._chunk_bytes >= self._chunk_size:
            self._finish_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record (indexed in the summary)."""
        self._finish_chunk()
        offset = self._written
        self._write_record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._written - offset, name=name))

    def flush(self) -> None:
        """Close the open chunk and hand every byte so far to the operating system."""
        self._finish_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """Write the last chunk, the summary (schemas, channels, statistics, indexes) and the footer."""
        if self._finished:
            return
        self._finish_chunk()
        self._write_record(DataEnd(data_section_crc=0))
        summary_start = self._written
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []
        groups: list[tuple[int, list[Any]]] = [
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [self._statistics()]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        for opcode, records in groups:
            if not records:
                continue
            group_start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + group_start,
                                         group_length=builder.count - group_start))
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = _end(builder)
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        self._emit(summary)
        footer = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=crc).write(footer)
        self._emit(_end(footer))
        self._emit(MAGIC)
        self._stream.flush()
        self._finished = True

    # --- internals ----------------------------------------------------------------------------
    def _statistics(self) -> Statistics:
        start, end = self.time_range
        return Statistics(
            attachment_count=0, channel_count=len(self._channels),
            channel_message_counts=dict(self._counts), chunk_count=len(self._chunk_indexes),
            message_count=self._message_count, message_end_time=end, message_start_time=start,
            metadata_count=len(self._metadata_indexes), schema_count=len(self._schemas))

    def _finish_chunk(self) -> None:
        if not self._records:
            return
        raw = b"".join(self._records)
        compressed = self._compress(raw)
        start, end = self._chunk_start, self._chunk_end
        chunk_offset = self._written
        builder = RecordBuilder()
        Chunk(compression=self._compression, data=compressed, message_start_time=start,
              message_end_time=end, uncompressed_crc=zlib.crc32(raw),
              uncompressed_size=len(raw)).write(builder)
        chunk_bytes = _end(builder)
        self._emit(chunk_bytes)
        index_start = self._written
        index_offsets: dict[int, int] = {}
        parts: list[bytes] = []
        position = index_start
        for channel_id, pairs in self._index.items():
            body = struct.pack(f"<HI{len(pairs)}Q", channel_id, 8 * len(pairs), *pairs)
            index_offsets[channel_id] = position
            parts.append(struct.pack("<BQ", Opcode.MESSAGE_INDEX, len(body)))
            parts.append(body)
            position += 9 + len(body)
        self._emit(b"".join(parts))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_offset,
            chunk_length=len(chunk_bytes), message_index_offsets=index_offsets,
            message_index_length=self._written - index_start, compression=self._compression,
            compressed_size=len(compressed), uncompressed_size=len(raw)))
        self._start = min(self._start, start)
        self._end = max(self._end, end)
        self._records = []
        self._index = {}
        self._chunk_bytes = 0
        self._chunk_start = 2**64 - 1
        self._chunk_end = 0

    def _write_record(self, record: Any) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._emit(_end(builder))

    def _emit(self, data: bytes) -> None:
        self._stream.write(data)
        self._written += len(data)
