"""Open, validate and iterate rosbag2 bags (MCAP and sqlite3, metadata versions 8 and 9).

Pure Python; no rclpy, so the replay node, the tests, the generator and ``bag_reindex`` share one
reader. Messages stay as the recorded CDR bytes: nothing here deserialises them.

A rosbag2 bag is a directory holding ``metadata.yaml`` and storage files; a bare ``.mcap`` or
``.db3`` file, or a directory whose ``metadata.yaml`` is missing (a recorder killed hard), is read
too. Each storage file is read on its own and the files are merged in time order.

MCAP files are read here, chunk by chunk, through the summary's chunk index; a file whose footer
or summary is missing or damaged (truncated, still being written, killed) is scanned record by
record instead. A chunk that does not decompress or fails its CRC is skipped and reported with
its file and byte offset, and the rest plays. sqlite3 files are read with ``rosbags``.

What a bag claims and what it holds are compared: a ``metadata.yaml`` that names a file that is
not there, a storage file it does not name, or message counts that differ from the files' own
are reported in ``Bag.problems`` (the replay logs each), never silently ignored.
"""

from __future__ import annotations

import heapq
import io
import struct
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import lz4.frame  # type: ignore[import-untyped]
import yaml
import zstandard
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.metadata import parse_qos

__all__ = [
    "Bag",
    "BagError",
    "BagMessage",
    "Damage",
    "McapFileReader",
    "TopicInfo",
    "Truncation",
    "chunk_messages",
    "open_bag",
    "storage_files",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")
_FOOTER = struct.Struct("<BQQQI")
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_CHUNK_INDEX, _OP_STATISTICS, _OP_DATA_END = 8, 0x0B, 0x0F
# A record longer than this in a damaged file is taken as a broken length field.
_RECORD_LIMIT = 1 << 31


class BagError(Exception):
    """A bag that cannot be opened or played; the message names the input and what was expected."""


@dataclass(frozen=True)
class TopicInfo:
    """One recorded topic: its type, stored definition, offered QoS and message count."""

    name: str
    msgtype: str
    msgdef: str
    msgdef_encoding: str  # "ros2msg", "ros2idl" or "" when the bag stores no definition
    type_hash: str
    qos: tuple[Qos, ...]
    message_count: int


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, receive time stamp [ns] and the serialized CDR bytes."""

    topic: str
    timestamp: int
    data: bytes


@dataclass(frozen=True)
class Truncation:
    """Where the reading of a damaged MCAP file stopped."""

    file: Path
    offset: int  # bytes of the file read before the first unreadable record [B]
    size: int  # file size [B]
    reason: str

    def describe(self) -> str:
        """A sentence for logs: which file, where it stopped and why."""
        return (
            f"{self.file} is truncated or damaged: read up to byte {self.offset} of {self.size} "
            f"({self.reason}); playing what was readable before that"
        )


@dataclass(frozen=True)
class Damage:
    """A chunk of an MCAP file that cannot be read; its messages are skipped."""

    file: Path
    offset: int  # where the chunk record starts in the file [B]
    messages: int  # messages the chunk index says it held (0 when unknown)
    reason: str

    def describe(self) -> str:
        """A sentence for logs: which file, where, why, and what is skipped."""
        lost = f"{self.messages} messages" if self.messages else "its messages"
        return f"{self.file}: the chunk at byte {self.offset} is unreadable ({self.reason}); skipping {lost}"


@dataclass(frozen=True)
class _ChunkRef:
    offset: int
    length: int
    start: int
    end: int
    count: int  # messages per the index (0: unknown)


class McapFileReader:
    """One MCAP file: schemas, channels, chunk references, counts. Reads chunks on demand.

    With a readable summary everything comes from it; otherwise the records are scanned from the
    start (each chunk decompressed once, to count its messages) up to the first broken framing."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size = path.stat().st_size
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.channels: dict[int, tuple[str, int, dict[str, str]]] = {}
        self.chunks: list[_ChunkRef] = []
        self.loose: list[tuple[int, int, int, bytes]] = []  # messages outside chunks
        self.counts: dict[int, int] = {}
        self.truncation: Truncation | None = None
        self.damages: list[Damage] = []
        with path.open("rb") as handle:
            if not self._read_summary(handle):
                self._scan(handle)

    # --- opening ------------------------------------------------------------------------------
    def _read_summary(self, handle: IO[bytes]) -> bool:
        """Schemas, channels, chunk index and counts from the summary; False when unusable."""
        from mcap.records import ChunkIndex, Statistics  # noqa: PLC0415

        tail = _FOOTER.size + len(MCAP_MAGIC)
        if self.size < len(MCAP_MAGIC) + tail:
            return False
        handle.seek(self.size - tail)
        end = handle.read(tail)
        if end[-8:] != MCAP_MAGIC:
            return False
        opcode, length, summary_start, _, _ = _FOOTER.unpack(end[: _FOOTER.size])
        if opcode != _OP_FOOTER or length != 20 or not 0 < summary_start < self.size - tail:
            return False
        handle.seek(summary_start)
        summary = handle.read(self.size - tail - summary_start)
        stats: Any = None
        try:
            for opcode, body in _records(summary):
                if opcode == _OP_STATISTICS:
                    stats = _parse(Statistics, body)
                elif opcode == _OP_CHUNK_INDEX:
                    index = _parse(ChunkIndex, body)
                    self.chunks.append(_ChunkRef(index.chunk_start_offset, index.chunk_length,
                                                 index.message_start_time, index.message_end_time, 0))
                else:
                    self._definition(opcode, body)
        except Exception:  # the summary does not parse: read the data section instead
            self.schemas, self.channels, self.chunks = {}, {}, []
            return False
        if stats is None or (stats.message_count and not self.chunks):
            # No counts, or messages outside chunks: only a scan finds them.
            self.schemas, self.channels, self.chunks = {}, {}, []
            return False
        self.counts = {int(k): int(v) for k, v in stats.channel_message_counts.items()}
        return True

    def _scan(self, handle: IO[bytes]) -> None:
        """Walk the records from the start; count each chunk's messages; stop where framing breaks."""
        handle.seek(0)
        if handle.read(8) != MCAP_MAGIC:
            self.truncation = Truncation(self.path, 0, self.size, "no MCAP magic at the start")
            return
        offset = 8
        while True:
            head = handle.read(_RECORD.size)
            if not head:
                self.truncation = Truncation(self.path, offset, self.size,
                                             "end of file before the MCAP footer")
                return
            if len(head) < _RECORD.size:
                self.truncation = Truncation(self.path, offset, self.size,
                                             "end of file inside a record header")
                return
            opcode, length = _RECORD.unpack(head)
            if length > _RECORD_LIMIT or offset + _RECORD.size + length > self.size:
                self.truncation = Truncation(
                    self.path, offset, self.size,
                    f"a record of {length} B (opcode {opcode:#04x}) runs past the end of the file")
                return
            body = handle.read(length)
            if opcode in (_OP_FOOTER, _OP_DATA_END):
                return
            try:
                if opcode in (_OP_SCHEMA, _OP_CHANNEL):
                    self._definition(opcode, body)
                elif opcode == _OP_CHUNK:
                    start, end = _CHUNK_HEAD.unpack_from(body)[:2]
                    messages = chunk_messages(body, self._definition)
                    for channel_id, *_ in messages:
                        self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
                    self.chunks.append(_ChunkRef(offset, _RECORD.size + length, start, end, len(messages)))
                elif opcode == _OP_MESSAGE:
                    channel_id, _, log_time, _ = _MESSAGE.unpack_from(body)
                    self.loose.append((log_time, channel_id, len(self.loose), body[_MESSAGE.size:]))
                    self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
            except Exception as err:  # a record whose framing is sound but whose content is not
                self.damages.append(Damage(self.path, offset, 0, _reason(err)))
            offset += _RECORD.size + length

    def _definition(self, opcode: int, body: bytes) -> None:
        """Keep a schema or channel record (other opcodes are ignored)."""
        from mcap.records import Channel, Schema  # noqa: PLC0415

        if opcode == _OP_SCHEMA:
            schema = _parse(Schema, body)
            self.schemas[schema.id] = (schema.name, schema.encoding, schema.data.decode())
        elif opcode == _OP_CHANNEL:
            channel = _parse(Channel, body)
            self.channels[channel.id] = (channel.topic, channel.schema_id, dict(channel.metadata))

    # --- reading ------------------------------------------------------------------------------
    def messages(
        self, channel_ids: set[int], lo: int, hi: int, on_damage: Callable[[Damage], None] | None
    ) -> Iterator[tuple[int, int, bytes]]:
        """(log time, channel id, data) with lo <= log time < hi, in time order."""
        chunks = sorted((c for c in self.chunks if c.end >= lo and c.start < hi),
                        key=lambda c: (c.start, c.offset))
        heap: list[tuple[int, int, int, list[tuple[int, int, int, bytes]]]] = []
        loose = sorted(m for m in self.loose if m[1] in channel_ids and lo <= m[0] < hi)
        if loose:
            heap.append((loose[0][0], -1, 0, loose))
        order = 0
        with self.path.open("rb") as handle:
            i = 0
            while i < len(chunks) or heap:
                # Load every chunk that may hold a message earlier than the earliest one loaded.
                while i < len(chunks) and (not heap or chunks[i].start <= heap[0][0]):
                    ref = chunks[i]
                    i += 1
                    rows = self._load(handle, ref, channel_ids, lo=lo, hi=hi, on_damage=on_damage)
                    if rows:
                        heapq.heappush(heap, (rows[0][0], order, 0, rows))
                        order += 1
                if not heap:
                    continue
                _, key, pos, rows = heap[0]
                row = rows[pos]
                if pos + 1 < len(rows):
                    heapq.heapreplace(heap, (rows[pos + 1][0], key, pos + 1, rows))
                else:
                    heapq.heappop(heap)
                yield row[0], row[1], row[3]

    def _load(
        self, handle: IO[bytes], ref: _ChunkRef, channel_ids: set[int], *, lo: int, hi: int,
        on_damage: Callable[[Damage], None] | None,
    ) -> list[tuple[int, int, int, bytes]]:
        try:
            handle.seek(ref.offset)
            record = handle.read(ref.length)
            if len(record) < ref.length:
                raise ValueError(f"the file ends {ref.length - len(record)} B before the chunk does")
            opcode, length = _RECORD.unpack_from(record)
            if opcode != _OP_CHUNK:
                raise ValueError(f"the index points at a record of opcode {opcode:#04x}, not a chunk")
            messages = chunk_messages(record[_RECORD.size: _RECORD.size + length])
        except Exception as err:  # decompression, CRC or framing: skip the chunk, say where
            damage = Damage(self.path, ref.offset, ref.count, _reason(err))
            if damage not in self.damages:
                self.damages.append(damage)
            if on_damage is not None:
                on_damage(damage)
            return []
        rows = [(t, c, n, d) for n, (c, t, d, _, _) in enumerate(messages)
                if c in channel_ids and lo <= t < hi]
        rows.sort(key=lambda r: (r[0], r[2]))  # stable: equal stamps keep their order in the chunk
        return rows


def _records(data: bytes) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of each record in ``data``; raises when one runs past the end."""
    pos, total = 0, len(data)
    while pos < total:
        opcode, length = _RECORD.unpack_from(data, pos)
        pos += _RECORD.size
        if pos + length > total:
            raise ValueError(f"a record of opcode {opcode:#04x} runs past the end of its section")
        yield opcode, data[pos: pos + length]
        pos += length


def _parse(cls: Any, body: bytes) -> Any:
    """One record of the ``mcap`` library's class ``cls`` from its body."""
    from mcap.data_stream import ReadDataStream  # noqa: PLC0415

    return cls.read(ReadDataStream(io.BytesIO(body)))


def chunk_messages(
    body: bytes, definitions: Callable[[int, bytes], None] | None = None
) -> list[tuple[int, int, bytes, int, int]]:
    """(channel id, log time, data, sequence, publish time) of the messages of one chunk record's
    body; schema and channel
    records inside it go to ``definitions``. Raises when the chunk does not decompress, fails its
    CRC or its records do not fit."""
    _, _, size, crc = _CHUNK_HEAD.unpack_from(body)
    pos = _CHUNK_HEAD.size
    (name_len,) = struct.unpack_from("<I", body, pos)
    compression = bytes(body[pos + 4: pos + 4 + name_len]).decode()
    pos += 4 + name_len
    (data_len,) = struct.unpack_from("<Q", body, pos)
    data = body[pos + 8: pos + 8 + data_len]
    if len(data) != data_len:
        raise ValueError(f"chunk data of {data_len} B announced, {len(data)} B present")
    if compression == "zstd":
        raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    elif compression == "lz4":
        raw = lz4.frame.decompress(data)
    elif compression == "":
        raw = bytes(data)
    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    if len(raw) != size:
        raise ValueError(f"chunk decompressed to {len(raw)} B, its header says {size} B")
    if crc and zlib.crc32(raw) != crc:
        raise ValueError("chunk CRC mismatch")
    out: list[tuple[int, int, bytes, int, int]] = []
    pos, total = 0, len(raw)
    unpack_record, unpack_message = _RECORD.unpack_from, _MESSAGE.unpack_from
    while pos < total:
        opcode, length = unpack_record(raw, pos)
        pos += 9
        if pos + length > total:
            raise ValueError("a record runs past the end of its chunk")
        if opcode == _OP_MESSAGE:
            channel_id, sequence, log_time, publish_time = unpack_message(raw, pos)
            out.append((channel_id, log_time, raw[pos + 22: pos + length], sequence, publish_time))
        elif definitions is not None and opcode in (_OP_SCHEMA, _OP_CHANNEL):
            definitions(opcode, raw[pos: pos + length])
        pos += length
    return out


def _reason(err: Exception) -> str:
    return f"{type(err).__name__}: {err}" if str(err) else type(err).__name__


class _Source:
    """One storage file as the bag reads it."""

    path: Path
    topics: dict[str, TopicInfo]
    truncation: Truncation | None = None
    damages: list[Damage]

    def messages(
        self, topics: set[str], lo: int, hi: int, on_damage: Callable[[Damage], None] | None
    ) -> Iterator[BagMessage]:
        raise NotImplementedError

    @property
    def time_range(self) -> tuple[int, int]:
        raise NotImplementedError

    def close(self) -> None:
        """Release the file."""


class _McapSource(_Source):
    def __init__(self, path: Path, fallback: dict[str, TopicInfo]) -> None:
        self.path = path
        self._file = McapFileReader(path)
        self.truncation = self._file.truncation
        self.damages = self._file.damages
        self._topic_of: dict[int, str] = {}
        self.topics = {}
        for channel_id, (topic, schema_id, metadata) in self._file.channels.items():
            name, encoding, text = self._file.schemas.get(schema_id, ("", "", ""))
            known = fallback.get(topic)
            if not name and known is None:
                raise BagError(
                    f"{path}: topic {topic} has no schema; expected a ros2 MCAP with message schemas")
            qos = tuple(parse_qos(metadata.get("offered_qos_profiles", "")))
            info = TopicInfo(
                name=topic,
                msgtype=name or (known.msgtype if known else ""),
                msgdef=text,
                msgdef_encoding=encoding,
                type_hash=metadata.get("topic_type_hash", "") or (known.type_hash if known else ""),
                qos=qos or (known.qos if known else ()),
                message_count=self._file.counts.get(channel_id, 0),
            )
            self._topic_of[channel_id] = topic
            self.topics[topic] = _merge_topic(self.topics.get(topic), info, path)

    @property
    def time_range(self) -> tuple[int, int]:
        times = [(c.start, c.end) for c in self._file.chunks] + [(m[0], m[0]) for m in self._file.loose]
        if not times:
            return (0, 0)
        return (min(t[0] for t in times), max(t[1] for t in times))

    def messages(
        self, topics: set[str], lo: int, hi: int, on_damage: Callable[[Damage], None] | None
    ) -> Iterator[BagMessage]:
        ids = {c for c, t in self._topic_of.items() if t in topics}
        if not ids:
            return
        topic_of = self._topic_of
        for stamp, channel_id, data in self._file.messages(ids, lo, hi, on_damage):
            yield BagMessage(topic_of[channel_id], stamp, data)


class _SqliteSource(_Source):
    def __init__(self, path: Path) -> None:
        self.path = path
        self.damages = []
        try:
            self._reader: Reader | None = Reader(path)
            self._reader.open()
        except Exception as err:  # rosbags raises several unrelated types for damaged input
            raise BagError(f"cannot read bag {str(path)!r} (sqlite3): {err}") from err
        self.topics = {}
        for connection in self._reader.connections:
            ext: Any = connection.ext
            encoding = {"MSG": "ros2msg", "IDL": "ros2idl"}.get(connection.msgdef.format.name, "")
            info = TopicInfo(
                name=connection.topic,
                msgtype=connection.msgtype,
                msgdef=connection.msgdef.data,
                msgdef_encoding=encoding,
                type_hash=connection.digest,
                qos=tuple(getattr(ext, "offered_qos_profiles", ())),
                message_count=connection.msgcount,
            )
            self.topics[connection.topic] = _merge_topic(self.topics.get(connection.topic), info, path)

    @property
    def time_range(self) -> tuple[int, int]:
        assert self._reader is not None
        if not self._reader.message_count:
            return (0, 0)
        return (self._reader.start_time, self._reader.end_time - 1)

    def messages(
        self, topics: set[str], lo: int, hi: int, on_damage: Callable[[Damage], None] | None
    ) -> Iterator[BagMessage]:
        if self._reader is None:
            raise BagError(f"bag file {self.path} is closed")
        connections = [c for c in self._reader.connections if c.topic in topics]
        if not connections:
            return
        # sqlite3 takes int64 bounds only: the open ends of the window are None.
        start = lo if lo > -(2**63) else None
        stop = hi if hi < 2**63 else None
        for connection, timestamp, data in self._reader.messages(connections, start, stop):
            yield BagMessage(connection.topic, timestamp, bytes(data))

    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()


def _merge_topic(old: TopicInfo | None, new: TopicInfo, path: Path) -> TopicInfo:
    """One topic seen in several channels or files: one type, counts added up."""
    if old is None:
        return new
    if old.msgtype != new.msgtype:
        # The replay publishes one stream per topic; two types on one topic have no faithful replay.
        raise BagError(
            f"{path}: topic {new.name} has type {new.msgtype} here and {old.msgtype} elsewhere; "
            "expected one type per topic"
        )
    return TopicInfo(old.name, old.msgtype, old.msgdef or new.msgdef,
                     old.msgdef_encoding or new.msgdef_encoding, old.type_hash or new.type_hash,
                     old.qos or new.qos, old.message_count + new.message_count)


@dataclass
class Bag:
    """An opened bag: metadata plus message iteration in time order. Use as a context manager."""

    path: Path
    storage: str  # "mcap" or "sqlite3"
    version: int | None  # rosbag2 metadata version, None without metadata.yaml
    topics: dict[str, TopicInfo]
    start_ns: int
    end_ns: int  # time stamp of the last message [ns]
    message_count: int
    truncation: Truncation | None = None
    problems: list[str] = field(default_factory=list)
    """What the bag claims and does not hold, and damage found on opening: one sentence each."""
    files: list[Path] = field(default_factory=list)
    _sources: list[_Source] = field(default_factory=list, repr=False)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message [s]."""
        return (self.end_ns - self.start_ns) * 1e-9 if self.message_count else 0.0

    @property
    def damages(self) -> list[Damage]:
        """Unreadable chunks found so far (on opening or while reading)."""
        return [d for s in self._sources for d in s.damages]

    @property
    def truncations(self) -> list[Truncation]:
        """Every file whose reading stopped early."""
        return [s.truncation for s in self._sources if s.truncation is not None]

    def messages(
        self,
        topics: Sequence[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
        on_damage: Callable[[Damage], None] | None = None,
    ) -> Iterator[BagMessage]:
        """Messages of ``topics`` (all when None) with ``start_ns <= timestamp < stop_ns``, in time
        order. ``on_damage`` hears of each unreadable chunk as the reading reaches it."""
        wanted = set(self.topics if topics is None else topics)
        if unknown := wanted - self.topics.keys():
            raise BagError(
                f"topics {sorted(unknown)} are not in bag {self.path}; it has {sorted(self.topics)}"
            )
        if not self._sources:
            raise BagError(f"bag {self.path} is closed")
        lo = -(2**63) if start_ns is None else start_ns
        hi = 2**63 if stop_ns is None else stop_ns
        streams = [s.messages(wanted, lo, hi, on_damage) for s in self._sources]
        if len(streams) == 1:
            yield from streams[0]
        else:
            yield from heapq.merge(*streams, key=lambda m: m.timestamp)

    def close(self) -> None:
        """Release the storage files."""
        sources, self._sources = self._sources, []
        for source in sources:
            source.close()

    def __enter__(self) -> Bag:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def open_bag(path: str | Path) -> Bag:
    """Open a rosbag2 directory or a bare ``.mcap``/``.db3`` file; raise ``BagError`` with the reason."""
    bag_path = Path(path)
    if not bag_path.exists():
        raise BagError(
            f"bag path {str(bag_path)!r} does not exist; expected a rosbag2 directory or a .mcap/.db3 file"
        )
    problems: list[str] = []
    meta = _read_metadata(bag_path)
    files = _files_to_read(bag_path, meta, problems)
    storages = {_storage_of(f) for f in files}
    if len(storages) > 1:
        raise BagError(f"bag {str(bag_path)!r} mixes storage formats {sorted(storages)}; expected one")
    storage = storages.pop()
    fallback = meta.topics if meta else {}
    sources: list[_Source] = []
    try:
        for file in files:
            sources.append(_McapSource(file, fallback) if storage == "mcap" else _SqliteSource(file))
    except Exception:
        for source in sources:
            source.close()
        raise
    topics: dict[str, TopicInfo] = {}
    for source in sources:
        for info in source.topics.values():
            topics[info.name] = _merge_topic(topics.get(info.name), info, source.path)
    count = sum(t.message_count for t in topics.values())
    ranges = [s.time_range for s in sources if any(t.message_count for t in s.topics.values())]
    truncations = [s.truncation for s in sources if s.truncation is not None]
    for truncation in truncations:
        problems.append(truncation.describe())
    for source in sources:
        problems.extend(d.describe() for d in source.damages)
    if meta is not None:
        problems.extend(_count_problems(bag_path, meta, topics, bool(truncations or meta.missing)))
    if count == 0 and (truncations or any(s.damages for s in sources)):
        reason = truncations[0].reason if truncations else sources[0].damages[0].reason
        for source in sources:
            source.close()
        raise BagError(f"cannot read bag {str(bag_path)!r}: no readable message ({reason})")
    return Bag(
        path=bag_path,
        storage=storage,
        version=meta.version if meta else None,
        topics=topics,
        start_ns=min(r[0] for r in ranges) if ranges else 0,
        end_ns=max(r[1] for r in ranges) if ranges else 0,
        message_count=count,
        truncation=truncations[0] if truncations else None,
        problems=problems,
        files=files,
        _sources=sources,
    )


def storage_files(path: Path) -> list[Path]:
    """The storage files of a bag directory in rosbag2's order (``NAME_0``, ``NAME_1``, ... ``NAME_10``)."""
    def key(file: Path) -> tuple[str, int, str]:
        stem, _, index = file.stem.rpartition("_")
        return (stem, int(index), file.name) if index.isdigit() else (file.stem, -1, file.name)

    return sorted([*path.glob("*.mcap"), *path.glob("*.db3")], key=key)


@dataclass
class _Metadata:
    file: Path
    version: int
    files: list[str]
    message_count: int
    topics: dict[str, TopicInfo]
    missing: list[str]


def _read_metadata(path: Path) -> _Metadata | None:
    meta = path / "metadata.yaml"
    if not (path.is_dir() and meta.exists()):
        return None
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
        version = int(info["version"])
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise BagError(
            f"{meta} is not rosbag2 metadata ({err}); expected key rosbag2_bagfile_information.version"
        ) from err
    if version not in (8, 9):
        # Older versions lack fields (type hash, QoS layout) the replay relies on; newer ones are unknown.
        raise BagError(f"{meta}: rosbag2 metadata version {version} is not supported; supported are 8 and 9")
    try:
        files = [str(f) for f in info.get("relative_file_paths") or []]
        topics: dict[str, TopicInfo] = {}
        for entry in info.get("topics_with_message_count") or []:
            t = entry["topic_metadata"]
            offered = t.get("offered_qos_profiles") or ""
            topics[t["name"]] = TopicInfo(
                name=t["name"], msgtype=t["type"], msgdef="", msgdef_encoding="",
                type_hash=t.get("type_description_hash", ""),
                qos=tuple(parse_qos(offered if isinstance(offered, str) else yaml.safe_dump(offered))),
                message_count=int(entry.get("message_count", 0)),
            )
        count = int(info.get("message_count", 0))
    except (KeyError, TypeError, ValueError) as err:
        raise BagError(f"{meta}: {type(err).__name__} {err}; expected rosbag2 metadata fields") from err
    return _Metadata(meta, version, files, count, topics, [])


def _files_to_read(path: Path, meta: _Metadata | None, problems: list[str]) -> list[Path]:
    if path.is_file():
        if path.suffix not in (".mcap", ".db3"):
            raise BagError(f"bag file {str(path)!r} has suffix {path.suffix!r}; expected .mcap or .db3")
        return [path]
    present = storage_files(path)
    if meta is None:
        if not present:
            raise BagError(f"bag directory {str(path)!r} holds no .mcap or .db3 storage file")
        return present
    named = [path / f for f in meta.files]
    meta.missing = [f for f, p in zip(meta.files, named, strict=True) if not p.exists()]
    for name in meta.missing:
        problems.append(
            f"{meta.file} names storage file {name}, which is not there; its messages are missing")
    extra = [p for p in present if p not in named]
    for file in extra:
        problems.append(
            f"{file} is not named in {meta.file}; it is not played (run bag_reindex to include it)")
    found = [p for p in named if p.exists()]
    if not found:
        raise BagError(
            f"bag directory {str(path)!r}: none of the storage files its metadata.yaml names "
            f"({', '.join(meta.files) or 'none'}) is there"
        )
    return found


def _count_problems(path: Path, meta: _Metadata, topics: dict[str, TopicInfo], partial: bool) -> list[str]:
    """Where metadata.yaml's message counts differ from what the storage files hold."""
    out: list[str] = []
    held = sum(t.message_count for t in topics.values())
    if meta.message_count != held and not partial:
        out.append(f"{meta.file} says {meta.message_count} messages; the storage files hold {held}")
    for name, claimed in meta.topics.items():
        have = topics[name].message_count if name in topics else 0
        if claimed.message_count != have and not partial:
            out.append(f"{meta.file} says {claimed.message_count} messages on {name}; the files hold {have}")
    for name in sorted(topics.keys() - meta.topics.keys()):
        out.append(f"{meta.file} does not list topic {name}, which the storage files hold")
    return out


def _storage_of(file: Path) -> str:
    with file.open("rb") as handle:
        head = handle.read(16)
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(_SQLITE_MAGIC):
        return "sqlite3"
    raise BagError(
        f"{file} is neither MCAP nor sqlite3 (first bytes {head[:8]!r}); the file is corrupt or not a bag"
    )
