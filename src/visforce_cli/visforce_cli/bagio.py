"""rosbag2-compatible MCAP bags without rosbag2: writer, reader, metadata and repair (no rclpy).

A bag is a directory holding ``metadata.yaml`` (rosbag2 format version 9, what ``ros2 bag
info/play`` on Jazzy read) and one or more ``<bag>_<N>.mcap`` files in the MCAP ``ros2``
profile: schemas are the ``ros2msg`` text of each type (its ``.msg`` file, then every nested
type after a line of 80 ``=`` and ``MSG: pkg/Name``), messages are the CDR bytes exactly as
received, and each channel carries the publishers' ``offered_qos_profiles`` and the
``topic_type_hash``. Foxglove, ``rosbags`` (AnyReader) and ``mcap_ros2`` open these files.

Crash safety
    :class:`BagWriter` closes the current chunk and flushes the file every
    ``flush_interval_s`` (0.25 s by default) and rewrites ``metadata.yaml`` (counts so far)
    every second, atomically. A recorder killed with SIGKILL (or a power cut after the OS wrote
    its page cache) therefore leaves an ``.mcap`` file without its summary and footer, whose
    complete records hold every message older than about 0.5 s.

Reading a truncated bag
    :func:`open_bag` and everything built on it (``visforce bag info``, ``visforce bag play``,
    ``visforce report``) read such a file sequentially, record by record, and stop silently at
    the first incomplete or corrupt record; :attr:`BagData.truncated_files` lists the files that
    had no valid footer. Other tools need a finalized file: run the repair first.

Repair (``visforce bag repair BAG``)
    :func:`repair_bag` rewrites each unfinalized ``.mcap`` of the bag into a finalized one
    (same schemas, channels, messages, times and chunk compression; summary, indexes and footer
    added) and regenerates ``metadata.yaml`` from the files' contents. The original file is kept
    beside it as ``<name>.mcap.truncated`` unless ``backup=False``. A finalized bag is left
    unchanged, so repair is safe to run twice.

Message order
    :meth:`BagData.messages` yields messages in log-time order; ties keep the order of the
    files (split index, then position in the file), so playback order is deterministic. The
    recorder writes in receive order, so the reader only reorders within a window of
    :data:`REORDER_WINDOW_NS` of log time.
"""

from __future__ import annotations

import datetime
import heapq
import io
import json
import os
import re
import struct
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from visforce_cli import executables

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
STORAGE_ID = "mcap"
ROS_DISTRO = "jazzy"
SERIALIZATION_FORMAT = "cdr"
MCAP_MAGIC = b"\x89MCAP0\r\n"
INFINITE_NS = 2**63 - 1
"""rmw's infinite duration; written as ``{sec: 9223372036, nsec: 854775807}`` like rosbag2."""
REORDER_WINDOW_NS = 1_000_000_000
"""Largest log-time disorder (in file order) that :meth:`BagData.messages` sorts out."""
COMPRESSIONS = {
    "none": CompressionType.NONE,
    "lz4": CompressionType.LZ4,
    "zstd": CompressionType.ZSTD,
}
LIBRARY = "visforce bagio (mcap-python)"


class BagError(ValueError):
    """A bag cannot be written, read or repaired; the message names the file or value."""


# --------------------------------------------------------------------------------------------
# QoS profiles (rosbag2 v9 dictionaries)
# --------------------------------------------------------------------------------------------


def _ns_to_time(ns: int) -> dict[str, int]:
    ns = max(0, min(int(ns), INFINITE_NS))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _time_to_ns(value: Any) -> int:
    if isinstance(value, Mapping):
        return int(value.get("sec", 0)) * 1_000_000_000 + int(value.get("nsec", 0))
    return 0


def qos_dict(
    *,
    history: str = "keep_last",
    depth: int = 10,
    reliability: str = "reliable",
    durability: str = "volatile",
    deadline_ns: int = 0,
    lifespan_ns: int = 0,
    liveliness: str = "automatic",
    liveliness_lease_duration_ns: int = 0,
    avoid_ros_namespace_conventions: bool = False,
) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 v9 writes it in ``metadata.yaml`` (policy names in
    lower case, durations as ``{sec, nsec}``)."""
    return {
        "history": str(history).lower(),
        "depth": int(depth),
        "reliability": str(reliability).lower(),
        "durability": str(durability).lower(),
        "deadline": _ns_to_time(deadline_ns),
        "lifespan": _ns_to_time(lifespan_ns),
        "liveliness": str(liveliness).lower(),
        "liveliness_lease_duration": _ns_to_time(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def qos_profiles_to_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The ``offered_qos_profiles`` string stored in an MCAP channel's metadata."""
    if not profiles:
        return ""
    return yaml.safe_dump([dict(p) for p in profiles], sort_keys=False).strip()


