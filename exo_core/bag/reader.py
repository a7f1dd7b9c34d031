"""The bag reader: scanning MCAP files (summary or records), ``Bag`` and ``open_bag``, ``BagInfo``.
"""

from __future__ import annotations

import heapq
import io
import os
import re
import struct
import time
import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

import yaml
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
    Statistics,
)

from exo_core.bag.cdr import _decode, _decoders
from exo_core.bag.errors import BagError, CorruptBagError, TruncatedBagError
from exo_core.bag.format import _FOOTER_LEN, _MAX_TIME, _MAX_UNCOMPRESSED, MAGIC
from exo_core.bag.qos import parse_qos_yaml
from exo_core.bag.services import ServiceInfo, count_events, decodable, is_service_event, service_of
from exo_core.bag.yamlout import _yaml_load
from exo_core.common.errors import ExoError

# ------------------------------------------------------------------------------------- MCAP reader


class _StrictStream(ReadDataStream):
    """ReadDataStream that fails on a short read instead of returning fewer bytes."""

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise EOFError(f"record ends {length - len(data)} bytes early")
        return data


def _parse(cls: Any, body: bytes, *args: Any) -> Any:
    # Trailing bytes after the known fields are allowed (the spec lets records grow).
    return cls.read(_StrictStream(io.BytesIO(body)), *args)


_PARSE_ERRORS = (McapError, EOFError, struct.error, ValueError, UnicodeDecodeError, KeyError,
                 IndexError, OverflowError, TypeError, MemoryError)


@dataclass
class _ChunkRef:
    start: int
    end: int
    offset: int  # file offset of the Chunk record's opcode
    partial: bytes | None = None  # salvaged inner-record bytes of a truncated last chunk


@dataclass
class _LooseMsg:
    offset: int
    message: Message


@dataclass
class _FileScan:
    path: Path
    size: int
    complete: bool = False
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: list[_ChunkRef] = field(default_factory=list)
    loose: list[_LooseMsg] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    start: int = _MAX_TIME
    end: int = 0
    problem: str = ""  # why the file is not complete
    warnings: list[str] = field(default_factory=list)
    intact_end: int = 0
    salvaged: int = 0
    lost_records: int = 0
    damaged_chunks: int = 0

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def count(self, cid: int, t: int) -> None:
        self.counts[cid] = self.counts.get(cid, 0) + 1
        self.start = min(self.start, t)
        self.end = max(self.end, t)


