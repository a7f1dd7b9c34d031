"""The bag writer: ``metadata.yaml`` and MCAP files with small flushed chunks (crash
safety: :mod:`exo_core.bag.format`).
"""

from __future__ import annotations

import atexit
import os
import struct
import threading
import time
import weakref
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from exo_core.bag.errors import BagError, BagWriteError
from exo_core.bag.format import _MAX_TIME, MAGIC, METADATA_VERSION, ROS_DISTRO
from exo_core.bag.msgdefs import MessageDefinition, message_definition
from exo_core.bag.qos import QosProfile, parse_qos_yaml, qos_yaml
from exo_core.bag.yamlout import _yaml_dump
from exo_core.common.errors import ExoError

# ----------------------------------------------------------------------------------- metadata.yaml


def _metadata_dict(files: Sequence[_FileStats], topics: Sequence[_TopicState],
                   custom_data: Mapping[str, str] | None, ros_distro: str) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` content (version 9), in rosbag2's key order."""
    count = sum(f.count for f in files)
    start = min((f.start for f in files if f.count), default=_MAX_TIME)
    end = max((f.end for f in files if f.count), default=_MAX_TIME)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start if count else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": [p.to_dict() for p in t.qos],
                    "type_description_hash": t.type_hash,
                },
                "message_count": t.count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.name for f in files],
        "files": [
            {
                "path": f.name,
                "starting_time": {"nanoseconds_since_epoch": f.start if f.count else _MAX_TIME},
                "duration": {"nanoseconds": f.end - f.start if f.count else 0},
                "message_count": f.count,
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }


def _write_text_atomic(path: Path, text: str, fsync: bool) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        if fsync:
            os.fsync(f.fileno())
    os.replace(tmp, path)


# ------------------------------------------------------------------------------------- MCAP writer


@dataclass
class _FileStats:
    name: str
    count: int = 0
    start: int = _MAX_TIME
    end: int = 0

    def add(self, t: int) -> None:
        self.count += 1
        self.start = min(self.start, t)
        self.end = max(self.end, t)


@dataclass
class _TopicState:
    name: str
    type: str
    qos_text: str
    qos: list[QosProfile]
    type_hash: str
    definition: MessageDefinition
    extra_metadata: dict[str, str] = field(default_factory=dict)
    count: int = 0


class _McapFile:
    """One MCAP file being written: chunking, indexes, summary. Not thread-safe by itself."""

    def __init__(self, path: Path, *, chunk_size: int, fsync: bool, library: str,
                 chunk_crc: bool = True, zstd_level: int | None = None) -> None:
        self.path = path
        self._chunk_crc = chunk_crc
        self._zstd = None
        if zstd_level is not None:
            import zstandard

            self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self.stats = _FileStats(path.name)
        self._fsync = fsync
        self._chunk_size = chunk_size
        try:
            self._f: BinaryIO = open(path, "xb", buffering=0)
        except OSError as exc:
            raise BagWriteError(f"cannot create {path}: {exc.strerror or exc}") from None
        self.offset = 0
        self.schema_ids: dict[str, int] = {}  # type name -> schema id in this file
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: dict[int, int] = {}
        self._metadata_count = 0
        self._chunk = RecordBuilder()
        self._chunk_msgs: dict[int, list[tuple[int, int]]] = {}
        self._chunk_n = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self.chunk_opened = 0.0  # time.monotonic() of the open chunk's first message
        rb = RecordBuilder()
        Header(profile="ros2", library=library).write(rb)
        self._emit(MAGIC + rb.end(), sync=True)

    # Schema/Channel records go into the chunk stream (libmcap's layout); they reach the file
    # with the first chunk that carries messages, before those messages.
    def add_schema(self, schema: Schema) -> None:
        self._schemas[schema.id] = schema
        schema.write(self._chunk)

    def add_channel(self, channel: Channel) -> None:
        self._channels[channel.id] = channel
        self._channel_counts.setdefault(channel.id, 0)
        channel.write(self._chunk)

    def add_message(self, channel_id: int, log_time: int, publish_time: int, data: bytes,
                    sequence: int) -> None:
        if self._chunk_n == 0:
            self._chunk_start = self._chunk_end = log_time
            self.chunk_opened = time.monotonic()
        self._chunk_msgs.setdefault(channel_id, []).append((log_time, self._chunk.count))
        Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                publish_time=publish_time, data=data).write(self._chunk)
        self._chunk_n += 1
        self._chunk_start = min(self._chunk_start, log_time)
        self._chunk_end = max(self._chunk_end, log_time)
        self._channel_counts[channel_id] = self._channel_counts.get(channel_id, 0) + 1
        self.stats.add(log_time)
        if self._chunk.count >= self._chunk_size:
            self.flush_chunk()

    @property
    def chunk_count(self) -> int:
        """Chunks written so far."""
        return len(self._chunk_indexes)

    @property
    def pending(self) -> int:
        """Messages in the open (unwritten) chunk."""
        return self._chunk_n

    def flush_chunk(self) -> None:
        """Write the open chunk and its message indexes (no-op when it holds no message)."""
        if self._chunk_n == 0:
            return
        data = self._chunk.end()
        stored, compression = (data, "") if self._zstd is None else (self._zstd.compress(data), "zstd")
        chunk = Chunk(compression=compression, data=stored, message_start_time=self._chunk_start,
                      message_end_time=self._chunk_end,
                      uncompressed_crc=zlib.crc32(data) if self._chunk_crc else 0,
                      uncompressed_size=len(data))
        rb = RecordBuilder()
        chunk.write(rb)
        chunk_len = rb.count
        index_offsets: dict[int, int] = {}
        for cid, recs in self._chunk_msgs.items():
            index_offsets[cid] = self.offset + rb.count
            MessageIndex(channel_id=cid, records=recs).write(rb)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=self.offset, chunk_length=chunk_len,
            message_index_offsets=index_offsets, message_index_length=rb.count - chunk_len,
            compression=compression, compressed_size=len(stored), uncompressed_size=len(data)))
        self._chunk_msgs = {}
        self._chunk_n = 0
        self._emit(rb.end(), sync=True)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self.flush_chunk()
        rb = RecordBuilder()
        Metadata(name=name, metadata=data).write(rb)
        self._metadata_indexes.append(MetadataIndex(offset=self.offset, length=rb.count, name=name))
        self._metadata_count += 1
        self._emit(rb.end(), sync=False)

    def _emit(self, data: bytes, *, sync: bool) -> None:
        view = memoryview(data)
        try:
            while view:
                n = self._f.write(view)
                if n is None:  # pragma: no cover - only for non-blocking files
                    continue
                view = view[n:]
            if sync and self._fsync:
                os.fsync(self._f.fileno())
        except OSError as exc:
            raise BagWriteError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self.offset += len(data)

    def close(self) -> None:
        self.flush_chunk()
        # Schema/Channel records that never reached a chunk (topics without messages).
        leftover = self._chunk.end()
        rb = RecordBuilder()
        DataEnd(data_section_crc=0).write(rb)
        self._emit(leftover + rb.end(), sync=False)
        summary_start = self.offset
        sb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records: Iterable[Any]) -> None:
            start = sb.count
            for r in records:
                r.write(sb)
            if sb.count > start:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                             group_length=sb.count - start))

        times = [(c.message_start_time, c.message_end_time) for c in self._chunk_indexes]
        stats = Statistics(
            message_count=self.stats.count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=self._metadata_count, chunk_count=len(self._chunk_indexes),
            message_start_time=min((a for a, _ in times), default=0),
            message_end_time=max((b for _, b in times), default=0),
            channel_message_counts=dict(self._channel_counts))
        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + sb.count
        for o in offsets:
            o.write(sb)
        summary = sb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        fb = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=crc).write(fb)
        self._emit(summary + fb.end() + MAGIC, sync=True)
        try:
            if self._fsync:
                os.fsync(self._f.fileno())
            self._f.close()
        except OSError as exc:
            raise BagWriteError(f"cannot close {self.path}: {exc.strerror or exc}") from None

    def abandon(self) -> None:
        """Close the OS file without a summary (used after a write error)."""
        try:
            self._f.close()
        except OSError:
            pass


class BagWriter:
    """Write a rosbag2 bag directory (MCAP storage, rosbag2 Jazzy layout; see the module doc).

    ``path`` is the bag directory; it must not exist (or be empty). Files are
    ``<path>/<path.name>_<i>.mcap``. ``chunk_size`` (bytes) and ``flush_period`` (seconds of
    wall time) bound what a SIGKILL can lose; ``fsync=True`` also survives power loss (one
    ``fsync`` per chunk). ``max_file_size`` (bytes, 0 = never) starts a new file once a file
    has grown past it (checked after each chunk). ``background_flush`` runs a daemon thread
    that closes chunks older than ``flush_period`` even when no message arrives.
    ``chunk_crc=False`` writes chunk CRCs as 0 (rosbag2's default; CRCs make damage
    detectable, so they are on by default). ``max_duration`` (ns of log time, 0 = never) starts a new
    file before a message that lies that far past the file's first. ``zstd_level``: compress each chunk
    with zstd at this level (as rosbag2's MCAP plugin does with its ``zstd_fast``/``zstd_small`` presets;
    None: uncompressed chunks). Only ``storage_id='mcap'`` is supported. Thread-safe.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = 4096,
        storage_id: str = "mcap",
        flush_period: float = 0.5,
        fsync: bool = False,
        max_file_size: int = 0,
        background_flush: bool = True,
        custom_data: Mapping[str, str] | None = None,
        ros_distro: str = ROS_DISTRO,
        library: str | None = None,
        chunk_crc: bool = True,
        max_duration: int = 0,
        zstd_level: int | None = None,
    ) -> None:
        if storage_id != "mcap":
            raise BagWriteError(f"storage_id {storage_id!r} is not supported (only 'mcap')")
        if not isinstance(chunk_size, int) or not 64 <= chunk_size <= 1 << 30:
            raise BagWriteError(f"chunk_size {chunk_size!r} is not an integer in [64, 2**30] bytes")
        if not isinstance(flush_period, (int, float)) or not 0.001 <= flush_period <= 3600:
            raise BagWriteError(f"flush_period {flush_period!r} is not in [0.001, 3600] s")
        if not isinstance(max_file_size, int) or max_file_size < 0:
            raise BagWriteError(f"max_file_size {max_file_size!r} is not a non-negative integer (bytes)")
        if not isinstance(max_duration, int) or max_duration < 0:
            raise BagWriteError(f"max_duration {max_duration!r} is not a non-negative integer (ns)")
        if zstd_level is not None and (not isinstance(zstd_level, int) or not -7 <= zstd_level <= 22):
            raise BagWriteError(f"zstd_level {zstd_level!r} is not an integer in [-7, 22]")
        for k, v in (custom_data or {}).items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise BagWriteError(f"custom_data entry {k!r}: {v!r} is not str: str")
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagWriteError(f"output {self.path} already exists (bag directories are never overwritten)")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BagWriteError(f"cannot create bag directory {self.path}: {exc.strerror or exc}") from None
        from importlib.metadata import version

        self._library = library or f"exo_core.bag (python mcap {version('mcap')})"
        self._chunk_size = chunk_size
        self._flush_period = float(flush_period)
        self._fsync = fsync
        self._max_file_size = max_file_size
        self._custom_data = dict(custom_data or {})
        self._ros_distro = ros_distro
        self._chunk_crc = chunk_crc
        self._max_duration = max_duration
        self._zstd_level = zstd_level
        self._lock = threading.RLock()
        self._topics: dict[str, _TopicState] = {}
        self._channel_of: dict[str, int] = {}
        self._done_files: list[_FileStats] = []
        self._closed = False
        self._file: _McapFile | None = None
        self._open_file()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        _OPEN_WRITERS.add(self)
        if background_flush:
            self._thread = threading.Thread(target=BagWriter._flusher, args=(weakref.ref(self), self._stop),
                                            name=f"BagWriter flush {self.path.name}", daemon=True)
            self._thread.start()

    # -- files
    def _open_file(self) -> None:
        idx = len(self._done_files)
        f = _McapFile(self.path / f"{self.path.name}_{idx}.mcap", chunk_size=self._chunk_size,
                      fsync=self._fsync, library=self._library, chunk_crc=self._chunk_crc,
                      zstd_level=self._zstd_level)
        self._file = f
        for i, t in enumerate(self._topics.values(), start=1):
            self._register(f, i, t)

    @staticmethod
    def _register(f: _McapFile, channel_id: int, t: _TopicState) -> None:
        if t.type not in f.schema_ids:
            f.schema_ids[t.type] = len(f.schema_ids) + 1
            f.add_schema(Schema(id=f.schema_ids[t.type], name=t.type, encoding=t.definition.encoding,
                                data=t.definition.data))
        meta = {"offered_qos_profiles": t.qos_text, "topic_type_hash": t.type_hash, **t.extra_metadata}
        f.add_channel(Channel(id=channel_id, topic=t.name, message_encoding="cdr",
                              schema_id=f.schema_ids[t.type], metadata=meta))

    def _check_open(self) -> _McapFile:
        if self._closed or self._file is None:
            raise BagWriteError(f"bag {self.path} is closed")
        return self._file

    @staticmethod
    def _flusher(ref: weakref.ref[BagWriter], stop: threading.Event) -> None:
        """Background thread: close chunks older than ``flush_period`` (holds no strong reference)."""
        while True:
            w = ref()
            if w is None:
                return
            period = w._flush_period
            del w
            if stop.wait(period / 4):
                return
            w = ref()
            if w is None:
                return
            with w._lock:
                if w._closed or w._file is None:
                    return
                if w._file.pending and time.monotonic() - w._file.chunk_opened >= w._flush_period:
                    try:
                        w._after_chunk(force=True)
                    except BagError:
                        return
            del w

    def _after_chunk(self, *, force: bool = False) -> None:
        f = self._check_open()
        if force:
            f.flush_chunk()
        if self._max_file_size and f.offset >= self._max_file_size and f.pending == 0 and f.stats.count:
            self._finish_file()
            self._open_file()

    def _finish_file(self) -> None:
        f = self._check_open()
        f.flush_chunk()
        done = [*self._done_files, f.stats]
        meta = _metadata_dict(done, list(self._topics.values()), self._custom_data, self._ros_distro)
        f.add_metadata("rosbag2", {"serialized_metadata": _yaml_dump(meta)})
        f.close()
        self._done_files.append(f.stats)
        self._file = None

    # -- public API
    def add_topic(
        self,
        name: str,
        type: str,
        qos_yaml: str | None = None,
        *,
        definition: MessageDefinition | None = None,
        channel_metadata: Mapping[str, str] | None = None,
    ) -> int:
        """Declare topic ``name`` of message type ``type`` (``pkg/msg/Type``); returns its channel id.

        ``qos_yaml`` is the ``offered_qos_profiles`` string (see :func:`qos_yaml`; default: one
        :class:`QosProfile` with rosbag2's recorded defaults). The schema comes from the installed
        ``.msg`` files unless ``definition`` is given (e.g. copied from another bag).
        ``channel_metadata`` adds further channel metadata entries. Declaring the same topic
        again with the same type returns the existing id.
        """
        with self._lock:
            f = self._check_open()
            if not isinstance(name, str) or not name.startswith("/") or len(name) < 2:
                raise BagWriteError(f"topic name {name!r} is not an absolute ROS name ('/x')")
            if name in self._topics:
                if self._topics[name].type != type:
                    old = self._topics[name].type
                    raise BagWriteError(f"topic {name} was declared with type {old}, not {type}")
                return self._channel_of[name]
            d = definition if definition is not None else message_definition(type)
            if definition is None and d.name != type:
                raise BagWriteError(f"message type {type!r} must be written as {d.name!r}")
            text = qos_yaml_default() if qos_yaml is None else qos_yaml
            try:
                profiles = parse_qos_yaml(text)
            except ExoError as exc:
                raise BagWriteError(f"topic {name}: {exc}") from None
            extra = dict(channel_metadata or {})
            t = _TopicState(name=name, type=type, qos_text=text, qos=profiles, type_hash=d.type_hash,
                            definition=d, extra_metadata=extra)
            self._topics[name] = t
            cid = len(self._topics)
            self._channel_of[name] = cid
            self._register(f, cid, t)
            return cid

    def write(self, topic: str, data: bytes | bytearray | memoryview, log_time_ns: int,
              publish_time_ns: int | None = None, *, sequence: int = 0) -> None:
        """Append one serialized (CDR) message on ``topic``.

        ``log_time_ns`` is the receive time (ns since the epoch, rosbag2's ``recv_timestamp``);
        ``publish_time_ns`` defaults to it. Messages need not be in time order.
        """
        with self._lock:
            f = self._check_open()
            cid = self._channel_of.get(topic)
            if cid is None:
                raise BagWriteError(f"topic {topic!r} was not declared with add_topic")
            if not isinstance(data, (bytes, bytearray, memoryview)):
                raise BagWriteError(f"message data for {topic} must be bytes, not {type(data).__name__}")
            pub = log_time_ns if publish_time_ns is None else publish_time_ns
            for label, v in (("log_time_ns", log_time_ns), ("publish_time_ns", pub)):
                if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= _MAX_TIME:
                    raise BagWriteError(f"{label} {v!r} for {topic} is not an integer in [0, 2**63) ns")
            if not 0 <= sequence < 2**32:
                raise BagWriteError(f"sequence {sequence!r} is not in [0, 2**32)")
            try:
                if self._max_duration and f.stats.count and log_time_ns - f.stats.start >= self._max_duration:
                    self._finish_file()  # split by duration: this message starts the next file
                    self._open_file()
                    f = self._check_open()
                chunks_before = f.chunk_count
                f.add_message(cid, log_time_ns, pub, bytes(data), sequence)
                if f.pending and time.monotonic() - f.chunk_opened >= self._flush_period:
                    f.flush_chunk()
                if f.chunk_count != chunks_before:
                    self._after_chunk()
            except BagWriteError:
                self._fail()
                raise
            self._topics[topic].count += 1

    def flush(self) -> None:
        """Write the open chunk now (it is then safe from a SIGKILL)."""
        with self._lock:
            self._check_open()
            self._after_chunk(force=True)

    @property
    def messages_written(self) -> int:
        """Messages written so far (all files, all topics)."""
        with self._lock:
            return sum(t.count for t in self._topics.values())

    @property
    def topic_counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        with self._lock:
            return {t.name: t.count for t in self._topics.values()}

    @property
    def files(self) -> list[Path]:
        """The bag's MCAP files so far (the last one is open until :meth:`close`)."""
        with self._lock:
            names = [s.name for s in self._done_files] + ([self._file.path.name] if self._file else [])
            return [self.path / n for n in names]

    def _fail(self) -> None:
        self._closed = True
        _OPEN_WRITERS.discard(self)
        self._stop.set()
        if self._file is not None:
            self._file.abandon()

    def close(self) -> None:
        """Write the last chunk, the file summary and metadata.yaml. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._stop.set()
            try:
                self._finish_file()
                meta = _metadata_dict(self._done_files, list(self._topics.values()), self._custom_data,
                                      self._ros_distro)
                _write_text_atomic(self.path / "metadata.yaml",
                                   _yaml_dump({"rosbag2_bagfile_information": meta}), self._fsync)
            except OSError as exc:
                raise BagWriteError(f"cannot write {self.path / 'metadata.yaml'}: {exc}") from None
            finally:
                self._closed = True
                _OPEN_WRITERS.discard(self)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()

    def __del__(self) -> None:
        # A writer dropped without close() still gets its summary and metadata.yaml.
        try:
            if not getattr(self, "_closed", True):
                self.close()
        except Exception:  # noqa: BLE001 - nothing sensible to do in a finalizer
            pass

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_OPEN_WRITERS: weakref.WeakSet[BagWriter] = weakref.WeakSet()


@atexit.register
def _close_open_writers() -> None:
    """Finish bags still open at a normal interpreter exit (not on SIGKILL, by nature)."""
    for w in list(_OPEN_WRITERS):
        try:
            w.close()
        except BagError:
            pass


def qos_yaml_default() -> str:
    """The default ``offered_qos_profiles`` string: one :class:`QosProfile` with default values."""
    return qos_yaml(QosProfile())