def qos_profiles_from_yaml(text: str) -> list[dict[str, Any]]:
    """Parse an ``offered_qos_profiles`` string (v9 names or v8 integers); [] if empty/bad."""
    if not text or not text.strip():
        return []
    try:
        items = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    if not isinstance(items, list):
        return []
    names = {
        "history": {0: "system_default", 1: "keep_last", 2: "keep_all"},
        "reliability": {0: "system_default", 1: "reliable", 2: "best_effort"},
        "durability": {0: "system_default", 1: "transient_local", 2: "volatile"},
        "liveliness": {0: "system_default", 1: "automatic", 3: "manual_by_topic"},
    }
    out = []
    for item in items:
        if not isinstance(item, Mapping):
            continue
        profile = dict(item)
        for key, table in names.items():
            value = profile.get(key)
            if isinstance(value, int) and not isinstance(value, bool):
                profile[key] = table.get(value, "unknown")
        out.append(profile)
    return out


def recording_qos(profiles: Sequence[Mapping[str, Any]]) -> tuple[str, str]:
    """(reliability, durability) for a subscription that matches every given publisher:
    best effort if any publisher is best effort, transient-local only if all are."""
    rel = [str(p.get("reliability", "reliable")) for p in profiles]
    dur = [str(p.get("durability", "volatile")) for p in profiles]
    reliability = "reliable" if rel and all(r == "reliable" for r in rel) else "best_effort"
    durability = (
        "transient_local" if dur and all(d == "transient_local" for d in dur) else "volatile"
    )
    return reliability, durability


def playback_qos(profiles: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The QoS a player offers for a recorded topic: the recorded profile when all recorded
    publishers agreed, else reliable only if all were reliable and transient-local only if all
    were (like ``ros2 bag play``); an unknown depth (0) becomes 5000 (10 if transient-local).
    Returns ``{history, depth, reliability, durability}``."""
    if not profiles:
        return {"history": "keep_last", "depth": 10, "reliability": "reliable",
                "durability": "volatile"}  # fmt: skip
    reliability, durability = recording_qos(profiles)
    # the graph does not tell a publisher's depth (rosbag2 records history unknown, depth 0):
    # then a volatile topic gets a queue deep enough for seconds of 1 kHz stream queued behind
    # large images on the participant's sending thread
    unknown_depth = 10 if durability == "transient_local" else 5000
    depth = max(int(p.get("depth") or 0) or unknown_depth for p in profiles)
    history = "keep_all" if all(p.get("history") == "keep_all" for p in profiles) else "keep_last"
    return {"history": history, "depth": depth, "reliability": reliability,
            "durability": durability}  # fmt: skip


# --------------------------------------------------------------------------------------------
# Message definitions from the installed .msg files
# --------------------------------------------------------------------------------------------

_PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
}  # fmt: skip
_SEPARATOR = "=" * 80


def normalize_type(type_name: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name``; BagError if malformed."""
    parts = str(type_name).strip().split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or parts[1] != "msg" or not all(p.isidentifier() for p in parts):
        raise BagError(f"invalid message type '{type_name}': expected 'pkg/msg/Name'")
    return "/".join(parts)


def interface_file(type_name: str, ext: str = "msg") -> Path:
    """``<prefix>/share/<pkg>/msg/<Name>.<ext>`` of an installed message, found through
    ``AMENT_PREFIX_PATH``. Raises :class:`BagError` naming the type and the path tried."""
    pkg, _, name = normalize_type(type_name).split("/")
    try:
        share = executables.package_share(pkg)
    except LookupError as exc:
        raise BagError(f"no definition for '{type_name}': {exc}") from None
    path = Path(share, "msg", f"{name}.{ext}")
    if not path.is_file():
        raise BagError(f"no definition for '{type_name}': {path} does not exist")
    return path


def _dependencies(text: str, pkg: str) -> list[str]:
    """The non-primitive field types (``pkg/msg/Name``) of a .msg text, in field order."""
    out: list[str] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        parts = line.split()
        if len(parts) < 2:
            continue
        if "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
            continue  # a constant
        base = re.sub(r"\[[^\]]*\]$", "", parts[0]).split("<=")[0]
        if base in _PRIMITIVES:
            continue
        if "/" not in base:
            base = "std_msgs/Header" if base == "Header" else f"{pkg}/{base}"
        full = normalize_type(base)
        if full not in out:
            out.append(full)
    return out


def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of a type: its .msg text, then for each nested type
    (recursively, once each) a line of 80 ``=``, ``MSG: pkg/Name`` and its text."""
    root = normalize_type(type_name)
    texts: dict[str, str] = {}
    order: list[str] = []
    pending = [root]
    while pending:
        current = pending.pop(0)
        if current in texts:
            continue
        text = interface_file(current, "msg").read_text(encoding="utf-8")
        texts[current] = text if text.endswith("\n") else text + "\n"
        order.append(current)
        pending.extend(d for d in _dependencies(text, current.split("/")[0]) if d not in texts)
    out = texts[root]
    for dep in order[1:]:
        pkg, _, name = dep.split("/")
        out += f"{_SEPARATOR}\nMSG: {pkg}/{name}\n{texts[dep]}"
    return out


def type_description_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type hash of an installed message (from its .json); "" if unknown."""
    full = normalize_type(type_name)
    try:
        data = json.loads(interface_file(full, "json").read_text(encoding="utf-8"))
    except (BagError, OSError, ValueError):
        return ""
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


_type_hash = type_description_hash  # add_topic's keyword argument shadows the name


# --------------------------------------------------------------------------------------------
# Data model
# --------------------------------------------------------------------------------------------


@dataclass
class TopicInfo:
    """One recorded topic: what ``metadata.yaml`` lists under ``topics_with_message_count``."""

    name: str
    type: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    serialization_format: str = SERIALIZATION_FORMAT
    message_count: int = 0
    definition: str = ""


@dataclass
class FileInfo:
    """One ``.mcap`` file of a bag."""

    path: Path
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0
    finalized: bool = True
    size: int = 0
    counts: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class BagMessage:
    """One message read from a bag: CDR bytes plus its times."""

    topic: str
    type: str
    log_time: int  # [ns] receive time (ROS clock of the recorder)
    publish_time: int  # [ns]
    data: bytes
    sequence: int = 0


def _metadata_dict(
    topics: Iterable[TopicInfo], files: Sequence[FileInfo], custom_data: Mapping[str, str] | None
) -> dict[str, Any]:
    with_messages = [f for f in files if f.message_count]
    start = min((f.start_ns for f in with_messages), default=0)
    end = max((f.end_ns for f in with_messages), default=0)
    return {
        "rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_ID,
            "duration": {"nanoseconds": max(0, end - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f.message_count for f in files),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type,
                        "serialization_format": t.serialization_format,
                        "offered_qos_profiles": [dict(p) for p in t.offered_qos_profiles],
                        "type_description_hash": t.type_description_hash,
                    },
                    "message_count": t.message_count,
                }
                for t in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.path.name for f in files],
            "files": [
                {
                    "path": f.path.name,
                    "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                    "duration": {"nanoseconds": max(0, f.end_ns - f.start_ns)},
                    "message_count": f.message_count,
                }
                for f in files
            ],
            "custom_data": dict(custom_data) if custom_data else None,
            "ros_distro": ROS_DISTRO,
        }
    }


