"""Salvage: every intact record of one MCAP file, whatever the damage around it.

:func:`salvage` walks the data section record by record and keeps what checks:

* a Chunk whose data decompresses to its stated size and whose CRC holds, with every inner record
  parsing. Its CRC decides, not the record's outer length field: a chunk whose length field is damaged
  but whose own fields and CRC agree is kept (``repaired``). A chunk without a CRC (0) is kept only when
  all its fields agree. A Chunk cut off by the end of the file (the writer was killed) gives the
  complete messages of its uncompressed part, as before;
* Schema, Channel and Message records outside chunks, and the records that carry no messages (indexes,
  statistics, metadata) when they fit.

At a record that does not check, the walk *resyncs*: it goes on at the next offset where a Chunk checks
(the chunk indexes of the summary when it is readable, every Chunk opcode byte, and every ``zstd``/``lz4``
compression name at its place in a Chunk, so a chunk whose opcode or length was hit is found too), or in
a file without chunks at the next two records in a row that check. Each skipped stretch is one
:class:`Damage`. Schemas and channels whose only copy was in a damaged chunk are taken from the summary
(its own Schema and Channel records); messages whose channel is known nowhere are dropped and said so.

Used by :func:`exo_core.bag.recover.recover` (what to rewrite) and by ``exo bag info --verify`` (what is
damaged)::

    s = salvage(Path("walk/walk_0.mcap"))
    s.intact        # True: every record and the summary check, the Statistics agree with the chunks
    s.damage        # [Damage(start, end, what), ...]
    s.scan          # the kept records, as exo_core.bag.reader reads them (chunks, schemas, channels)
"""

from __future__ import annotations

import mmap
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Footer, Header, Message, Metadata, Schema, Statistics

from exo_core.bag.errors import BagError, CorruptBagError
from exo_core.bag.format import _FOOTER_LEN, _MAX_UNCOMPRESSED, MAGIC
from exo_core.bag.reader import (
    _PARSE_ERRORS,
    _ChunkRef,
    _FileScan,
    _inner_records,
    _LooseMsg,
    _parse,
    _validate_channels,
    summary_record,
)

_CHUNK_FIXED = 8 + 8 + 8 + 4 + 4  # start, end, uncompressed size, CRC, compression-name length
_COMPRESSIONS = {b"": "", b"lz4": "lz4", b"zstd": "zstd"}
_PLAIN = {Opcode.MESSAGE_INDEX, Opcode.CHUNK_INDEX, Opcode.ATTACHMENT, Opcode.ATTACHMENT_INDEX,
          Opcode.STATISTICS, Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET}


@dataclass(frozen=True)
class Damage:
    """Bytes ``start``..``end`` of the file that were skipped (or, for a repair, read despite damage), and
    why, in one phrase."""

    start: int
    end: int
    what: str

    def __str__(self) -> str:
        return f"bytes {self.start}-{self.end}: {self.what}"


@dataclass
class Salvage:
    """What :func:`salvage` kept of one file (``scan``: complete False), what it skipped (``damage``),
    chunks read despite a damaged length field (``repaired``), messages dropped for want of a channel
    (``orphans``: channel id -> count), the summary's state (``summary``: "intact", "missing" or why it
    is not), and the message count its Statistics claim (``expected``; None without readable Statistics)."""

    scan: _FileScan
    damage: list[Damage] = field(default_factory=list)
    repaired: list[Damage] = field(default_factory=list)
    orphans: dict[int, int] = field(default_factory=dict)
    summary: str = "missing"
    expected: int | None = None
    disagreements: list[str] = field(default_factory=list)

    @property
    def intact(self) -> bool:
        """True when nothing is damaged: every record checks, the summary is intact and agrees with the
        chunks (counts, times)."""
        return (not self.damage and not self.repaired and not self.orphans and self.summary == "intact"
                and not self.disagreements)

    def problems(self) -> list[str]:
        """Every damage found, one line each (empty for an intact file)."""
        out = [str(d) for d in self.damage] + [f"{d} (repaired: read by its CRC)" for d in self.repaired]
        out += [f"{n} message(s) on channel {cid}, whose Channel record was only in damaged bytes: dropped"
                for cid, n in sorted(self.orphans.items())]
        if self.summary not in ("intact", "missing"):
            out.append(f"summary section: {self.summary}")
        elif self.summary == "missing" and self.scan.size:
            out.append("no summary (the writer was killed, or its end is damaged)")
        return out + self.disagreements


