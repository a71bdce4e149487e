"""Make a complete bag of what a recorder left on disk: the counterpart of ``ros2 bag reindex``.

A recorder killed hard (SIGKILL, power loss) leaves its last MCAP file without summary or footer
and the bag without ``metadata.yaml``; most readers (``rosbags``, the ``mcap`` library's indexed
reader, rosbag2) then refuse it. ``reindex(bag)``:

1. rewrites each MCAP file that lacks a usable summary, or holds unreadable chunks, into a
   complete MCAP file with every message that is readable (all chunks up to the last flush;
   schemas, channels, log and publish times and sequence numbers kept), and puts it in place of
   the damaged one (kept as ``*.mcap.orig`` with ``keep_original``);
2. writes ``metadata.yaml`` (version 9) from what the files hold: files in rosbag2's order, topics
   with types, hashes, offered QoS and counts; the ``custom_data`` of an earlier metadata.yaml and
   the loss counts a recorder left in ``lost_messages.yaml`` are carried over.

sqlite3 files are not rewritten (sqlite keeps itself consistent); their metadata is rebuilt.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from fingertip_sensors.bags.mcap_file import McapFile
from fingertip_sensors.bags.reader import (
    BagError,
    McapFileReader,
    chunk_messages,
    open_bag,
    storage_files,
)
from fingertip_sensors.bags.recorder import LOST_KEY, LOST_SIDECAR
from fingertip_sensors.bags.writer import FileSummary, bag_metadata, dump_yaml

__all__ = ["ReindexResult", "describe", "reindex"]


@dataclass
class ReindexResult:
    """What ``reindex`` did."""

    bag: Path
    files: list[Path]
    rewritten: list[str] = field(default_factory=list)
    """One sentence per rewritten file: what was kept and what was not readable."""
    message_count: int = 0
    topics: dict[str, int] = field(default_factory=dict)


def reindex(path: str | Path, *, keep_original: bool = False) -> ReindexResult:
    """Repair the bag directory ``path`` in place; raise ``BagError`` when nothing is readable."""
    bag = Path(path)
    if not bag.is_dir():
        raise BagError(f"bag {str(bag)!r} is not a directory; expected a rosbag2 bag directory")
    files = storage_files(bag)
    if not files:
        raise BagError(f"bag directory {str(bag)!r} holds no .mcap or .db3 storage file")
    result = ReindexResult(bag, files)
    for file in files:
        if file.suffix == ".mcap":
            note = _repair_mcap(file, keep_original)
            if note:
                result.rewritten.append(note)
    custom = _carried_custom_data(bag)
    meta = bag / "metadata.yaml"
    # Read the repaired files themselves, not a metadata.yaml that may be stale.
    stale = meta.with_suffix(".yaml.stale")
    if meta.exists():
        os.replace(meta, stale)
    try:
        with open_bag(bag) as opened:
            summaries = [_file_summary(f) for f in files]
            topics = [(t.name, t.msgtype, t.type_hash, t.qos, t.message_count)
                      for t in opened.topics.values()]
            info = bag_metadata(summaries, topics, custom_data=custom)
            if opened.storage == "sqlite3":
                info["storage_identifier"] = "sqlite3"
            result.message_count = opened.message_count
            result.topics = {t.name: t.message_count for t in opened.topics.values()}
    except BagError:
        if stale.exists():
            os.replace(stale, meta)
        raise
    tmp = meta.with_suffix(".yaml.tmp")
    tmp.write_text(dump_yaml({"rosbag2_bagfile_information": info}))
    os.replace(tmp, meta)
    stale.unlink(missing_ok=True)
    (bag / LOST_SIDECAR).unlink(missing_ok=True)
    return result


def _repair_mcap(file: Path, keep_original: bool) -> str:
    """Rewrite ``file`` when it needs it; a sentence saying what happened, or "" when it did not."""
    reader = McapFileReader(file)
    if reader.truncation is None and not reader.damages and _chunks_readable(reader):
        return ""
    tmp = file.with_suffix(".mcap.reindex")
    kept = 0
    unreadable = len(reader.damages)
    with tmp.open("wb") as stream:
        out = McapFile(stream, library="fingertip_sensors bag_reindex")
        schema_ids: dict[int, int] = {}
        for schema_id, (name, encoding, text) in sorted(reader.schemas.items()):
            schema_ids[schema_id] = out.add_schema(name, encoding, text.encode())
        channel_ids: dict[int, int] = {}
        for channel_id, (topic, schema_id, metadata) in sorted(reader.channels.items()):
            channel_ids[channel_id] = out.add_channel(topic, "cdr", schema_ids.get(schema_id, 0), metadata)
        with file.open("rb") as handle:
            for ref in reader.chunks:
                handle.seek(ref.offset)
                record = handle.read(ref.length)
                try:
                    messages = chunk_messages(record[9:])
                except Exception:  # a damaged chunk of a file with a summary: counted, skipped
                    if not any(d.offset == ref.offset for d in reader.damages):
                        unreadable += 1
                    continue
                for channel_id, log_time, data, sequence, publish_time in messages:
                    if channel_id in channel_ids:
                        out.add_message(channel_ids[channel_id], log_time, publish_time, sequence, data)
                        kept += 1
        for log_time, channel_id, _, data in reader.loose:
            if channel_id in channel_ids:
                out.add_message(channel_ids[channel_id], log_time, log_time, 0, data)
                kept += 1
        out.finish()
        os.fsync(stream.fileno())
    if kept == 0:
        tmp.unlink()
        raise BagError(f"{file}: no readable message; nothing to reindex")
    if keep_original:
        os.replace(file, file.with_suffix(".mcap.orig"))
    os.replace(tmp, file)
    t = reader.truncation
    why = f"{t.reason} at byte {t.offset} of {t.size}" if t else "unreadable chunks"
    skipped = f"; skipped {unreadable} unreadable chunk(s)" if unreadable else ""
    return f"{file.name}: rewritten with {kept} readable messages ({why}){skipped}"


def _chunks_readable(reader: McapFileReader) -> bool:
    """Whether every chunk of a file with a summary decompresses (damage found while reading)."""
    topics = set(reader.channels)
    for _ in reader.messages(topics, -(2**63), 2**63, None):
        pass
    return not reader.damages


def _file_summary(file: Path) -> FileSummary:
    with open_bag(file) as opened:
        return FileSummary(file.name, opened.start_ns, opened.end_ns, opened.message_count)


def _carried_custom_data(bag: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    meta = bag / "metadata.yaml"
    if meta.exists():
        try:
            old: Any = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"].get("custom_data")
            if isinstance(old, dict):
                out.update({str(k): str(v) for k, v in old.items()})
        except (yaml.YAMLError, KeyError, TypeError, AttributeError):
            pass  # a damaged metadata.yaml is what reindex replaces
    sidecar = bag / LOST_SIDECAR
    if sidecar.exists():
        out[LOST_KEY] = sidecar.read_text()
    return out


def describe(result: ReindexResult) -> str:
    """The summary line ``bag_reindex`` prints."""
    per_topic = ", ".join(f"{t}: {n}" for t, n in result.topics.items())
    return (f"{result.bag}: metadata.yaml written for {len(result.files)} file(s), "
            f"{result.message_count} messages ({per_topic})")