_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def write_metadata(
    bag_dir: str | os.PathLike,
    topics: Iterable[TopicInfo],
    files: Sequence[FileInfo],
    custom_data: Mapping[str, str] | None = None,
) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file, then rename); returns its path."""
    path = Path(bag_dir) / METADATA_FILE
    text = yaml.dump(  # libyaml's dumper: the same text in 1.6 ms instead of 7.6 (14 topics)
        _metadata_dict(topics, files, custom_data),
        Dumper=_DUMPER,
        sort_keys=False,
        default_flow_style=False,
    )
    tmp = path.with_name(METADATA_FILE + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def read_metadata(bag_dir: str | os.PathLike) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` mapping of a bag's metadata.yaml, None if absent.
    Raises :class:`BagError` if it exists but is not a rosbag2 metadata file."""
    path = Path(bag_dir) / METADATA_FILE
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise BagError(f"{path}: not valid YAML: {exc}") from None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path}: no 'rosbag2_bagfile_information' mapping")
    return info


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------


class _OpenFile:
    def __init__(self, path: Path, compression: CompressionType, chunk_size: int) -> None:
        self.info = FileInfo(path=path, finalized=False)
        self.stream = open(path, "wb")  # noqa: SIM115 - closed in finish()
        self.writer = McapWriter(self.stream, chunk_size=chunk_size, compression=compression)
        self.writer.start(profile="ros2", library=LIBRARY)
        self.schema_ids: dict[str, int] = {}
        self.channel_ids: dict[int, int] = {}  # topic index -> channel id
        self.sequence: dict[int, int] = {}