@dataclass
class _Kept:
    ref: _ChunkRef
    records: list[Schema | Channel | Message]


class _Walker:
    def __init__(self, path: Path, buf: bytes | mmap.mmap) -> None:
        self.path, self.buf, self.size = path, buf, len(buf)
        self.out = Salvage(_FileScan(path=path, size=self.size))
        self.hints: dict[int, ChunkIndex] = {}
        self.fallback_schemas: dict[int, Schema] = {}
        self.fallback_channels: dict[int, Channel] = {}
        self.stats: Statistics | None = None
        self.data_end = self.size
        self.kept: list[_Kept] = []
        self.loose: list[_LooseMsg] = []
        self.chunked = False
        self.in_summary = False  # walking past DataEnd (no usable footer): records are the summary's
        self.footer_ok = False  # the Footer was read: the data section ends where it says

    # -- helpers ----------------------------------------------------------------------------------
    def u64(self, at: int) -> int:
        return int(struct.unpack_from("<Q", self.buf, at)[0])

    def head(self, pos: int, end: int) -> tuple[int, int] | None:
        """(opcode, length) of the record at ``pos`` if its length fits before ``end``."""
        if pos + 9 > end:
            return None
        op, length = self.buf[pos], self.u64(pos + 1)
        return (op, length) if length <= end - pos - 9 else None

    # -- summary ----------------------------------------------------------------------------------
    def summary(self) -> None:
        """Read the footer and the summary's records one by one (a damaged record is skipped)."""
        o, size = self.out, self.size
        foot = size - 8 - _FOOTER_LEN
        if size < 8 + _FOOTER_LEN + 8 or self.buf[size - 8:size] != MAGIC or self.buf[foot] != Opcode.FOOTER:
            return
        try:
            footer = _parse(Footer, bytes(self.buf[foot + 9:size - 8]))
        except _PARSE_ERRORS:
            o.summary = "the Footer record is malformed"
            return
        if footer.summary_start == 0:
            self.data_end, self.footer_ok, o.summary = foot, True, "no summary section (the Footer says so)"
            return
        if not 16 <= footer.summary_start <= foot:
            o.summary = f"the Footer points to byte {footer.summary_start}, outside the file"
            return
        start = footer.summary_start
        self.data_end = start
        body = bytes(self.buf[start:foot])
        crc = zlib.crc32(body + bytes(self.buf[foot:foot + 25]))  # the Footer up to its CRC field
        crc_ok = not footer.summary_crc or crc == footer.summary_crc
        bad, pos, indexes = [], start, []
        while pos < foot:
            h = self.head(pos, foot)
            if h is None:
                bad.append(f"record at byte {pos} runs past the Footer")
                break
            op, length = h
            try:
                rec = summary_record(op, bytes(self.buf[pos + 9:pos + 9 + length]))
                if isinstance(rec, Schema):
                    self.fallback_schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    self.fallback_channels[rec.id] = rec
                elif isinstance(rec, Statistics):
                    self.stats = rec
                elif isinstance(rec, ChunkIndex):
                    indexes.append(rec)
            except _PARSE_ERRORS as exc:
                bad.append(f"record (opcode {op:#x}) at byte {pos} is malformed ({type(exc).__name__})")
            pos += 9 + length
        for ci in indexes:
            if 8 <= ci.chunk_start_offset < start:
                self.hints[ci.chunk_start_offset] = ci
        self.footer_ok = True
        if not crc_ok:
            o.summary = "CRC mismatch (damaged summary)" + (f"; {bad[0]}" if bad else "")
        elif bad:
            o.summary = bad[0]
        elif self.stats is None:
            o.summary = "no Statistics record"
        else:
            o.summary = "intact"
        if self.stats is not None and crc_ok:
            o.expected = self.stats.message_count

    # -- records ----------------------------------------------------------------------------------
    def chunk(self, pos: int, end: int, hinted: bool) -> tuple[int, _Kept | None, str]:
        """A Chunk record at ``pos`` read by its own fields and CRC: (next offset, kept, why not)."""
        buf, a = self.buf, pos + 9
        if a + _CHUNK_FIXED > end:
            return 0, None, "Chunk record cut short"
        start, stop, usize = struct.unpack_from("<QQQ", buf, a)
        crc, nlen = struct.unpack_from("<II", buf, a + 24)
        name = bytes(buf[a + _CHUNK_FIXED:a + _CHUNK_FIXED + nlen]) if nlen <= 4 else None
        if name not in _COMPRESSIONS:
            return 0, None, "Chunk record with an unknown compression name (damaged header)"
        comp = _COMPRESSIONS[name]
        r0 = a + _CHUNK_FIXED + nlen + 8  # first byte of the records
        if r0 > end:
            return 0, None, "Chunk record cut short"
        field_len, outer = self.u64(r0 - 8), self.u64(pos + 1) - (r0 - a)
        candidates = [field_len, outer] + ([usize] if comp == "" else [])
        if hinted and pos in self.hints:
            candidates.append(self.hints[pos].compressed_size)
        why = "Chunk record's data does not check"
        for n in dict.fromkeys(candidates):
            if not 0 <= n <= min(end - r0, _MAX_UNCOMPRESSED):
                continue
            if crc == 0 and not n == field_len == outer:
                continue  # nothing to check a repair against
            data = self.decompress(bytes(buf[r0:r0 + n]), comp, usize)
            if data is None or (crc and zlib.crc32(data) != crc):
                why = "Chunk record's CRC does not match its data (damaged chunk)"
                continue
            try:
                inner = list(_inner_records(self.path, pos, data))
            except CorruptBagError:
                why = "Chunk record's inner records do not parse"
                continue
            msgs = [r for r in inner if isinstance(r, Message)]
            ref = _ChunkRef(min((m.log_time for m in msgs), default=start),
                            max((m.log_time for m in msgs), default=stop), pos)
            if n != outer or n != field_len or self.buf[pos] != Opcode.CHUNK:
                ref.partial = data
                what = f"Chunk record's opcode or a length field is damaged ({n} bytes of records)"
                self.out.repaired.append(Damage(pos, pos + 9, what))
            return r0 + n, _Kept(ref, inner), ""
        if field_len > end - r0 and end == self.size and self.out.summary == "missing":
            if comp == "":
                return 0, None, "cut"  # the writer was killed inside this chunk: its complete messages
            return 0, None, "Chunk record cut off by the end of the file"
        return 0, None, why

    @staticmethod
    def decompress(data: bytes, comp: str, usize: int) -> bytes | None:
        if usize > _MAX_UNCOMPRESSED:
            return None
        try:
            if comp == "zstd":
                import zstandard

                data = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
            elif comp == "lz4":
                import lz4.frame

                data = lz4.frame.decompress(data)
        except Exception:  # any codec error: the data does not check
            return None
        return data if len(data) == usize else None

    def record(self, pos: int, end: int, strict: bool = False) -> tuple[int, str]:
        """Take the record at ``pos``: (next offset, "") or (0, why it does not check). ``strict``: as a
        resync target in a file without chunks (a record that carries messages or definitions)."""
        if pos + 9 > end:
            return 0, f"record cut short (the data ends at byte {end})"
        op = self.buf[pos]
        if op == Opcode.CHUNK or pos in self.hints:
            nxt, kept, why = self.chunk(pos, end, hinted=True)
            if kept is not None:
                self.chunked = True
                self.kept.append(kept)
                return nxt, ""
            if why == "cut":
                self.salvage_cut(pos)
                return 0, "cut"
            if op == Opcode.CHUNK:
                return 0, why
        h = self.head(pos, end)
        if h is None:
            return 0, f"record (opcode {op:#x}) claims more bytes than the file has left"
        op, length = h
        body = bytes(self.buf[pos + 9:pos + 9 + length])
        try:
            if op == Opcode.SCHEMA:
                s = _parse(Schema, body)
                (self.fallback_schemas if self.in_summary else self.out.scan.schemas)[s.id] = s
            elif op == Opcode.CHANNEL:
                c = _parse(Channel, body)
                (self.fallback_channels if self.in_summary else self.out.scan.channels)[c.id] = c
            elif op == Opcode.MESSAGE:
                m = _parse(Message, body, length)
                if self.in_summary or (strict and m.channel_id not in self.out.scan.channels):
                    return 0, "a Message record in the summary section"
                self.loose.append(_LooseMsg(pos, m))
            elif op == Opcode.METADATA:
                if not strict:
                    self.out.scan.metadata.append(_parse(Metadata, body))
            elif op == Opcode.DATA_END:
                if length != 4:
                    return 0, "DataEnd record of the wrong length"
                self.in_summary = True
            elif op == Opcode.HEADER:
                return 0, "a second Header record"
            elif op not in _PLAIN or strict:
                return 0, f"invalid record opcode {op:#x}"
        except _PARSE_ERRORS as exc:
            return 0, f"record (opcode {op:#x}) is malformed ({type(exc).__name__})"
        return pos + 9 + length, ""

    def salvage_cut(self, pos: int) -> None:
        """The complete inner records of an uncompressed Chunk cut off by the end of the file."""
        a = pos + 9 + _CHUNK_FIXED
        r0 = a + 8  # an uncompressed chunk: no compression name
        inner: list[Schema | Channel | Message] = []
        try:
            inner = list(_inner_records(self.path, pos, bytes(self.buf[r0:self.size]), partial=True))
        except CorruptBagError:
            pass
        msgs = [r for r in inner if isinstance(r, Message)]
        if inner:
            rb = RecordBuilder()
            for r in inner:
                r.write(rb)
            times = [m.log_time for m in msgs] or [0]
            ref = _ChunkRef(min(times), max(times), pos, partial=rb.end())
            self.kept.append(_Kept(ref, inner))
        self.out.scan.salvaged += len(msgs)
        self.out.scan.lost_records += 1

    def resync(self, start: int) -> int:
        """The next offset from ``start`` where a record checks (``data_end`` if none)."""
        end, buf = self.data_end, self.buf
        found = [h for h in self.hints if start <= h < end]
        for needle, back in ((b"\x04\x00\x00\x00zstd", 37), (b"\x03\x00\x00\x00lz4", 37)):
            i = buf.find(needle, start + back, end)
            while i >= 0:
                found.append(i - back)
                i = buf.find(needle, i + 1, end)
        i = buf.find(b"\x06", start, end)
        while i >= 0:
            if i + 9 <= end and self.u64(i + 1) <= end - i - 9:
                found.append(i)
            i = buf.find(b"\x06", i + 1, end)
        for cand in sorted(set(found)):
            nxt, kept, _ = self.chunk(cand, end, hinted=True)
            if kept is not None:
                return cand
        if not self.chunked and not self.hints:  # records outside chunks: two in a row must check
            for cand in range(start, end - 9):
                if buf[cand] not in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                    continue
                saved = (len(self.loose), dict(self.out.scan.schemas), dict(self.out.scan.channels))
                nxt, why = self.record(cand, end, strict=True)
                if not why and (nxt == end or not self.record(nxt, end, strict=True)[1]):
                    del self.loose[saved[0]:]
                    self.out.scan.schemas, self.out.scan.channels = saved[1], saved[2]
                    return cand
                del self.loose[saved[0]:]
                self.out.scan.schemas, self.out.scan.channels = saved[1], saved[2]
        return end

    # -- the walk ---------------------------------------------------------------------------------
    def walk(self) -> None:
        o, buf = self.out, self.buf
        pos = 8
        if buf[:8] != MAGIC:
            o.damage.append(Damage(0, 8, "the MCAP magic is damaged"))
        if buf[8:9] == bytes([Opcode.HEADER]) and (h := self.head(8, self.data_end)) is not None:
            try:
                o.scan.header = _parse(Header, bytes(buf[17:17 + h[1]]))
                pos = 17 + h[1]
            except _PARSE_ERRORS:
                pass
        if o.scan.header is None:
            nxt = self.resync(8)
            o.damage.append(Damage(8, nxt, "the Header record is damaged"))
            pos = nxt
        while pos < self.data_end:
            nxt, why = self.record(pos, self.data_end)
            if why == "cut":
                o.scan.problem = f"the writer was killed inside the Chunk record at byte {pos}"
                n = sum(isinstance(r, Message) for r in self.kept[-1].records) if self.kept and \
                    self.kept[-1].ref.offset == pos else 0
                o.damage.append(Damage(pos, self.size, f"Chunk record cut off by the end of the file: its "
                                                       f"{n} complete message(s) kept"))
                break
            if why:
                if pos + 9 > self.data_end and o.summary == "missing":
                    o.scan.lost_records += 1
                nxt = self.resync(pos + 1)
                o.damage.append(Damage(pos, nxt, why))
            pos = nxt
            if self.in_summary and self.footer_ok:
                break  # the summary was read from the footer
        if o.summary == "missing" and not o.scan.problem:
            o.scan.problem = "no summary (the writer was killed, or the file's end is damaged)"

    def finish(self) -> Salvage:
        """Resolve each kept message's channel and schema (its own records first, then the summary's)."""
        o, scan = self.out, self.out.scan
        for kept in self.kept:  # the file's own definitions first (checked by their chunk's CRC)
            for r in kept.records:
                if isinstance(r, Channel):
                    scan.channels.setdefault(r.id, r)
                elif isinstance(r, Schema):
                    scan.schemas.setdefault(r.id, r)
        for sid, s in self.fallback_schemas.items():  # then the summary's, each one that is usable
            scan.schemas.setdefault(sid, s)
        for cid, c in self.fallback_channels.items():
            if cid not in scan.channels and c.schema_id in scan.schemas:
                trial = _FileScan(path=self.path, size=0, schemas={c.schema_id: scan.schemas[c.schema_id]},
                                  channels={cid: c})
                try:
                    _validate_channels(trial)
                except CorruptBagError:
                    continue
                scan.channels[cid] = c
        usable = {cid for cid, c in scan.channels.items() if c.schema_id in scan.schemas}
        for cid in set(scan.channels) - usable:
            del scan.channels[cid]
        used = {c.schema_id for c in scan.channels.values()}
        for sid in set(scan.schemas) - used:
            del scan.schemas[sid]
        _validate_channels(scan)  # a foreign file (not ros2msg/cdr) is refused as before
        for kept in self.kept:
            msgs = [r for r in kept.records if isinstance(r, Message)]
            lost = [m for m in msgs if m.channel_id not in usable]
            for m in lost:
                o.orphans[m.channel_id] = o.orphans.get(m.channel_id, 0) + 1
            good = [m for m in msgs if m.channel_id in usable]
            if lost:
                rb = RecordBuilder()
                for m in good:
                    m.write(rb)
                kept.ref.partial = rb.end()
            if good:
                for m in good:
                    scan.count(m.channel_id, m.log_time)
                kept.ref.start, kept.ref.end = min(m.log_time for m in good), max(m.log_time for m in good)
                scan.chunks.append(kept.ref)
        for lm in self.loose:
            if lm.message.channel_id in usable:
                scan.loose.append(lm)
                scan.count(lm.message.channel_id, lm.message.log_time)
            else:
                o.orphans[lm.message.channel_id] = o.orphans.get(lm.message.channel_id, 0) + 1
        scan.damaged_chunks = sum(1 for d in o.damage if "Chunk" in d.what)
        if o.summary == "intact" and self.stats is not None and not o.damage and not o.repaired:
            self.compare(self.stats)  # (after damage the counts differ for that reason alone)
        return o

    def compare(self, st: Statistics) -> None:
        """The Statistics against the chunks read: counts per channel, first and last log time."""
        scan, say = self.out.scan, self.out.disagreements.append
        claimed = {int(k): int(v) for k, v in st.channel_message_counts.items() if v}
        if claimed != scan.counts:
            say(f"the Statistics record says {st.message_count} messages, the chunks hold "
                f"{scan.message_count}")
        if scan.message_count and (st.message_start_time, st.message_end_time) != (scan.start, scan.end):
            say(f"the Statistics record says the messages span {st.message_start_time}-"
                f"{st.message_end_time} ns, the chunks {scan.start}-{scan.end} ns")


def salvage(path: Path) -> Salvage:
    """Every intact record of the MCAP file ``path`` (see the module docstring). Raises
    :class:`CorruptBagError` for a file that is not MCAP at all (no magic, Header or Footer)."""
    try:
        with open(path, "rb") as f:
            size = f.seek(0, 2)
            if size == 0:
                out = Salvage(_FileScan(path=path, size=0), summary="missing")
                out.scan.problem = "the file is empty (0 bytes)"
                out.damage.append(Damage(0, 0, "the file is empty (0 bytes): nothing to salvage"))
                return out
            buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except OSError as exc:
        raise BagError(f"cannot open {path}: {exc.strerror or exc}") from None
    try:
        w = _Walker(path, buf)
        if buf[:8] != MAGIC and buf[8:9] != bytes([Opcode.HEADER]) and buf[-8:] != MAGIC:
            raise CorruptBagError(f"{path}: not an MCAP file (bad magic at byte 0)")
        w.summary()
        w.walk()
        return w.finish()
    finally:
        buf.close()
