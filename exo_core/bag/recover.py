"""Recovery: a bag whose writer was killed (or that was damaged) rewritten into complete, indexed files.

:func:`recover` salvages each file (:mod:`exo_core.bag.salvage`: every chunk whose CRC holds, whatever
happened around it) and rewrites the files that are not intact; an intact file is left byte for byte,
and so is ``metadata.yaml`` unless a file was rewritten, it is missing, unreadable or disagrees with the
files, or ``reindex`` asks for it (like ``ros2 bag reindex``). A rewritten ``metadata.yaml`` keeps what
the files cannot give (QoS profiles, ``custom_data``, ``ros_distro``, a recording start before the first
message) and the old one is kept as ``metadata.yaml.orig``::

    report = recover("walk")                  # a bag directory or a bare .mcap
    report.changed, report.messages_kept      # False for an intact bag: nothing was touched
    report.files[0].damage                    # what was dropped and why, one line each
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import (
    Channel,
    Schema,
)

from exo_core.bag.errors import BagError, CorruptBagError
from exo_core.bag.format import _MAX_TIME, ROS_DISTRO
from exo_core.bag.msgdefs import MessageDefinition
from exo_core.bag.qos import parse_qos_yaml
from exo_core.bag.reader import (
    Bag,
    _FileScan,
    _read_metadata_yaml,
    _split_index,
)
from exo_core.bag.salvage import Salvage, salvage
from exo_core.bag.writer import _FileStats, _McapFile, _metadata_dict, _TopicState, _write_text_atomic
from exo_core.bag.yamlout import _yaml_dump

# ---------------------------------------------------------------------------------------- recover


@dataclass(frozen=True)
class FileRecoverReport:
    """What :func:`recover` did to one file.

    ``messages_kept`` is what the recovered file holds, ``messages_salvaged`` those of them taken
    from a cut-off last chunk, ``messages_lost`` the messages known to be lost (a cut-off record,
    damaged chunks are counted in ``chunks_dropped`` since their message count is unknown),
    ``bytes_discarded`` the damaged bytes skipped. ``backup`` is where the original was kept (or None);
    ``damage`` says what was dropped or repaired and why, one line each; ``messages_expected`` is what the
    file's own Statistics claimed (None when they were not readable).
    """

    path: Path
    was_complete: bool
    messages_kept: int
    messages_salvaged: int
    messages_lost: int
    chunks_dropped: int
    bytes_discarded: int
    backup: Path | None
    damage: tuple[str, ...] = ()
    messages_expected: int | None = None


@dataclass(frozen=True)
class RecoverReport:
    """Result of :func:`recover`: per-file reports and totals (counts are messages).

    ``messages_lost`` is a lower bound: messages the writer still held in memory when it was
    killed leave no trace. When an older metadata.yaml existed, ``messages_expected`` is its count.
    """

    path: Path
    files: tuple[FileRecoverReport, ...]
    metadata_written: bool
    messages_expected: int | None
    metadata_backup: Path | None = None
    notes: tuple[str, ...] = field(default=())

    @property
    def messages_kept(self) -> int:
        """Messages in the recovered bag."""
        return sum(f.messages_kept for f in self.files)

    @property
    def messages_lost(self) -> int:
        """Messages known to be lost (at least; see the class doc)."""
        known = sum(f.messages_lost for f in self.files)
        if self.messages_expected is not None:
            return max(known, self.messages_expected - self.messages_kept)
        return known

    @property
    def changed(self) -> bool:
        """True if any file or metadata.yaml was rewritten."""
        return any(not f.was_complete for f in self.files) or self.metadata_written


def _rewrite(scan: _FileScan, out: Path, library: str,
             custom: Mapping[str, str] | None) -> tuple[int, int]:
    """Write the intact messages of ``scan`` into a new complete MCAP file ``out``.

    Returns (messages written, damaged chunks skipped)."""
    bag = Bag(scan.path, [scan], None, allow_truncated=True)
    f = _McapFile(out, chunk_size=64 * 1024, fsync=True, library=library)
    try:
        schema_map: dict[int, int] = {}
        chan_map: dict[int, int] = {}
        for cid in sorted(scan.channels):
            c = scan.channels[cid]
            if c.schema_id not in schema_map:
                s = scan.schemas[c.schema_id]
                schema_map[c.schema_id] = len(schema_map) + 1
                f.add_schema(Schema(id=schema_map[c.schema_id], name=s.name, encoding=s.encoding,
                                    data=s.data))
            chan_map[cid] = len(chan_map) + 1
            f.add_channel(Channel(id=chan_map[cid], topic=c.topic, message_encoding=c.message_encoding,
                                  schema_id=schema_map[c.schema_id], metadata=dict(c.metadata)))
        by_topic = {c.topic: chan_map[cid] for cid, c in scan.channels.items()}
        n = 0
        for r in bag.records():
            f.add_message(by_topic[r.topic], r.log_time_ns, r.publish_time_ns, r.data, r.sequence)
            n += 1
        topics = []
        for cid in sorted(scan.channels):
            c = scan.channels[cid]
            s = scan.schemas[c.schema_id]
            qtext = c.metadata.get("offered_qos_profiles", "")
            d = MessageDefinition(s.name, s.encoding, s.data.decode(), c.metadata.get("topic_type_hash", ""),
                                  (), ())
            topics.append(_TopicState(c.topic, s.name, qtext, parse_qos_yaml(qtext), d.type_hash, d,
                                      count=f._channel_counts.get(chan_map[cid], 0)))
        meta = _metadata_dict([f.stats], topics, custom, ROS_DISTRO)
        f.add_metadata("rosbag2", {"serialized_metadata": _yaml_dump(meta)})
        f.close()
    except BaseException:
        f.abandon()
        out.unlink(missing_ok=True)
        raise
    return n, len(bag.skipped)


def _bag_files(p: Path) -> tuple[list[Path], dict[str, Any] | None, list[str]]:
    """A bag directory's files (metadata.yaml's order, each once; else split-index order), its readable
    metadata.yaml (or None) and what was wrong with it."""
    meta_path, notes = p / "metadata.yaml", []
    meta = None
    files: list[Path] = []
    if meta_path.exists():
        try:
            meta = _read_metadata_yaml(meta_path)
        except CorruptBagError as exc:
            notes.append(f"metadata.yaml is unreadable ({exc}): rebuilt from the files")
        else:
            for rel in meta["relative_file_paths"]:
                f = p / Path(rel).name
                if f in files:
                    notes.append(f"metadata.yaml lists {rel} more than once: kept once")
                elif not f.is_file():
                    notes.append(f"metadata.yaml lists {rel}, which does not exist: left out")
                else:
                    files.append(f)
    else:
        notes.append("no metadata.yaml: written from the files")
    if not files:
        files = sorted(p.glob("*.mcap"), key=_split_index)
    if not files:
        raise BagError(f"{p} is not a bag: no .mcap file to recover")
    return files, meta, notes


def _file_report(f: Path, s: Salvage, kept: int, backup: Path | None) -> FileRecoverReport:
    scan = s.scan
    lost = scan.lost_records + sum(s.orphans.values())
    if s.expected is not None:
        lost = max(lost, s.expected - kept)
    dropped = sum(1 for d in s.damage if "Chunk" in d.what and "kept" not in d.what)
    skipped = sum(d.end - d.start for d in s.damage)
    return FileRecoverReport(f, False, kept, scan.salvaged, lost, dropped, skipped, backup,
                             tuple(s.problems()), s.expected)


def _carry(new: dict[str, Any], old: dict[str, Any] | None) -> dict[str, Any]:
    """``new`` (from the files) with what only the old metadata.yaml knows put back: QoS profiles and type
    hashes the channels lack, the topics' order, custom_data, ros_distro, and start/duration when they
    hold the messages."""
    if old is None:
        return new
    by_name = {}
    for t in old.get("topics_with_message_count") or []:
        if isinstance(t, dict) and isinstance(t.get("topic_metadata"), dict):
            by_name[t["topic_metadata"].get("name")] = t["topic_metadata"]
    for t in new["topics_with_message_count"]:
        meta, was = t["topic_metadata"], by_name.get(t["topic_metadata"]["name"])
        if was is None:
            continue
        for key in ("offered_qos_profiles", "type_description_hash"):
            if not meta.get(key) and was.get(key):
                meta[key] = was[key]
    order = list(by_name)
    new["topics_with_message_count"].sort(
        key=lambda t: order.index(t["topic_metadata"]["name"]) if t["topic_metadata"]["name"] in order
        else len(order))
    new["custom_data"] = old.get("custom_data") or new["custom_data"]
    new["ros_distro"] = str(old.get("ros_distro") or "")  # not known from the files
    try:
        start = int(old["starting_time"]["nanoseconds_since_epoch"])
        end = start + int(old["duration"]["nanoseconds"])
    except (KeyError, TypeError, ValueError):
        return new
    first = new["starting_time"]["nanoseconds_since_epoch"]
    last = first + new["duration"]["nanoseconds"]
    if new["message_count"] == 0 or start <= first <= last <= end:  # the recording's own span holds them
        new["starting_time"] = {"nanoseconds_since_epoch": start}
        new["duration"] = {"nanoseconds": end - start}
    return new


def _metadata_of(scans: list[_FileScan]) -> dict[str, Any]:
    topics: dict[str, _TopicState] = {}
    stats = []
    for s in scans:
        stats.append(_FileStats(s.path.name, s.message_count, s.start if s.message_count else _MAX_TIME,
                                s.end))
        for cid, c in s.channels.items():
            sc = s.schemas[c.schema_id]
            q = c.metadata.get("offered_qos_profiles", "")
            if c.topic not in topics:
                d = MessageDefinition(sc.name, sc.encoding, sc.data.decode(),
                                      c.metadata.get("topic_type_hash", ""), (), ())
                topics[c.topic] = _TopicState(c.topic, sc.name, q, parse_qos_yaml(q), d.type_hash, d)
            topics[c.topic].count += s.counts.get(cid, 0)
    return _metadata_dict(stats, list(topics.values()), None, ROS_DISTRO)


def _agrees(meta: dict[str, Any], files: list[Path], scans: list[_FileScan]) -> bool:
    """True when metadata.yaml names exactly these files, in order, and their message counts."""
    names = [Path(r).name for r in meta["relative_file_paths"]]
    count = meta.get("message_count")
    return names == [f.name for f in files] and count == sum(s.message_count for s in scans)


def recover(path: str | os.PathLike[str], *, keep_original: bool = True,
            reindex: bool = False) -> RecoverReport:
    """Rewrite the damaged files of a bag into complete, indexed MCAP files (see the module docstring).

    ``path`` is a bag directory or a bare ``.mcap``. Each file that is not intact is rewritten with every
    message salvaged (the original kept as ``<file>.orig`` when ``keep_original``); intact files are left as
    they are. ``reindex``: rebuild ``metadata.yaml`` from the files even when nothing else changed. Raises
    :class:`CorruptBagError` for input that is not an MCAP bag at all.
    """
    p = Path(path)
    notes: list[str] = []
    meta: dict[str, Any] | None = None
    if p.is_dir():
        files, meta, notes = _bag_files(p)
        c = meta.get("message_count") if meta else None
        expected = c if isinstance(c, int) and not isinstance(c, bool) else None
    elif p.is_file():
        files, expected = [p], None
    else:
        raise BagError(f"bag {p} does not exist")

    reports = []
    scans = []
    for f in files:
        s = salvage(f)
        if s.intact:
            s.scan.complete = True
            reports.append(FileRecoverReport(f, True, s.scan.message_count, 0, 0, 0, 0, None))
            scans.append(s.scan)
            continue
        tmp = f.with_name(f.name + ".recover.tmp")
        tmp.unlink(missing_ok=True)
        library = f"exo_core.bag recover ({s.scan.header.library if s.scan.header else ''})"
        kept, _ = _rewrite(s.scan, tmp, library, None)
        backup = None
        if keep_original:
            backup = f.with_name(f.name + ".orig")
            os.replace(f, backup)
        os.replace(tmp, f)
        reports.append(_file_report(f, s, kept, backup))
        done = salvage(f)
        done.scan.complete = True
        scans.append(done.scan)

    written, meta_backup = False, None
    if p.is_dir():
        rewritten = any(not r.was_complete for r in reports)
        if reindex or rewritten or notes or meta is None or not _agrees(meta, files, scans):
            meta_path = p / "metadata.yaml"
            if meta_path.exists() and keep_original:
                meta_backup = meta_path.with_name("metadata.yaml.orig")
                os.replace(meta_path, meta_backup)
            doc = _carry(_metadata_of(scans), meta)
            _write_text_atomic(meta_path, _yaml_dump({"rosbag2_bagfile_information": doc}), True)
            written = True
    return RecoverReport(p, tuple(reports), written, expected, meta_backup, tuple(notes))


def verify(path: str | os.PathLike[str]) -> list[str]:
    """Every damage in a bag (a directory or a bare ``.mcap``), one line each naming the file: every
    record and chunk CRC read (:func:`~exo_core.bag.salvage.salvage`), the summary checked against the
    chunks, ``metadata.yaml`` against the files. Empty for an intact bag."""
    p = Path(path)
    if p.is_dir():
        files, meta, notes = _bag_files(p)
    elif p.is_file():
        files, meta, notes = [p], None, []
    else:
        raise BagError(f"bag {p} does not exist")
    out = [f"{p / 'metadata.yaml'}: {n}" for n in notes if not n.startswith("no metadata.yaml")]
    scans = []
    for f in files:
        s = salvage(f)
        out += [f"{f}: {line}" for line in s.problems()]
        scans.append(s.scan)
    if meta is not None and not notes and len(out) == 0 and not _agrees(meta, files, scans):  # (else: why)
        out.append(f"{p / 'metadata.yaml'}: says {meta.get('message_count')} messages in "
                   f"{', '.join(Path(r).name for r in meta['relative_file_paths'])}; the files hold "
                   f"{sum(s.message_count for s in scans)}")
    return out