class BagWriter:
    """Write a rosbag2 bag directory (metadata.yaml + MCAP), crash-safe (see module doc).

    ``uri`` must not exist yet (or be an empty directory). ``compression`` is the MCAP chunk
    compression (``none``, ``lz4`` or ``zstd``); ``max_bag_size`` [bytes] > 0 starts
    ``<name>_1.mcap``, ``<name>_2.mcap``... once a file reaches that size. Call
    :meth:`add_topic`, then :meth:`write` per message, :meth:`tick` regularly (``write`` does it
    every 32 messages) and :meth:`close` at the end.
    """

    def __init__(
        self,
        uri: str | os.PathLike,
        *,
        compression: str = "none",
        max_bag_size: int = 0,
        chunk_size: int = 1 << 20,
        flush_interval_s: float = 0.25,
        metadata_interval_s: float = 1.0,
        custom_data: Mapping[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(uri)
        if compression not in COMPRESSIONS:
            raise BagError(f"compression '{compression}' is not one of {', '.join(COMPRESSIONS)}")
        if max_bag_size < 0:
            raise BagError(f"max_bag_size must be >= 0 bytes, got {max_bag_size}")
        if not flush_interval_s > 0:
            raise BagError(f"flush_interval_s must be > 0, got {flush_interval_s}")
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError(f"output '{self.path}' already exists; choose another name")
        self.path.mkdir(parents=True, exist_ok=True)
        self.compression = compression
        self.max_bag_size = int(max_bag_size)
        self.chunk_size = int(chunk_size)
        self.flush_interval_s = float(flush_interval_s)
        self.metadata_interval_s = float(metadata_interval_s)
        self.custom_data = dict(custom_data or {})
        self._clock = clock
        self.topics: list[TopicInfo] = []
        self._by_name: dict[str, int] = {}
        self._closed_files: list[FileInfo] = []
        self._file = self._open(0)
        now = clock()
        self._last_flush = now
        self._last_metadata = now
        write_metadata(self.path, self.topics, self.files, self.custom_data or None)

    # -- files -----------------------------------------------------------------------------

    @property
    def files(self) -> list[FileInfo]:
        """Every file so far, the open one last."""
        return [*self._closed_files, self._file.info] if self._file else list(self._closed_files)

    def _open(self, index: int) -> _OpenFile:
        name = f"{self.path.name or 'bag'}_{index}.mcap"
        f = _OpenFile(self.path / name, COMPRESSIONS[self.compression], self.chunk_size)
        for i in range(len(self.topics)):
            self._register(f, i)
        return f

    def _register(self, f: _OpenFile, index: int) -> None:
        t = self.topics[index]
        if t.type not in f.schema_ids:
            f.schema_ids[t.type] = f.writer.register_schema(
                t.type, "ros2msg", t.definition.encode("utf-8")
            )
        metadata = {"offered_qos_profiles": qos_profiles_to_yaml(t.offered_qos_profiles)}
        if t.type_description_hash:
            metadata["topic_type_hash"] = t.type_description_hash
        f.channel_ids[index] = f.writer.register_channel(
            t.name, SERIALIZATION_FORMAT, f.schema_ids[t.type], metadata
        )
        f.sequence[index] = 0

    def _finish(self, f: _OpenFile) -> None:
        f.writer.flush()
        info = _metadata_dict(self.topics, [f.info], self.custom_data or None)
        f.writer.add_metadata(
            "rosbag2",
            {
                "serialized_metadata": yaml.safe_dump(
                    info["rosbag2_bagfile_information"], sort_keys=False
                ),
                "ROS_DISTRO": ROS_DISTRO,
            },
        )
        f.writer.finish()
        f.stream.close()
        f.info.finalized = True
        f.info.size = f.info.path.stat().st_size

    # -- public API ------------------------------------------------------------------------

    def add_topic(
        self,
        name: str,
        type_name: str,
        *,
        offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
        type_description_hash: str | None = None,
        definition: str | None = None,
    ) -> int:
        """Add a topic; returns its id for :meth:`write`. The definition defaults to the
        installed .msg files (:func:`message_definition`, BagError if not found) and the hash
        to the installed .json. Adding a known topic again returns its id."""
        if not name.startswith("/"):
            raise BagError(f"topic name '{name}' must be absolute (start with '/')")
        if name in self._by_name:
            return self._by_name[name]
        full = normalize_type(type_name)
        if definition is None:
            definition = message_definition(full)
        if type_description_hash is None:
            type_description_hash = _type_hash(full)
        self.topics.append(
            TopicInfo(
                name=name,
                type=full,
                offered_qos_profiles=[dict(p) for p in offered_qos_profiles],
                type_description_hash=type_description_hash,
                definition=definition,
            )
        )
        index = len(self.topics) - 1
        self._by_name[name] = index
        if self._file is None:
            raise BagError(f"bag '{self.path}' is closed")
        self._register(self._file, index)
        return index

    def write(
        self, topic_id: int, log_time_ns: int, data: bytes, publish_time_ns: int | None = None
    ) -> None:
        """Append one serialized (CDR) message of topic ``topic_id`` received at
        ``log_time_ns``."""
        f = self._file
        if f is None:
            raise BagError(f"bag '{self.path}' is closed")
        if self.max_bag_size and f.info.message_count and f.stream.tell() >= self.max_bag_size:
            self._split()
            f = self._file
        seq = f.sequence[topic_id]
        f.sequence[topic_id] = (seq + 1) & 0xFFFFFFFF
        f.writer.add_message(
            f.channel_ids[topic_id],
            log_time_ns,
            data,
            log_time_ns if publish_time_ns is None else publish_time_ns,
            seq,
        )
        info = f.info
        if not info.message_count:
            info.start_ns = info.end_ns = log_time_ns
        elif log_time_ns > info.end_ns:  # (comparisons, not min/max calls: 1 kHz x 7 topics)
            info.end_ns = log_time_ns
        elif log_time_ns < info.start_ns:
            info.start_ns = log_time_ns
        info.message_count += 1
        topic = self.topics[topic_id]
        topic.message_count += 1
        counts = info.counts
        counts[topic.name] = counts.get(topic.name, 0) + 1
        if not info.message_count & 31:  # the flush and metadata clocks, every 32 messages
            self.tick()

    def tick(self) -> None:
        """Flush the chunk if ``flush_interval_s`` passed, rewrite metadata.yaml every
        ``metadata_interval_s``. Call it from a timer when messages are rare."""
        if self._file is None:
            return
        now = self._clock()
        if now - self._last_flush >= self.flush_interval_s:
            self.flush()
        if now - self._last_metadata >= self.metadata_interval_s:
            self._last_metadata = now
            write_metadata(self.path, self.topics, self.files, self.custom_data or None)

    def flush(self) -> None:
        """Close the current chunk and hand every byte to the OS (survives SIGKILL)."""
        if self._file is not None:
            self._file.writer.flush()
            self._file.stream.flush()
        self._last_flush = self._clock()

    def _split(self) -> None:
        old = self._file
        self._finish(old)
        self._closed_files.append(old.info)
        self._file = self._open(len(self._closed_files))
        write_metadata(self.path, self.topics, self.files, self.custom_data or None)

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {t.name: t.message_count for t in self.topics}

    @property
    def closed(self) -> bool:
        return self._file is None

    def close(self) -> dict[str, Any]:
        """Finalize the open file and write the final metadata.yaml; returns its mapping."""
        if self._file is not None:
            f = self._file
            self._finish(f)
            self._closed_files.append(f.info)
            self._file = None
        write_metadata(self.path, self.topics, self.files, self.custom_data or None)
        return _metadata_dict(self.topics, self.files, self.custom_data or None)[
            "rosbag2_bagfile_information"
        ]

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Sequential, truncation-tolerant MCAP reading
# --------------------------------------------------------------------------------------------


class McapScan:
    """Read one MCAP file record by record, stopping at the first incomplete/corrupt record.

    Iterate :meth:`records` (Schema, Channel, Message and Metadata records in file order, chunk
    contents expanded). Afterwards ``finalized`` tells whether a valid footer and end magic were
    found, ``valid_bytes`` how many leading bytes were sound and ``error`` why reading stopped
    early (e.g. ``"truncated record at byte 123456"``).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.finalized = False
        self.valid_bytes = 0
        self.error = ""
        self.profile = ""
        self.compression = ""

    def records(self) -> Iterator[Any]:
        try:
            size = self.path.stat().st_size
            fh = open(self.path, "rb")  # noqa: SIM115 - closed below
        except OSError as exc:
            raise BagError(f"cannot open '{self.path}': {exc.strerror or exc}") from None
        with fh:
            if fh.read(8) != MCAP_MAGIC:
                raise BagError(f"'{self.path}' is not an MCAP file (bad magic)")
            offset = 8
            self.valid_bytes = 8
            while True:
                head = fh.read(9)
                if len(head) < 9:
                    self.error = f"truncated at byte {offset} (no footer)"
                    return
                opcode, length = struct.unpack("<BQ", head)
                if offset + 9 + length > size:
                    self.error = f"truncated record at byte {offset} (no footer)"
                    return
                body = fh.read(length)
                stream = ReadDataStream(io.BytesIO(body))
                try:
                    records = self._parse(opcode, length, stream, body)
                except Exception as exc:  # corrupt record: stop here, like a truncation
                    self.error = f"corrupt record at byte {offset}: {exc}"
                    return
                offset += 9 + length
                self.valid_bytes = offset
                if opcode == Opcode.FOOTER:
                    self.finalized = fh.read(8) == MCAP_MAGIC
                    if not self.finalized:
                        self.error = "footer without end magic"
                    return
                yield from records

    def _parse(self, opcode: int, length: int, stream: ReadDataStream, body: bytes) -> list[Any]:
        if opcode == Opcode.HEADER:
            self.profile = stream.read_prefixed_string()
            return []
        if opcode == Opcode.SCHEMA:
            return self._known([Schema.read(stream)])
        if opcode == Opcode.CHANNEL:
            return self._known([Channel.read(stream)])
        if opcode == Opcode.MESSAGE:
            return [Message.read(stream, length)]
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            self.compression = self.compression or chunk.compression
            return self._known(breakup_chunk(chunk, validate_crc=bool(chunk.uncompressed_crc)))
        if opcode == Opcode.METADATA:
            return [Metadata.read(stream)]
        if opcode == Opcode.FOOTER:
            Footer.read(stream)
        return []

    def _known(self, records: list[Any]) -> list[Any]:
        for r in records:
            if isinstance(r, Schema):
                self.schemas[r.id] = r
            elif isinstance(r, Channel):
                self.channels[r.id] = r
        return records


def _channel_topic(ch: Channel, schemas: Mapping[int, Schema]) -> TopicInfo:
    schema = schemas.get(ch.schema_id)
    meta = ch.metadata or {}
    return TopicInfo(
        name=ch.topic,
        type=schema.name if schema is not None else "",
        offered_qos_profiles=qos_profiles_from_yaml(meta.get("offered_qos_profiles", "")),
        type_description_hash=meta.get("topic_type_hash", ""),
        serialization_format=ch.message_encoding or SERIALIZATION_FORMAT,
        definition=schema.data.decode("utf-8", "replace") if schema is not None else "",
    )


def _summary_info(path: Path) -> tuple[FileInfo, list[TopicInfo]] | None:
    """Counts and topics of a finalized file from its summary section (fast); None if the
    file is not finalized or has no statistics."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            if size < 8 + 8 or fh.read(8) != MCAP_MAGIC:
                return None
            fh.seek(size - 8)
            if fh.read(8) != MCAP_MAGIC:
                return None
            fh.seek(0)
            summary = make_reader(fh).get_summary()
    except Exception:
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    topics = [_channel_topic(ch, summary.schemas) for ch in summary.channels.values()]
    counts: dict[str, int] = {}
    for cid, ch in summary.channels.items():
        counts[ch.topic] = counts.get(ch.topic, 0) + stats.channel_message_counts.get(cid, 0)
    for t in topics:
        t.message_count = counts.get(t.name, 0)
    info = FileInfo(
        path=path,
        message_count=stats.message_count,
        start_ns=stats.message_start_time,
        end_ns=stats.message_end_time,
        finalized=True,
        size=size,
        counts=counts,
    )
    return info, topics


def scan_file(path: str | os.PathLike) -> tuple[FileInfo, list[TopicInfo], McapScan]:
    """Count the messages of one file by reading it sequentially (works on truncated files)."""
    scan = McapScan(path)
    info = FileInfo(path=Path(path), finalized=False)
    first = True
    for rec in scan.records():
        if isinstance(rec, Message):
            ch = scan.channels.get(rec.channel_id)
            topic = ch.topic if ch is not None else f"<channel {rec.channel_id}>"
            info.counts[topic] = info.counts.get(topic, 0) + 1
            if first:
                info.start_ns = info.end_ns = rec.log_time
                first = False
            else:
                info.start_ns = min(info.start_ns, rec.log_time)
                info.end_ns = max(info.end_ns, rec.log_time)
            info.message_count += 1
    info.finalized = scan.finalized
    info.size = Path(path).stat().st_size
    topics = [_channel_topic(ch, scan.schemas) for ch in scan.channels.values()]
    for t in topics:
        t.message_count = info.counts.get(t.name, 0)
    return info, topics, scan


# --------------------------------------------------------------------------------------------
# Bags
# --------------------------------------------------------------------------------------------


def _natural_key(path: Path) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", path.name))


def bag_files(uri: str | os.PathLike) -> tuple[Path, list[Path]]:
    """(bag directory, its .mcap files in order) for a bag directory or a single .mcap file.
    Files listed in metadata.yaml come first, in its order; others found beside them follow."""
    path = Path(uri)
    if path.is_file():
        if path.suffix != ".mcap":
            raise BagError(f"'{path}' is not a bag: expected a bag directory or a .mcap file")
        return path.parent, [path]
    if not path.is_dir():
        raise BagError(f"bag '{path}' does not exist")
    files: list[Path] = []
    meta = read_metadata(path)
    if meta is not None:
        storage = meta.get("storage_identifier", STORAGE_ID)
        if storage != STORAGE_ID:
            raise BagError(f"bag '{path}' uses storage '{storage}'; only mcap is supported")
        for rel in meta.get("relative_file_paths") or []:
            p = path / str(rel)
            if p.is_file() and p not in files:
                files.append(p)
    files += [p for p in sorted(path.glob("*.mcap"), key=_natural_key) if p not in files]
    if not files:
        raise BagError(f"bag '{path}' holds no .mcap file")
    return path, files


class BagData:
    """A bag opened for reading (directory or single .mcap), tolerant of truncated files.

    Attributes: ``path`` (directory), ``files`` (:class:`FileInfo` per .mcap), ``topics``
    (name -> :class:`TopicInfo`, counts summed over files), ``metadata`` (metadata.yaml's
    mapping or None), ``truncated_files``. Counts come from the .mcap files themselves (the
    summary of finalized files, a sequential scan of unfinalized ones), not from metadata.yaml.
    """

    def __init__(self, uri: str | os.PathLike) -> None:
        self.uri = Path(uri)
        self.path, paths = bag_files(uri)
        self.metadata = read_metadata(self.path) if self.uri.is_dir() else None
        self.files: list[FileInfo] = []
        self.topics: dict[str, TopicInfo] = {}
        meta_topics = {}
        for entry in (self.metadata or {}).get("topics_with_message_count") or []:
            tm = entry.get("topic_metadata") or {}
            if tm.get("name"):
                meta_topics[tm["name"]] = tm
        for p in paths:
            found = _summary_info(p)
            if found is None:
                info, topics, _ = scan_file(p)
            else:
                info, topics = found
            self.files.append(info)
            for t in topics:
                known = self.topics.get(t.name)
                if known is None:
                    tm = meta_topics.get(t.name, {})
                    if not t.offered_qos_profiles and isinstance(
                        tm.get("offered_qos_profiles"), list
                    ):
                        t.offered_qos_profiles = list(tm["offered_qos_profiles"])
                    if not t.type_description_hash:
                        t.type_description_hash = str(tm.get("type_description_hash", ""))
                    self.topics[t.name] = t
                else:
                    known.message_count += t.message_count

    @property
    def truncated_files(self) -> list[Path]:
        """Files without a valid footer (killed recorder): readable, but repair them."""
        return [f.path for f in self.files if not f.finalized]

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def start_ns(self) -> int:
        return min((f.start_ns for f in self.files if f.message_count), default=0)

    @property
    def end_ns(self) -> int:
        return max((f.end_ns for f in self.files if f.message_count), default=0)

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns)

    @property
    def size(self) -> int:
        return sum(f.size for f in self.files)

    def select_topics(
        self, topics: Sequence[str] | None = None, regex: str | None = None
    ) -> list[str]:
        """Recorded topic names chosen by an explicit list and/or a regex (searched); all if
        neither is given. BagError naming an unknown topic or a bad regex."""
        names = sorted(self.topics)
        if topics:
            unknown = [t for t in topics if t not in self.topics]
            if unknown:
                raise BagError(
                    f"topic(s) {', '.join(unknown)} not in bag '{self.uri}'; recorded topics: "
                    f"{', '.join(names) or '(none)'}"
                )
        chosen = set(topics or [])
        if regex:
            try:
                pattern = re.compile(regex)
            except re.error as exc:
                raise BagError(f"invalid regex '{regex}': {exc}") from None
            chosen |= {n for n in names if pattern.search(n)}
        if not topics and not regex:
            chosen = set(names)
        return [n for n in names if n in chosen]

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages (optionally of ``topics`` only, with ``start_ns <= log_time <= end_ns``)
        in log-time order, ties in file order. Reads lazily; stops at a truncation."""
        wanted = set(topics) if topics is not None else None
        heap: list[tuple[int, int, BagMessage]] = []
        newest = None
        seq = 0
        for info in self.files:
            scan = McapScan(info.path)
            for rec in scan.records():
                if not isinstance(rec, Message):
                    continue
                ch = scan.channels.get(rec.channel_id)
                if ch is None or (wanted is not None and ch.topic not in wanted):
                    continue
                if start_ns is not None and rec.log_time < start_ns:
                    continue
                if end_ns is not None and rec.log_time > end_ns:
                    continue
                schema = scan.schemas.get(ch.schema_id)
                msg = BagMessage(
                    topic=ch.topic,
                    type=schema.name if schema is not None else "",
                    log_time=rec.log_time,
                    publish_time=rec.publish_time,
                    data=rec.data,
                    sequence=rec.sequence,
                )
                heapq.heappush(heap, (rec.log_time, seq, msg))
                seq += 1
                newest = rec.log_time if newest is None else max(newest, rec.log_time)
                while heap and heap[0][0] <= newest - REORDER_WINDOW_NS:
                    yield heapq.heappop(heap)[2]
        while heap:
            yield heapq.heappop(heap)[2]


def open_bag(uri: str | os.PathLike) -> BagData:
    """Open a bag directory or a single .mcap file for reading (see :class:`BagData`)."""
    return BagData(uri)


# --------------------------------------------------------------------------------------------
# Repair
# --------------------------------------------------------------------------------------------


@dataclass
class RepairResult:
    """What :func:`repair_bag` did."""

    bag: Path
    repaired: list[Path] = field(default_factory=list)
    backups: list[Path] = field(default_factory=list)
    messages: dict[str, int] = field(default_factory=dict)  # file name -> messages kept
    dropped_bytes: dict[str, int] = field(default_factory=dict)  # file name -> broken tail
    metadata: Path | None = None


def _rewrite(src: Path, dst: Path) -> tuple[int, McapScan]:
    scan = McapScan(src)
    records = scan.records()
    out = open(dst, "wb")  # noqa: SIM115 - closed below
    writer: McapWriter | None = None
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    count = 0
    counts: dict[str, int] = {}
    start = end = 0
    try:
        for rec in records:
            if writer is None:
                compression = {"lz4": "lz4", "zstd": "zstd"}.get(scan.compression, "none")
                writer = McapWriter(out, compression=COMPRESSIONS[compression])
                writer.start(profile=scan.profile or "ros2", library=LIBRARY + " (repaired)")
            if isinstance(rec, Schema) and rec.id not in schema_map:
                schema_map[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel) and rec.id not in channel_map:
                channel_map[rec.id] = writer.register_channel(
                    rec.topic, rec.message_encoding, schema_map.get(rec.schema_id, 0), rec.metadata
                )
            elif isinstance(rec, Message) and rec.channel_id in channel_map:
                writer.add_message(
                    channel_map[rec.channel_id], rec.log_time, rec.data, rec.publish_time,
                    rec.sequence,
                )  # fmt: skip
                topic = scan.channels[rec.channel_id].topic
                counts[topic] = counts.get(topic, 0) + 1
                start = rec.log_time if not count else min(start, rec.log_time)
                end = rec.log_time if not count else max(end, rec.log_time)
                count += 1
        if writer is None:
            writer = McapWriter(out, compression=CompressionType.NONE)
            writer.start(profile="ros2", library=LIBRARY + " (repaired)")
        topics = [_channel_topic(ch, scan.schemas) for ch in scan.channels.values()]
        for t in topics:
            t.message_count = counts.get(t.name, 0)
        info = FileInfo(path=src, message_count=count, start_ns=start, end_ns=end, counts=counts)
        meta = _metadata_dict(topics, [info], None)["rosbag2_bagfile_information"]
        writer.add_metadata(
            "rosbag2",
            {
                "serialized_metadata": yaml.safe_dump(meta, sort_keys=False),
                "ROS_DISTRO": ROS_DISTRO,
            },
        )
        writer.finish()
    finally:
        out.close()
    return count, scan


def repair_bag(uri: str | os.PathLike, *, backup: bool = True) -> RepairResult:
    """Finalize every truncated .mcap of a bag and regenerate metadata.yaml (module doc)."""
    bag_dir, paths = bag_files(uri)
    result = RepairResult(bag=bag_dir)
    for path in paths:
        if _summary_info(path) is not None:
            continue
        tmp = path.with_name(path.name + ".repairing")
        count, scan = _rewrite(path, tmp)
        if scan.finalized:  # a finalized file without statistics: nothing to repair
            tmp.unlink()
            continue
        result.dropped_bytes[path.name] = path.stat().st_size - scan.valid_bytes
        if backup:
            bak = path.with_name(path.name + ".truncated")
            os.replace(path, bak)
            result.backups.append(bak)
        os.replace(tmp, path)
        result.repaired.append(path)
        result.messages[path.name] = count
    if Path(uri).is_dir():
        bag = BagData(bag_dir)
        custom = (bag.metadata or {}).get("custom_data") or None
        result.metadata = write_metadata(bag_dir, bag.topics.values(), bag.files, custom)
    return result


# --------------------------------------------------------------------------------------------
# Info
# --------------------------------------------------------------------------------------------


def _format_size(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{n} B"


def _format_stamp(ns: int) -> str:
    dt = datetime.datetime.fromtimestamp(ns / 1e9)
    frac = f"{ns % 1_000_000_000:09d}"
    return f"{dt.strftime('%b %e %Y %H:%M:%S')}.{frac} ({ns // 1_000_000_000}.{frac})"


def format_info(bag: BagData) -> str:
    """The ``ros2 bag info`` text of a bag, plus the rate of each topic and a warning line
    for truncated files."""
    lines: list[str] = []
    for p in bag.truncated_files:
        lines.append(
            f"WARNING: {p.name} is truncated (not finalized: recorder killed or still running);"
            f" its complete records are read. Run `visforce bag repair {bag.uri}`."
        )
    lines.append("")
    names = [f.path.name for f in bag.files]
    lines.append(f"Files:             {names[0]}")
    lines += [f"                   {n}" for n in names[1:]]
    lines.append(f"Bag size:          {_format_size(bag.size)}")
    lines.append(f"Storage id:        {STORAGE_ID}")
    distro = (bag.metadata or {}).get("ros_distro") or ROS_DISTRO
    lines.append(f"ROS Distro:        {distro}")
    dur = bag.duration_ns
    lines.append(f"Duration:          {dur // 10**9}.{dur % 10**9:09d}s")
    if bag.message_count:
        lines.append(f"Start:             {_format_stamp(bag.start_ns)}")
        lines.append(f"End:               {_format_stamp(bag.end_ns)}")
    lines.append(f"Messages:          {bag.message_count}")
    topics = sorted(bag.topics.values(), key=lambda t: t.name)
    width_name = max((len(t.name) for t in topics), default=0)
    width_type = max((len(t.type) for t in topics), default=0)
    rows = []
    for t in topics:
        rate = (t.message_count - 1) / (dur / 1e9) if dur > 0 and t.message_count > 1 else 0.0
        rows.append(
            f"Topic: {t.name:<{width_name}} | Type: {t.type:<{width_type}} | "
            f"Count: {t.message_count} | Serialization Format: {t.serialization_format} | "
            f"Rate: {rate:.2f} Hz"
        )
    if rows:
        lines.append(f"Topic information: {rows[0]}")
        lines += [f"                   {r}" for r in rows[1:]]
    else:
        lines.append("Topic information: ")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# Playback timing
# --------------------------------------------------------------------------------------------


@dataclass
class PlaybackTimeline:
    """Maps bag log time to wall time for playback at ``rate`` (2.0 = twice as fast).

    ``first_ns`` is the bag time played at wall time ``wall_start`` (a monotonic clock)."""

    first_ns: int
    rate: float
    wall_start: float

    def __post_init__(self) -> None:
        if not (self.rate > 0 and self.rate < float("inf")):
            raise BagError(f"rate must be a positive number, got {self.rate}")

    def wall_time(self, log_ns: int) -> float:
        """When (monotonic seconds) the message logged at ``log_ns`` is due."""
        return self.wall_start + (log_ns - self.first_ns) / 1e9 / self.rate

    def bag_time(self, wall: float) -> int:
        """The bag time [ns] being played at monotonic time ``wall`` (for /clock)."""
        return self.first_ns + int((wall - self.wall_start) * self.rate * 1e9)


def parse_remaps(items: Iterable[str]) -> dict[str, str]:
    """``["/a:=/b", ...]`` -> ``{"/a": "/b"}``; BagError naming a malformed item."""
    out: dict[str, str] = {}
    for item in items:
        src, sep, dst = str(item).partition(":=")
        if not sep or not src.strip() or not dst.strip():
            raise BagError(f"invalid remap '{item}': expected 'from:=to', e.g. '/a:=/b'")
        src, dst = src.strip(), dst.strip()
        out["/" + src.lstrip("/")] = "/" + dst.lstrip("/")
    return out