def _decompress(path: Path, offset: int, chunk: Chunk) -> bytes:
    where = f"{path}: Chunk record at byte {offset}"
    if chunk.uncompressed_size > _MAX_UNCOMPRESSED:
        raise CorruptBagError(f"{where}: uncompressed size {chunk.uncompressed_size} is implausible")
    if chunk.compression == "":
        data = chunk.data
    elif chunk.compression == "zstd":
        import zstandard

        try:
            data = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size)
        except zstandard.ZstdError as exc:
            raise CorruptBagError(f"{where}: zstd data does not decompress: {exc}") from None
    elif chunk.compression == "lz4":
        import lz4.frame

        try:
            data = lz4.frame.decompress(chunk.data)
        except RuntimeError as exc:
            raise CorruptBagError(f"{where}: lz4 data does not decompress: {exc}") from None
    else:
        raise CorruptBagError(f"{where}: unknown compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise CorruptBagError(f"{where}: holds {len(data)} bytes, its header says {chunk.uncompressed_size}")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise CorruptBagError(f"{where}: CRC mismatch (damaged data)")
    return data


def _inner_records(path: Path, offset: int, data: bytes, *, partial: bool = False
                   ) -> Iterator[Schema | Channel | Message]:
    """Schema/Channel/Message records inside chunk data; a partial tail stops at the first cut."""
    pos = 0
    n = len(data)
    while pos < n:
        if pos + 9 > n:
            if partial:
                return
            raise CorruptBagError(f"{path}: Chunk record at byte {offset}: inner record at {pos} is cut")
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if length > n - pos - 9:
            if partial:
                return
            raise CorruptBagError(
                f"{path}: Chunk record at byte {offset}: inner record (opcode {op:#x}) at {pos} "
                f"claims {length} bytes, the chunk has {n - pos - 9} left")
        body = data[pos + 9:pos + 9 + length]
        try:
            if op == Opcode.MESSAGE:
                yield _parse(Message, body, length)
            elif op == Opcode.SCHEMA:
                yield _parse(Schema, body)
            elif op == Opcode.CHANNEL:
                yield _parse(Channel, body)
        except _PARSE_ERRORS as exc:
            raise CorruptBagError(
                f"{path}: Chunk record at byte {offset}: inner record (opcode {op:#x}) at {pos} "
                f"is malformed: {exc!r}") from None
        pos += 9 + length


class _RecordFile:
    """Random access to the records of one MCAP file (bounded reads, no trust in lengths)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.f: BinaryIO = open(path, "rb")
            self.size = os.fstat(self.f.fileno()).st_size
        except OSError as exc:
            raise BagError(f"cannot open {path}: {exc.strerror or exc}") from None

    def close(self) -> None:
        self.f.close()

    def read(self, offset: int, n: int) -> bytes:
        self.f.seek(offset)
        return self.f.read(n)

    def record(self, offset: int) -> tuple[int, bytes, int] | None:
        """(opcode, body, next offset) of the record at ``offset``; None if it is cut short."""
        head = self.read(offset, 9)
        if len(head) < 9:
            return None
        op = head[0]
        (length,) = struct.unpack_from("<Q", head, 1)
        if length > self.size - offset - 9:
            return None
        body = self.read(offset + 9, length)
        if len(body) != length:
            return None
        return op, body, offset + 9 + length

    def chunk_at(self, ref: _ChunkRef) -> bytes:
        if ref.partial is not None:
            return ref.partial
        rec = self.record(ref.offset)
        if rec is None or rec[0] != Opcode.CHUNK:
            raise CorruptBagError(
                f"{self.path}: no complete Chunk record at byte {ref.offset} (chunk index points there)")
        try:
            chunk = _parse(Chunk, rec[1])
        except _PARSE_ERRORS as exc:
            raise CorruptBagError(
                f"{self.path}: Chunk record at byte {ref.offset} is malformed: {exc!r}") from None
        return _decompress(self.path, ref.offset, chunk)


def _check_header(rf: _RecordFile, scan: _FileScan) -> int:
    if rf.read(0, 8) != MAGIC:
        raise CorruptBagError(f"{rf.path}: not an MCAP file (bad magic at byte 0)")
    rec = rf.record(8)
    if rec is None:
        raise TruncatedBagError(f"{rf.path}: truncated MCAP file (the Header record at byte 8 is cut)")
    if rec[0] != Opcode.HEADER:
        raise CorruptBagError(f"{rf.path}: the first record (byte 8) is opcode {rec[0]:#x}, not a Header")
    try:
        scan.header = _parse(Header, rec[1])
    except _PARSE_ERRORS as exc:
        raise CorruptBagError(f"{rf.path}: Header record at byte 8 is malformed: {exc!r}") from None
    if scan.header is not None and scan.header.profile != "ros2":
        scan.warnings.append(f"{rf.path}: MCAP profile is {scan.header.profile!r}, not 'ros2'")
    return rec[2]


_SUMMARY_TYPES: dict[int, Any] = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
                                  Opcode.STATISTICS: Statistics, Opcode.CHUNK_INDEX: ChunkIndex}


def summary_record(op: int, body: bytes) -> Schema | Channel | Statistics | ChunkIndex | None:
    """The summary-section record of opcode ``op`` that a reader uses (None for the others); raises one
    of ``_PARSE_ERRORS`` for a malformed one."""
    cls = _SUMMARY_TYPES.get(op)
    return None if cls is None else _parse(cls, body)


def _read_summary(rf: _RecordFile, scan: _FileScan) -> bool:
    """Fill ``scan`` from the footer and summary; False if the file has no usable summary."""
    if rf.size < 8 + _FOOTER_LEN + 8 or rf.read(rf.size - 8, 8) != MAGIC:
        return False
    foot_at = rf.size - 8 - _FOOTER_LEN
    rec = rf.record(foot_at)
    if rec is None or rec[0] != Opcode.FOOTER or rec[2] != rf.size - 8:
        return False
    try:
        footer = _parse(Footer, rec[1])
    except _PARSE_ERRORS:
        return False
    if footer.summary_start == 0:
        return False
    where = f"{rf.path}: summary section"
    if not 16 <= footer.summary_start <= foot_at:
        raise CorruptBagError(f"{where}: footer points to byte {footer.summary_start}, outside the file")
    summary = rf.read(footer.summary_start, foot_at - footer.summary_start)
    if footer.summary_crc:
        crc = zlib.crc32(summary + rf.read(foot_at, 1 + 8 + 16))
        if crc != footer.summary_crc:
            raise CorruptBagError(f"{where}: CRC mismatch (damaged summary): `exo bag info --verify` says "
                                  "what else is damaged, `exo bag recover` rebuilds it from the chunks")
    stats = None
    pos = 0
    chunk_indexes: list[ChunkIndex] = []
    while pos < len(summary):
        if pos + 9 > len(summary):
            raise CorruptBagError(f"{where}: record at byte {footer.summary_start + pos} is cut")
        op = summary[pos]
        (length,) = struct.unpack_from("<Q", summary, pos + 1)
        if length > len(summary) - pos - 9:
            raise CorruptBagError(f"{where}: record (opcode {op:#x}) at byte {footer.summary_start + pos} "
                                  "runs past the footer")
        body = summary[pos + 9:pos + 9 + length]
        try:
            item = summary_record(op, body)
            if isinstance(item, Schema):
                scan.schemas[item.id] = item
            elif isinstance(item, Channel):
                scan.channels[item.id] = item
            elif isinstance(item, Statistics):
                stats = item
            elif isinstance(item, ChunkIndex):
                chunk_indexes.append(item)
        except _PARSE_ERRORS as exc:
            raise CorruptBagError(f"{where}: record (opcode {op:#x}) at byte {footer.summary_start + pos} "
                                  f"is malformed: {exc!r}") from None
        pos += 9 + length
    if (stats is None or (stats.message_count and not chunk_indexes)
            or stats.chunk_count != len(chunk_indexes)):
        return False  # unindexed or foreign layout: scan instead
    for ci in chunk_indexes:
        if not 8 <= ci.chunk_start_offset < footer.summary_start:
            raise CorruptBagError(
                f"{where}: chunk index points to byte {ci.chunk_start_offset}, outside the data")
        scan.chunks.append(_ChunkRef(ci.message_start_time, ci.message_end_time, ci.chunk_start_offset))
    scan.counts = {int(k): int(v) for k, v in stats.channel_message_counts.items() if v}
    if stats.message_count != sum(scan.counts.values()):
        raise CorruptBagError(f"{where}: Statistics message_count {stats.message_count} differs from its "
                              f"per-channel counts ({sum(scan.counts.values())})")
    if stats.message_count:
        scan.start, scan.end = stats.message_start_time, stats.message_end_time
        held = [ci for ci in chunk_indexes if ci.message_index_offsets]  # chunks with messages
        first = min((ci.message_start_time for ci in held), default=scan.start)
        last = max((ci.message_end_time for ci in held), default=scan.end)
        if (first, last) != (scan.start, scan.end):  # the chunk indexes are the data's own account
            scan.warnings.append(f"{rf.path}: the Statistics record says the messages span "
                                 f"{scan.start}-{scan.end} ns, the chunk indexes {first}-{last} ns: "
                                 "the chunk indexes' span is shown")
            scan.start, scan.end = first, last
    scan.intact_end = rf.size
    scan.complete = True
    return True


def _scan(rf: _RecordFile, scan: _FileScan, pos: int, *, tolerant: bool) -> None:
    """Walk the data section record by record (no summary, or an unindexed file)."""
    scan.intact_end = pos
    while True:
        head = rf.read(pos, 9)
        if len(head) == 0:
            scan.problem = f"ends at byte {pos} without a DataEnd/Footer record"
            break
        rec = rf.record(pos)
        if rec is None:
            scan.problem = f"record at byte {pos} is cut short (file ends at byte {rf.size})"
            if len(head) == 9 and head[0] == Opcode.CHUNK:
                _salvage_chunk(rf, scan, pos)
            elif len(head) == 9 and head[0] == Opcode.MESSAGE:
                scan.lost_records += 1
            break
        op, body, nxt = rec
        try:
            if op == Opcode.CHUNK:
                chunk = _parse(Chunk, body)
                try:
                    data = _decompress(rf.path, pos, chunk)
                    inner = list(_inner_records(rf.path, pos, data))
                except CorruptBagError as exc:
                    if not tolerant:
                        raise
                    scan.warnings.append(f"skipped: {exc}")
                    scan.damaged_chunks += 1
                    pos = nxt
                    continue
                self_ref = _ChunkRef(chunk.message_start_time, chunk.message_end_time, pos)
                _take_inner(scan, inner, rf.path, pos)
                if any(isinstance(r, Message) for r in inner):
                    self_ref.start = min(r.log_time for r in inner if isinstance(r, Message))
                    self_ref.end = max(r.log_time for r in inner if isinstance(r, Message))
                    scan.chunks.append(self_ref)
            elif op == Opcode.MESSAGE:
                m = _parse(Message, body, len(body))
                _take_inner(scan, [m], rf.path, pos)
                scan.loose.append(_LooseMsg(pos, m))
            elif op == Opcode.SCHEMA:
                _take_inner(scan, [_parse(Schema, body)], rf.path, pos)
            elif op == Opcode.CHANNEL:
                _take_inner(scan, [_parse(Channel, body)], rf.path, pos)
            elif op == Opcode.METADATA:
                scan.metadata.append(_parse(Metadata, body))
            elif op == Opcode.HEADER:
                raise CorruptBagError(f"{rf.path}: second Header record at byte {pos}")
            elif op in (Opcode.DATA_END, Opcode.FOOTER):
                scan.intact_end = nxt
                if op == Opcode.FOOTER:
                    scan.complete = True
                    return
                # DataEnd: the summary follows; its records repeat what we have.
                scan.complete = rf.read(rf.size - 8, 8) == MAGIC
                if not scan.complete:
                    scan.problem = "summary section after DataEnd is cut short"
                return
            elif op == 0 or op > 0x7F:
                raise CorruptBagError(f"{rf.path}: invalid record opcode {op:#x} at byte {pos}")
        except CorruptBagError:
            if not tolerant:
                raise
            scan.problem = f"damaged record at byte {pos}"
            break
        except _PARSE_ERRORS as exc:
            if not tolerant:
                raise CorruptBagError(f"{rf.path}: record (opcode {op:#x}) at byte {pos} is malformed: "
                                      f"{exc!r}") from None
            scan.problem = f"malformed record (opcode {op:#x}) at byte {pos}"
            break
        pos = nxt
        scan.intact_end = pos


def _take_inner(scan: _FileScan, records: Iterable[Schema | Channel | Message], path: Path,
                offset: int) -> None:
    for r in records:
        if isinstance(r, Schema):
            scan.schemas[r.id] = r
        elif isinstance(r, Channel):
            scan.channels[r.id] = r
        else:
            if r.channel_id not in scan.channels:
                raise CorruptBagError(f"{path}: Message record (in the record at byte {offset}) refers to "
                                      f"channel {r.channel_id}, which has no Channel record before it")
            scan.count(r.channel_id, r.log_time)


def _salvage_chunk(rf: _RecordFile, scan: _FileScan, pos: int) -> None:
    """Keep the complete messages of a cut-off uncompressed Chunk (the writer died mid-write)."""
    data = rf.read(pos + 9, rf.size - pos - 9)
    try:
        s = _StrictStream(io.BytesIO(data))
        s.read(8 + 8 + 8 + 4)
        comp = str(s.read(s.read4()), "utf-8")
        s.read8()
        if comp != "":
            return
        inner_data = data[s.count:]
    except _PARSE_ERRORS:
        return
    inner: list[Schema | Channel | Message] = []
    try:
        for r in _inner_records(rf.path, pos, inner_data, partial=True):
            inner.append(r)
    except CorruptBagError:
        pass
    try:
        _take_inner(scan, inner, rf.path, pos)
    except CorruptBagError:
        return
    msgs = [r for r in inner if isinstance(r, Message)]
    scan.salvaged += len(msgs)
    if msgs:
        rb = RecordBuilder()
        for r in inner:
            r.write(rb)
        scan.chunks.append(_ChunkRef(min(m.log_time for m in msgs), max(m.log_time for m in msgs), pos,
                                     partial=rb.end()))
    scan.lost_records += 1  # the record that was being written when the file was cut


def _scan_file(path: Path, *, tolerant: bool, use_summary: bool = True) -> _FileScan:
    rf = _RecordFile(path)
    try:
        scan = _FileScan(path=path, size=rf.size)
        if rf.size < 8:
            if rf.read(0, rf.size) == MAGIC[:rf.size]:
                raise TruncatedBagError(f"{path}: truncated MCAP file ({rf.size} bytes, no Header)")
            raise CorruptBagError(f"{path}: not an MCAP file (bad magic at byte 0)")
        pos = _check_header(rf, scan)
        try:
            indexed = use_summary and _read_summary(rf, scan)
        except CorruptBagError as exc:
            if not tolerant:
                raise
            scan.warnings.append(f"summary ignored: {exc}")
            indexed = False
        if not indexed:
            scan.complete = False
            scan.schemas.clear()
            scan.channels.clear()
            scan.chunks.clear()
            scan.counts.clear()
            _scan(rf, scan, pos, tolerant=tolerant)
        return scan
    finally:
        rf.close()


def _validate_channels(scan: _FileScan) -> None:
    for c in scan.channels.values():
        where = f"{scan.path}: Channel record {c.id} (topic {c.topic!r})"
        if c.schema_id == 0:
            raise CorruptBagError(f"{where} has no schema (schema id 0); it cannot be decoded")
        s = scan.schemas.get(c.schema_id)
        if s is None:
            raise CorruptBagError(f"{where} refers to schema {c.schema_id}, which has no Schema record")
        if c.message_encoding != "cdr":
            raise CorruptBagError(f"{where} has message encoding {c.message_encoding!r}, not 'cdr'")
        if s.encoding != "ros2msg":
            raise CorruptBagError(f"{scan.path}: Schema record {s.id} ({s.name}) has encoding "
                                  f"{s.encoding!r}; only 'ros2msg' is supported")
        try:
            text = s.data.decode("utf-8")
        except UnicodeDecodeError:
            raise CorruptBagError(f"{scan.path}: Schema record {s.id} ({s.name}) is not UTF-8 text") from None
        try:
            name, text = decodable(s.name, text)  # a service event's .srv schema: the event's definition
            ok = name in _decoders(name, text)
        except Exception as exc:
            raise CorruptBagError(f"{scan.path}: Schema record {s.id} ({s.name}) does not parse as ros2msg: "
                                  f"{exc!r}") from None
        if not ok:
            raise CorruptBagError(f"{scan.path}: Schema record {s.id} ({s.name}) does not define {s.name}")
        qos = c.metadata.get("offered_qos_profiles", "")
        try:
            parse_qos_yaml(qos)
        except ExoError as exc:
            raise CorruptBagError(f"{where}: {exc}") from None


class BagMessage(NamedTuple):
    """One message: topic, type (``pkg/msg/Type``), QoS YAML, log time (ns), CDR bytes."""

    topic: str
    type: str
    qos_yaml: str
    log_time_ns: int
    data: bytes


class BagRecord(NamedTuple):
    """One message with everything MCAP stores about it (see :meth:`Bag.records`)."""

    topic: str
    type: str
    qos_yaml: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes
    file: Path


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag: name, type, message count, serialization, QoS YAML, RIHS01 hash."""

    name: str
    type: str
    message_count: int
    serialization_format: str
    qos_yaml: str
    type_hash: str


@dataclass(frozen=True)
class FileInfo:
    """One MCAP file: path, size (bytes), message count, first/last log time (ns), complete flag."""

    path: Path
    size_bytes: int
    message_count: int
    start_ns: int
    end_ns: int
    complete: bool
    library: str


@dataclass(frozen=True)
class BagInfo:
    """What ``ros2 bag info`` shows. Times are ns since the epoch; ``duration_ns = end - start``.

    For an empty bag ``start_ns = end_ns = 0``. ``truncated`` is true when a file had no summary
    (read with ``allow_truncated``); ``warnings`` lists problems that did not stop reading.
    """

    path: Path
    storage_identifier: str
    files: tuple[FileInfo, ...]
    size_bytes: int
    message_count: int
    start_ns: int
    end_ns: int
    topics: tuple[TopicInfo, ...]
    ros_distro: str
    metadata_version: int | None
    truncated: bool
    warnings: tuple[str, ...] = ()

    @property
    def duration_ns(self) -> int:
        """Last minus first log time (ns); 0 for an empty bag."""
        return self.end_ns - self.start_ns

    def format(self, services: Sequence[ServiceInfo] = ()) -> str:
        """A ``ros2 bag info``-style text block; service-event topics are shown as ``services``
        (:meth:`Bag.services`) and not among the topics, as rosbag2 Jazzy does."""

        def size(n: float) -> str:
            for unit in ("B", "KiB", "MiB", "GiB"):
                if n < 1024 or unit == "GiB":
                    return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
                n /= 1024
            return f"{n} B"  # pragma: no cover

        def stamp(ns: int) -> str:
            sec, frac = divmod(ns, 10**9)
            return time.strftime("%b %e %Y %H:%M:%S", time.localtime(sec)) + f".{frac:09d} ({sec}.{frac:09d})"

        lab = "{:<19}".format
        lines = [lab("Files:") + ("\n" + " " * 19).join(f.path.name for f in self.files),
                 lab("Bag size:") + size(self.size_bytes),
                 lab("Storage id:") + self.storage_identifier,
                 lab("ROS Distro:") + (self.ros_distro or "unknown")]
        if self.message_count:
            d, f = divmod(self.duration_ns, 10**9)
            lines += [lab("Duration:") + f"{d}.{f:09d}s", lab("Start:") + stamp(self.start_ns),
                      lab("End:") + stamp(self.end_ns)]
        else:
            lines += [lab("Duration:") + "0.000000000s"]
        lines.append(lab("Messages:") + str(self.message_count))
        topics = [f"Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | "
                  f"Serialization Format: {t.serialization_format}" for t in self.topics
                  if not is_service_event(t.name, t.type)]
        lines.append(lab("Topic information:") + ("\n" + " " * 19).join(topics))
        if services:
            lines.append(lab("Service:") + str(len(services)))
            rows = [f"Service: {v.name} | Type: {v.type} | Request Count: {v.request_count} | "
                    f"Response Count: {v.response_count} | Serialization Format: {v.serialization_format}"
                    for v in services]
            lines.append("Service information: " + ("\n" + " " * 21).join(rows))
        if self.truncated:
            lines.append(lab("Note:") + "truncated (writer killed?); run `exo bag recover` to repair")
        lines += [lab("Warning:") + w for w in self.warnings]
        return "\n".join(lines)


def _split_index(p: Path) -> tuple[int, str]:
    m = re.search(r"_(\d+)\.mcap$", p.name)
    return (int(m.group(1)) if m else -1, p.name)


def _read_metadata_yaml(path: Path) -> dict[str, Any]:
    where = f"{path}"
    try:
        doc = _yaml_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BagError(f"cannot read {where}: {exc.strerror or exc}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise CorruptBagError(f"{where} is not YAML{at}: {exc.problem or exc.context}") from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise CorruptBagError(f"{where} is not YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("rosbag2_bagfile_information"), dict):
        raise CorruptBagError(f"{where} has no rosbag2_bagfile_information mapping")
    info = doc["rosbag2_bagfile_information"]
    version = info.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or not 1 <= version <= 9:
        raise CorruptBagError(f"{where}: version {version!r} is not a rosbag2 metadata version (1-9)")
    sid = info.get("storage_identifier")
    if sid != "mcap":
        raise CorruptBagError(f"{where}: storage_identifier {sid!r} is not supported (only 'mcap')")
    paths = info.get("relative_file_paths")
    if not isinstance(paths, list) or not all(isinstance(p, str) and p for p in paths):
        raise CorruptBagError(f"{where}: relative_file_paths is not a list of file names")
    comp = info.get("compression_mode", "")
    if comp not in ("", None, "none", "NONE"):
        raise CorruptBagError(f"{where}: compression_mode {comp!r} is not supported")
    return info


def _bag_files(path: Path) -> tuple[Path, list[Path], dict[str, Any] | None]:
    """(bag dir or file, MCAP files in order, metadata.yaml content or None)."""
    if path.is_dir():
        meta_path = path / "metadata.yaml"
        if meta_path.exists():
            meta = _read_metadata_yaml(meta_path)
            files = []
            for rel in meta["relative_file_paths"]:
                p = path / Path(rel).name
                if not p.is_file():
                    raise CorruptBagError(f"{meta_path} lists {rel}, which does not exist in {path}")
                if p not in files:  # a file listed twice is read once (open_bag warns)
                    files.append(p)
            return path, files, meta
        files = sorted(path.glob("*.mcap"), key=_split_index)
        if not files:
            raise BagError(f"{path} is not a bag: no metadata.yaml and no .mcap file")
        return path, files, None
    if path.is_file():
        if path.name == "metadata.yaml":
            return _bag_files(path.parent)
        return path, [path], None
    raise BagError(f"bag {path} does not exist")


class Bag:
    """An opened bag (see :func:`open_bag`). Iterating yields :class:`BagMessage` in log-time order.

    Files are opened afresh by each iteration, so a Bag holds no open file between iterations.
    """

    def __init__(self, path: Path, scans: list[_FileScan], meta: dict[str, Any] | None,
                 allow_truncated: bool) -> None:
        self.path = path
        self._scans = scans
        self._meta = meta
        self.allow_truncated = allow_truncated
        self.truncated = any(not s.complete for s in scans)
        # Topic table: name -> (type, qos, hash, schema text); the same topic must keep its type.
        self._topic: dict[str, tuple[str, str, str, str]] = {}
        counts: dict[str, int] = {}
        for s in scans:
            for c in s.channels.values():
                schema = s.schemas[c.schema_id]
                entry = (schema.name, c.metadata.get("offered_qos_profiles", ""),
                         c.metadata.get("topic_type_hash", ""), schema.data.decode())
                old = self._topic.setdefault(c.topic, entry)
                if old[0] != entry[0]:
                    raise CorruptBagError(f"{s.path}: topic {c.topic} has type {entry[0]} here and {old[0]} "
                                          "in an earlier file")
                counts[c.topic] = counts.get(c.topic, 0) + s.counts.get(c.id, 0)
        self._counts = counts
        self.info = self._make_info()
        self.skipped: list[str] = []
        """Damaged chunks skipped while iterating with ``allow_truncated`` (one message each)."""

    @property
    def files(self) -> tuple[Path, ...]:
        """The MCAP files, in reading order."""
        return tuple(s.path for s in self._scans)

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Per-topic information, by topic name."""
        return {t.name: t for t in self.info.topics}

    def _make_info(self) -> BagInfo:
        files = tuple(FileInfo(path=s.path, size_bytes=s.size, message_count=s.message_count,
                               start_ns=s.start if s.message_count else 0,
                               end_ns=s.end if s.message_count else 0, complete=s.complete,
                               library=s.header.library if s.header else "") for s in self._scans)
        nonempty = [f for f in files if f.message_count]
        topics = tuple(TopicInfo(name=n, type=v[0], message_count=self._counts.get(n, 0),
                                 serialization_format="cdr", qos_yaml=v[1], type_hash=v[2])
                       for n, v in sorted(self._topic.items()))
        distro = ""
        version = None
        if self._meta is not None:
            distro = str(self._meta.get("ros_distro") or "")
            version = int(self._meta["version"])
        else:
            for s in self._scans:
                for m in s.metadata:
                    found = re.search(r"^ros_distro: *(\S*) *$", m.metadata.get("serialized_metadata", ""),
                                      re.MULTILINE)
                    if m.name == "rosbag2" and found:
                        distro = found.group(1).strip('"')
        warnings = [w for s in self._scans for w in s.warnings]
        for s in self._scans:
            if not s.complete:
                warnings.append(f"{s.path}: {s.problem}")
        if self._meta is not None and not self.truncated:
            claimed = self._meta.get("message_count")
            total = sum(f.message_count for f in files)
            if isinstance(claimed, int) and claimed != total:
                warnings.append(f"metadata.yaml says {claimed} messages, the files hold {total}")
        return BagInfo(
            path=self.path, storage_identifier="mcap", files=files,
            size_bytes=sum(f.size_bytes for f in files), message_count=sum(f.message_count for f in files),
            start_ns=min((f.start_ns for f in nonempty), default=0),
            end_ns=max((f.end_ns for f in nonempty), default=0), topics=topics, ros_distro=distro,
            metadata_version=version, truncated=self.truncated, warnings=tuple(warnings))

    def services(self) -> tuple[ServiceInfo, ...]:
        """The recorded services (their ``_service_event`` topics), with their distinct requests and
        responses counted from the events (this reads those topics' messages)."""
        events = {t.name: t for t in self.info.topics if is_service_event(t.name, t.type)}
        out = []
        for topic, t in sorted(events.items()):
            try:
                requests, responses = count_events(r.data for r in self.records([topic]))
            except ValueError as exc:
                raise CorruptBagError(f"{self.path}: {topic}: {exc}") from None
            name, kind = service_of(topic, t.type)
            out.append(ServiceInfo(name, kind, requests, responses, t.serialization_format))
        return tuple(out)

    def schema_text(self, topic: str) -> str:
        """The ``ros2msg`` schema text stored for ``topic``."""
        return self._topic[topic][3]

    def _file_records(self, scan: _FileScan, index: int, topics: set[str] | None, start: int | None,
                      end: int | None) -> Iterator[tuple[int, int, int, int, BagRecord]]:
        rf = _RecordFile(scan.path)
        try:
            chans = scan.channels
            meta = {cid: (c.topic, scan.schemas[c.schema_id].name, c.metadata.get("offered_qos_profiles", ""))
                    for cid, c in chans.items()}

            def rec(m: Message) -> BagRecord:
                t, ty, q = meta[m.channel_id]
                return BagRecord(t, ty, q, m.log_time, m.publish_time, m.sequence, bytes(m.data), scan.path)

            def wanted(m: Message) -> bool:
                if m.channel_id not in meta:
                    raise CorruptBagError(f"{scan.path}: Message record refers to channel {m.channel_id}, "
                                          "which has no Channel record")
                return ((topics is None or meta[m.channel_id][0] in topics)
                        and (start is None or m.log_time >= start) and (end is None or m.log_time < end))

            # Heap of (time, kind, offset, seq, payload): kind 0 = unopened chunk, 1 = message.
            heap: list[tuple[int, int, int, int, Any]] = []
            for ref in scan.chunks:
                if (end is None or ref.start < end) and (start is None or ref.end >= start):
                    heap.append((ref.start, 0, ref.offset, 0, ref))
            for lm in scan.loose:
                if wanted(lm.message):
                    heap.append((lm.message.log_time, 1, lm.offset, 0, lm.message))
            heapq.heapify(heap)
            while heap:
                t, kind, off, seq, payload = heapq.heappop(heap)
                if kind == 0:
                    try:
                        data = rf.chunk_at(payload)
                        cut = payload.partial is not None
                        inner = list(_inner_records(scan.path, off, data, partial=cut))
                    except CorruptBagError as exc:
                        if self.allow_truncated:
                            self.skipped.append(str(exc))  # damaged chunk: keep the intact rest
                            continue
                        raise
                    for i, r in enumerate(inner):
                        if isinstance(r, Message) and wanted(r):
                            heapq.heappush(heap, (r.log_time, 1, off, i, r))
                else:
                    yield (t, index, off, seq, rec(payload))
        finally:
            rf.close()

    def records(self, topics: Iterable[str] | None = None, *, start_ns: int | None = None,
                end_ns: int | None = None) -> Iterator[BagRecord]:
        """Every message as a :class:`BagRecord`, in log-time order across files.

        ``topics`` filters by name; ``start_ns <= log_time < end_ns`` filters by time (ns).
        Equal log times keep file order.
        """
        tset = set(topics) if topics is not None else None
        its = [self._file_records(s, i, tset, start_ns, end_ns) for i, s in enumerate(self._scans)]
        for item in heapq.merge(*its, key=lambda x: (x[0], x[1], x[2], x[3])):
            yield item[4]

    def messages(self, topics: Iterable[str] | None = None, *, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        """``(topic, type, qos_yaml, log_time_ns, data)`` tuples in log-time order (see :meth:`records`)."""
        for r in self.records(topics, start_ns=start_ns, end_ns=end_ns):
            yield BagMessage(r.topic, r.type, r.qos_yaml, r.log_time_ns, r.data)

    def __iter__(self) -> Iterator[BagMessage]:
        return self.messages()

    def decode(self, msg: BagMessage | BagRecord) -> Any:
        """Decode a message's CDR bytes with ``mcap_ros2`` from the bag's own schema text."""
        name, _, _, text = self._topic[msg.topic]
        return _decode(name, text, msg.data, where=f"{self.path}: {msg.topic} at {msg.log_time_ns} ns")

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        return None


def open_bag(path: str | os.PathLike[str], *, allow_truncated: bool = False) -> Bag:
    """Open a rosbag2 MCAP bag: a bag directory (its files in metadata.yaml's order) or a bare ``.mcap``.

    A directory without metadata.yaml is read from its ``*.mcap`` files in split-index order.
    A file without summary (writer killed) raises :class:`TruncatedBagError` telling to run
    ``exo bag recover BAG``; with ``allow_truncated=True`` every intact message is read instead
    (complete chunks, and the complete messages of a cut-off last chunk). Malformed or foreign
    input raises :class:`CorruptBagError` naming the file and the record.
    """
    p = Path(path)
    bag, files, meta = _bag_files(p)
    scans = []
    for f in files:
        try:
            scan = _scan_file(f, tolerant=allow_truncated)
        except TruncatedBagError as exc:
            if not allow_truncated:
                raise TruncatedBagError(f"{exc}: run `exo bag recover {bag}`") from None
            scan = _FileScan(path=f, size=f.stat().st_size, problem=f"nothing intact ({exc})")
        if not scan.complete and not allow_truncated:
            raise TruncatedBagError(
                f"{f}: truncated MCAP file ({scan.problem}; no summary: the writer was probably killed): "
                f"run `exo bag recover {bag}` to rebuild it, or play its intact part with --allow-truncated")
        _validate_channels(scan)
        scans.append(scan)
    if meta is not None and len(files) < len(meta["relative_file_paths"]):
        scans[0].warnings.append(f"{bag / 'metadata.yaml'} lists a file more than once: read once "
                                 f"(`exo bag recover --reindex {bag}` rewrites it)")
    return Bag(bag, scans, meta, allow_truncated)
