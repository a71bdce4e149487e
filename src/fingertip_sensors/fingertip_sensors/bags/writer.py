"""Write a rosbag2 bag (metadata version 9, MCAP storage) incrementally, flushing and splitting.

A bag is a directory ``NAME/`` holding ``NAME_0.mcap``, ``NAME_1.mcap``, ... (a new file when the
current one reaches ``max_bag_size`` bytes or spans ``max_bag_duration``, or on ``split()``, as
``ros2 bag record`` splits) and ``metadata.yaml``. Each file is a complete MCAP in the layout
``ros2 bag record -s mcap`` produces: profile ``ros2``, one ``ros2msg`` schema per type (full
definition, dependencies appended), channels carrying ``offered_qos_profiles`` and
``topic_type_hash`` metadata, and a ``rosbag2`` metadata record. ``flush()`` closes the current
chunk and hands everything to the operating system, so a process killed hard loses only what came
after the last flush; its last file then has no footer, there is no ``metadata.yaml``, and
``bags.reindex`` (the ``bag_reindex`` command) makes a complete bag of what is on disk.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import yaml
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9

from fingertip_sensors.bags.mcap_file import COMPRESSIONS, McapFile
from fingertip_sensors.bags.reader import BagError

__all__ = ["FileSummary", "McapBagWriter", "bag_metadata", "dump_yaml"]


@dataclass
class _Topic:
    name: str
    msgtype: str
    msgdef: str
    type_hash: str
    qos: tuple[Qos, ...]
    channel_id: int = 0
    count: int = 0


@dataclass
class FileSummary:
    """One finished storage file as ``metadata.yaml`` lists it."""

    path: str
    start_ns: int
    end_ns: int
    message_count: int


class McapBagWriter:
    """A rosbag2 MCAP bag being written. Create, ``add_topic``, ``write``, ``flush``, ``close``.

    ``max_bag_size`` [B] and ``max_bag_duration_ns`` (0: no limit) split the bag into files as
    rosbag2 does: a file is closed once it holds that many bytes, or before a message that would
    make it span more than that duration.
    """

    def __init__(
        self,
        path: str | Path,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        *,
        ros_distro: str = "kilted",
        max_bag_size: int = 0,
        max_bag_duration_ns: int = 0,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f"compression is {compression!r}; expected one of {', '.join(COMPRESSIONS)}")
        if chunk_size < 1024:
            raise BagError(f"chunk_size is {chunk_size} B; expected >= 1024 B")
        if max_bag_size < 0 or max_bag_duration_ns < 0:
            raise BagError("max_bag_size and max_bag_duration must be >= 0 (0: no split)")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"output {str(self.path)!r} exists already; expected a new directory name")
        try:
            self.path.mkdir(parents=True)
        except OSError as err:
            raise BagError(f"cannot create the output directory {str(self.path)!r}: {err.strerror}") from err
        self._compression = compression
        self._chunk_size = chunk_size
        self._ros_distro = ros_distro
        self._max_size = max_bag_size
        self._max_duration = max_bag_duration_ns
        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._finished: list[FileSummary] = []
        self._stream: IO[bytes] | None = None
        self._file: McapFile | None = None
        self._file_start: int | None = None
        self._closed = False
        self.custom_data: dict[str, str] = {}
        self._open_file()

    # --- what has been written -----------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.count for t in self._topics.values())

    @property
    def topic_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {t.name: t.count for t in self._topics.values()}

    @property
    def storage_file(self) -> Path:
        """The storage file being written (the last one after ``close``)."""
        return self.path / f"{self.path.name}_{len(self._finished) - (1 if self._closed else 0)}.mcap"

    @property
    def files(self) -> list[Path]:
        """Every storage file so far, in order."""
        count = len(self._finished) + (0 if self._closed else 1)
        return [self.path / f"{self.path.name}_{i}.mcap" for i in range(count)]

    @property
    def topics(self) -> list[str]:
        """Topics added so far."""
        return list(self._topics)

    # --- writing -------------------------------------------------------------------------
    def add_topic(
        self, topic: str, msgtype: str, msgdef: str, type_hash: str, qos: Sequence[Qos] = ()
    ) -> None:
        """Declare a topic before writing to it: type, ``ros2msg`` definition, RIHS01 hash, offered QoS."""
        file = self._open()
        if topic in self._topics:
            raise BagError(f"topic {topic} was added already with type {self._topics[topic].msgtype}")
        entry = _Topic(topic, msgtype, msgdef, type_hash, tuple(qos))
        self._topics[topic] = entry
        self._register(file, entry)

    def write(self, topic: str, timestamp_ns: int, data: bytes, publish_time_ns: int | None = None) -> None:
        """Append one serialized message received at ``timestamp_ns`` (sent at ``publish_time_ns``)."""
        file = self._open()
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f"topic {topic} was not added; added are {sorted(self._topics)}")
        if self._max_duration and self._file_start is not None and (
                timestamp_ns - self._file_start >= self._max_duration):
            file = self.split()
        if self._file_start is None:
            self._file_start = timestamp_ns
        file.add_message(entry.channel_id, timestamp_ns,
                         timestamp_ns if publish_time_ns is None else publish_time_ns, entry.count, data)
        entry.count += 1
        if self._max_size and file.size >= self._max_size:
            self.split()

    def split(self) -> McapFile:
        """Finish the current file and continue in the next one (``NAME_<i+1>.mcap``); return it.
        A file that holds no message yet is kept as it is."""
        file = self._open()
        if file.message_count == 0:
            return file
        self._finish_file()
        return self._open_file()

    def flush(self) -> None:
        """Close the open chunk and pass every byte so far to the operating system."""
        self._open().flush()

    def close(self, custom_data: Mapping[str, str] | None = None) -> None:
        """Finish the last file (summary, footer) and write ``metadata.yaml``; idempotent.
        ``custom_data`` goes into the metadata's ``custom_data`` (strings only, as rosbag2's)."""
        if self._closed:
            return
        if custom_data:
            self.custom_data.update(custom_data)
        self._finish_file()
        self._closed = True
        meta = self.path / "metadata.yaml"
        tmp = meta.with_suffix(".yaml.tmp")
        # Written last and renamed into place: a metadata.yaml always describes finished files.
        tmp.write_text(dump_yaml({"rosbag2_bagfile_information": self._metadata()}))
        os.replace(tmp, meta)

    def __enter__(self) -> McapBagWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # --- internals -------------------------------------------------------------------------
    def _open(self) -> McapFile:
        if self._file is None:
            raise BagError(f"bag {self.path} is closed")
        return self._file

    def _open_file(self) -> McapFile:
        name = self.path / f"{self.path.name}_{len(self._finished)}.mcap"
        try:
            self._stream = name.open("xb")
        except OSError as err:
            raise BagError(f"cannot create the storage file {str(name)!r}: {err.strerror}") from err
        self._file = McapFile(self._stream, compression=self._compression, chunk_size=self._chunk_size)
        self._schema_ids = {}
        self._file_start = None
        for entry in self._topics.values():
            self._register(self._file, entry)
        return self._file

    def _register(self, file: McapFile, entry: _Topic) -> None:
        if entry.msgtype not in self._schema_ids:
            self._schema_ids[entry.msgtype] = file.add_schema(entry.msgtype, "ros2msg", entry.msgdef.encode())
        metadata = {"offered_qos_profiles": dump_yaml(dump_qos_v9(list(entry.qos))),
                    "topic_type_hash": entry.type_hash}
        entry.channel_id = file.add_channel(entry.name, "cdr", self._schema_ids[entry.msgtype], metadata)

    def _finish_file(self) -> None:
        file, stream = self._open(), self._stream
        assert stream is not None
        start, end = file.time_range
        self._finished.append(FileSummary(self.storage_file.name, start, end, file.message_count))
        # The metadata record as rosbag2 stores it in each file: the bag's metadata so far.
        file.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(self._metadata())})
        file.finish()
        stream.close()
        self._file, self._stream = None, None

    def _metadata(self) -> dict[str, Any]:
        return bag_metadata(
            files=self._finished,
            topics=[(t.name, t.msgtype, t.type_hash, t.qos, t.count) for t in self._topics.values()],
            ros_distro=self._ros_distro,
            custom_data=self.custom_data,
        )


def bag_metadata(
    files: Sequence[FileSummary],
    topics: Sequence[tuple[str, str, str, Sequence[Qos], int]],
    ros_distro: str = "kilted",
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of an MCAP bag (metadata version 9).

    ``topics``: (name, type, RIHS01 hash, offered QoS, message count) per topic.
    """
    with_messages = [f for f in files if f.message_count]
    start = min((f.start_ns for f in with_messages), default=0)
    end = max((f.end_ns for f in with_messages), default=0)
    count = sum(f.message_count for f in files)
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "relative_file_paths": [f.path for f in files],
        "duration": {"nanoseconds": end - start if count else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": name,
                    "type": msgtype,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": dump_qos_v9(list(qos)),
                    "type_description_hash": type_hash,
                },
                "message_count": n,
            }
            for name, msgtype, type_hash, qos, n in topics
        ],
        # Compression is inside the MCAP chunks, invisible to rosbag2's own compression layer.
        "compression_format": "",
        "compression_mode": "",
        "files": [
            {
                "path": f.path,
                "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                "duration": {"nanoseconds": f.end_ns - f.start_ns if f.message_count else 0},
                "message_count": f.message_count,
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }


def dump_yaml(data: Any) -> str:
    """YAML as rosbag2 writes it: block style, keys in the given order."""
    return str(yaml.safe_dump(data, default_flow_style=False, sort_keys=False))
