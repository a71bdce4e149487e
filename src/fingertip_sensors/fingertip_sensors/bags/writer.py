"""Write a rosbag2 bag (metadata version 9, MCAP storage) incrementally, flushing as it goes.

The MCAP file is written with the ``mcap`` library in the layout ``ros2 bag record -s mcap``
produces: profile ``ros2``, one ``ros2msg`` schema per type (full definition, dependencies
appended), channels carrying ``offered_qos_profiles`` and ``topic_type_hash`` metadata, a
``rosbag2`` metadata record, and ``metadata.yaml`` beside it on close. ``flush()`` closes the
current chunk and hands everything to the operating system, so a process killed hard loses only
what came after the last flush; such a file has no footer and no ``metadata.yaml`` and is read back
by ``bags.reader.open_bag`` (salvage) or repaired with ``ros2 bag reindex`` / ``mcap recover``.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import yaml
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9

from fingertip_sensors.bags.reader import BagError

__all__ = ["McapBagWriter"]

_COMPRESSION = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}


@dataclass
class _Topic:
    name: str
    msgtype: str
    type_hash: str
    qos: tuple[Qos, ...]
    channel_id: int
    count: int = 0


class McapBagWriter:
    """A rosbag2 MCAP bag being written. Create, ``add_topic``, ``write``, ``flush``, ``close``."""

    def __init__(
        self,
        path: str | Path,
        compression: str = "zstd",
        chunk_size: int = 256 * 1024,
        ros_distro: str = "kilted",
    ) -> None:
        if compression not in _COMPRESSION:
            raise BagError(f"compression is {compression!r}; expected one of {sorted(_COMPRESSION)}")
        if chunk_size < 1024:
            raise BagError(f"chunk_size is {chunk_size} B; expected >= 1024 B")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"output {str(self.path)!r} exists already; expected a new directory name")
        self.path.mkdir(parents=True)
        self.storage_file = self.path / f"{self.path.name}_0.mcap"
        self._compression = compression
        self._ros_distro = ros_distro
        self._stream: io.BufferedWriter | None = self.storage_file.open("xb")
        self._mcap = Writer(self._stream, chunk_size=chunk_size, compression=_COMPRESSION[compression])
        self._mcap.start(profile="ros2", library="fingertip_sensors bag_writer")
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._start_ns: int | None = None
        self._end_ns = 0

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.count for t in self._topics.values())

    @property
    def topic_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {t.name: t.count for t in self._topics.values()}

    def add_topic(
        self, topic: str, msgtype: str, msgdef: str, type_hash: str, qos: Sequence[Qos] = ()
    ) -> None:
        """Declare a topic before writing to it: type, ``ros2msg`` definition, RIHS01 hash, offered QoS."""
        mcap = self._open()
        if topic in self._topics:
            raise BagError(f"topic {topic} was added already with type {self._topics[topic].msgtype}")
        if msgtype not in self._schemas:
            self._schemas[msgtype] = mcap.register_schema(msgtype, "ros2msg", msgdef.encode())
        metadata = {"offered_qos_profiles": _dump_yaml(dump_qos_v9(list(qos))), "topic_type_hash": type_hash}
        channel = mcap.register_channel(topic, "cdr", self._schemas[msgtype], metadata)
        self._topics[topic] = _Topic(topic, msgtype, type_hash, tuple(qos), channel)

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one serialized message received at ``timestamp_ns``."""
        mcap = self._open()
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f"topic {topic} was not added; added are {sorted(self._topics)}")
        mcap.add_message(entry.channel_id, timestamp_ns, data, timestamp_ns, entry.count)
        entry.count += 1
        self._start_ns = timestamp_ns if self._start_ns is None else min(self._start_ns, timestamp_ns)
        self._end_ns = max(self._end_ns, timestamp_ns)

    def flush(self) -> None:
        """Close the open chunk and pass every byte so far to the operating system."""
        self._open().flush()  # type: ignore[no-untyped-call]  # mcap declares py.typed but leaves this bare

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``; idempotent."""
        if self._stream is None:
            return
        info = self._metadata()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _dump_yaml(info)})
        self._mcap.finish()  # type: ignore[no-untyped-call]
        self._stream.close()
        self._stream = None
        meta = self.path / "metadata.yaml"
        tmp = meta.with_suffix(".yaml.tmp")
        # Written last and renamed into place: a metadata.yaml always describes a finished file.
        tmp.write_text(_dump_yaml({"rosbag2_bagfile_information": info}))
        os.replace(tmp, meta)

    def __enter__(self) -> McapBagWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def _open(self) -> Writer:
        if self._stream is None:
            raise BagError(f"bag {self.path} is closed")
        return self._mcap

    def _metadata(self) -> dict[str, Any]:
        count = self.message_count
        start = self._start_ns or 0
        duration = self._end_ns - start if count else 0
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": [self.storage_file.name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": dump_qos_v9(list(t.qos)),
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": t.count,
                }
                for t in self._topics.values()
            ],
            # Compression is inside the MCAP chunks, invisible to rosbag2's own compression layer.
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": self.storage_file.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": None,
            "ros_distro": self._ros_distro,
        }


def _dump_yaml(data: Any) -> str:
    return str(yaml.safe_dump(data, default_flow_style=False, sort_keys=False))
