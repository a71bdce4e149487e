"""Open, validate and iterate rosbag2 bags (MCAP and sqlite3, metadata versions 8 and 9).

Pure Python on top of ``rosbags``; no rclpy, so the replay node, the tests and the generator share
one reader. Messages stay as the recorded CDR bytes: nothing here deserialises them.

A rosbag2 bag is a directory holding ``metadata.yaml`` and storage files; a bare ``.mcap`` or
``.db3`` file, or a directory whose ``metadata.yaml`` is missing (a recorder killed hard), is read
too. An MCAP file that ``rosbags`` refuses (no footer: truncated, or still being written) is
salvaged record by record with the independent ``mcap`` stream reader, and the bag says where the
salvage stopped.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import yaml
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.metadata import parse_qos

__all__ = ["Bag", "BagError", "BagMessage", "TopicInfo", "Truncation", "open_bag"]

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"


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
    """Where the salvage of a damaged MCAP file stopped."""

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


@dataclass
class Bag:
    """An opened bag: metadata plus message iteration in time order. Use as a context manager."""

    path: Path
    storage: str  # "mcap" or "sqlite3"
    version: int | None  # rosbag2 metadata version, None for a bare storage file
    topics: dict[str, TopicInfo]
    start_ns: int
    end_ns: int  # time stamp of the last message [ns]
    message_count: int
    truncation: Truncation | None = None
    _reader: Reader | None = field(default=None, repr=False)
    _salvaged: list[BagMessage] | None = field(default=None, repr=False)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message [s]."""
        return (self.end_ns - self.start_ns) * 1e-9 if self.message_count else 0.0

    def messages(
        self,
        topics: Sequence[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages of ``topics`` (all when None) with ``start_ns <= timestamp < stop_ns``, in time order."""
        wanted = set(self.topics if topics is None else topics)
        if unknown := wanted - self.topics.keys():
            raise BagError(
                f"topics {sorted(unknown)} are not in bag {self.path}; it has {sorted(self.topics)}"
            )
        lo = -(2**63) if start_ns is None else start_ns
        hi = 2**63 if stop_ns is None else stop_ns
        if self._salvaged is not None:
            for message in self._salvaged:
                if message.topic in wanted and lo <= message.timestamp < hi:
                    yield message
            return
        if self._reader is None:
            raise BagError(f"bag {self.path} is closed")
        connections = [c for c in self._reader.connections if c.topic in wanted]
        if not connections:
            return
        for connection, timestamp, data in self._reader.messages(connections, start_ns, stop_ns):
            yield BagMessage(connection.topic, timestamp, bytes(data))

    def close(self) -> None:
        """Release the storage files."""
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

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
    version = _metadata_version(bag_path)
    target = _reader_target(bag_path)
    storage = _storage_of(target if target.is_file() else _storage_files(bag_path)[0])
    try:
        reader = Reader(target)
        reader.open()
    except Exception as err:  # rosbags raises several unrelated types for damaged input
        mcap_files = [target] if target.is_file() else _storage_files(bag_path)
        if storage != "mcap":
            raise BagError(f"cannot read bag {str(bag_path)!r} ({storage}): {err}") from err
        return _salvage(bag_path, mcap_files, version, str(err))
    try:
        topics = _topics_of(reader)
    except Exception:
        reader.close()
        raise
    return Bag(
        path=bag_path,
        storage=storage,
        version=version,
        topics=topics,
        start_ns=reader.start_time if reader.message_count else 0,
        end_ns=reader.end_time - 1 if reader.message_count else 0,
        message_count=reader.message_count,
        _reader=reader,
    )


def _metadata_version(path: Path) -> int | None:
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
    return version


def _storage_files(path: Path) -> list[Path]:
    files = sorted([*path.glob("*.mcap"), *path.glob("*.db3")])
    if not files:
        raise BagError(f"bag directory {str(path)!r} holds no .mcap or .db3 storage file")
    return files


def _reader_target(path: Path) -> Path:
    if path.is_file():
        if path.suffix not in (".mcap", ".db3"):
            raise BagError(f"bag file {str(path)!r} has suffix {path.suffix!r}; expected .mcap or .db3")
        return path
    if (path / "metadata.yaml").exists():
        return path
    files = _storage_files(path)
    if len(files) != 1:
        raise BagError(
            f"bag directory {str(path)!r} has no metadata.yaml and {len(files)} storage files; expected one"
        )
    return files[0]


def _storage_of(file: Path) -> str:
    with file.open("rb") as handle:
        head = handle.read(16)
    if head.startswith(_MCAP_MAGIC):
        return "mcap"
    if head.startswith(_SQLITE_MAGIC):
        return "sqlite3"
    raise BagError(
        f"{file} is neither MCAP nor sqlite3 (first bytes {head[:8]!r}); the file is corrupt or not a bag"
    )


def _topics_of(reader: Reader) -> dict[str, TopicInfo]:
    topics: dict[str, TopicInfo] = {}
    for connection in reader.connections:
        if connection.topic in topics:
            # The replay publishes one stream per topic; two types on one topic have no faithful replay.
            raise BagError(
                f"topic {connection.topic} appears in more than one connection; expected one per topic"
            )
        ext: Any = connection.ext
        encoding = {"MSG": "ros2msg", "IDL": "ros2idl"}.get(connection.msgdef.format.name, "")
        topics[connection.topic] = TopicInfo(
            name=connection.topic,
            msgtype=connection.msgtype,
            msgdef=connection.msgdef.data,
            msgdef_encoding=encoding,
            type_hash=connection.digest,
            qos=tuple(getattr(ext, "offered_qos_profiles", ())),
            message_count=connection.msgcount,
        )
    return topics


def _salvage(path: Path, files: list[Path], version: int | None, first_error: str) -> Bag:
    """Read what is readable from damaged MCAP files, in file order, with the independent mcap reader."""
    schemas: dict[int, tuple[str, str, str]] = {}
    channels: dict[int, tuple[str, int, dict[str, str]]] = {}
    streams: list[list[BagMessage]] = []
    truncation: Truncation | None = None
    for file in files:
        messages, stop = _salvage_file(file, schemas, channels)
        streams.append(messages)
        if stop is not None and truncation is None:
            truncation = stop
    merged = list(heapq.merge(*streams, key=lambda m: m.timestamp))
    if not merged:
        reason = truncation.reason if truncation else first_error
        raise BagError(f"cannot read bag {str(path)!r}: no readable message ({reason})")
    topics: dict[str, TopicInfo] = {}
    counts: dict[str, int] = {}
    for message in merged:
        counts[message.topic] = counts.get(message.topic, 0) + 1
    for topic, schema_id, metadata in channels.values():
        name, encoding, text = schemas.get(schema_id, ("", "", ""))
        if not name:
            raise BagError(f"{path}: topic {topic} has no schema; expected a ros2 MCAP with message schemas")
        topics[topic] = TopicInfo(
            name=topic,
            msgtype=name,
            msgdef=text,
            msgdef_encoding=encoding,
            type_hash=metadata.get("topic_type_hash", ""),
            qos=tuple(parse_qos(metadata.get("offered_qos_profiles", ""))),
            message_count=counts.get(topic, 0),
        )
    return Bag(
        path=path,
        storage="mcap",
        version=version,
        topics=topics,
        start_ns=merged[0].timestamp,
        end_ns=merged[-1].timestamp,
        message_count=len(merged),
        truncation=truncation,
        _salvaged=merged,
    )


def _salvage_file(
    file: Path,
    schemas: dict[int, tuple[str, str, str]],
    channels: dict[int, tuple[str, int, dict[str, str]]],
) -> tuple[list[BagMessage], Truncation | None]:
    from mcap.records import Channel, Footer, Message, Schema  # noqa: PLC0415
    from mcap.stream_reader import StreamReader  # noqa: PLC0415

    size = file.stat().st_size
    messages: list[BagMessage] = []
    with file.open("rb") as handle:
        offset = 0
        try:
            for record in StreamReader(handle, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = (record.name, record.encoding, record.data.decode())
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, record.schema_id, dict(record.metadata))
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        raise BagError(f"message on unknown channel {record.channel_id}")
                    messages.append(BagMessage(channel[0], record.log_time, bytes(record.data)))
                elif isinstance(record, Footer):
                    return _in_time_order(messages), None
                offset = handle.tell()
        except Exception as err:  # any decoding failure ends the readable part of the file
            reason = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
            return _in_time_order(messages), Truncation(file, offset, size, reason)
    return _in_time_order(messages), Truncation(file, offset, size, "end of file before the MCAP footer")


def _in_time_order(messages: list[BagMessage]) -> list[BagMessage]:
    # Stable: equal time stamps keep their order in the file, as the indexed reader keeps them.
    return sorted(messages, key=lambda m: m.timestamp)
