"""Recovery over a generated corpus of damaged files (exo_core.bag.salvage, exo_core.bag.recover).

Source files are written by the mcap library itself (uncompressed, zstd and lz4 chunks, Schema and Channel
records in the first chunk and repeated in the summary, as its Writer lays them out). Each copy gets one
damage: a truncation, byte flips, an 8-byte overwrite, a damaged chunk length field, a flip in the first
chunk, a flip in the summary. For every copy:

* recover keeps at least every message of every chunk the damage did not touch (its CRC verifies);
* it never invents one: each message it keeps is one of the source's, as often at most;
* when it keeps fewer than the source held, it says what it dropped and why;
* the recovered file reads strictly, and ``exo bag info --verify`` finds it intact.
"""

from __future__ import annotations

import random
import shutil
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from exo_core.bag.cdr import serialize
from exo_core.bag.reader import open_bag
from exo_core.bag.recover import recover, verify
from exo_core.bag.salvage import salvage

T0 = 1_700_000_000_000_000_000
N = 200
Key = tuple[str, int, bytes]


def write_source(path: Path, compression: CompressionType) -> Path:
    with open(path, "wb") as f:
        w = McapWriter(f, compression=compression, chunk_size=600)
        w.start(profile="ros2", library="test corpus")
        s = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        x = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n")
        a = w.register_channel("/s", "cdr", s, {"offered_qos_profiles": ""})
        b = w.register_channel("/x", "cdr", x, {"offered_qos_profiles": ""})
        for i in range(N):
            t = T0 + i * 1000
            if i % 2:
                w.add_message(a, t, serialize("std_msgs/msg/String", {"data": f"message {i:04d} " * 3}), t, i)
            else:
                w.add_message(b, t, serialize("std_msgs/msg/Float64", {"data": float(i)}), t, i)
        w.finish()
    return path


def chunks_of(path: Path) -> list[tuple[int, int, Counter[Key]]]:
    """(start, end) byte range and messages of each chunk of an intact file (the mcap library's reading)."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {cid: c.topic for cid, c in summary.channels.items()}
        every = [(topics[c.id], m.log_time, bytes(m.data)) for _, c, m in reader.iter_messages()]
    out = []
    for ci in summary.chunk_indexes:  # log times are unique here: a chunk's messages are its time span's
        msgs = Counter(k for k in every if ci.message_start_time <= k[1] <= ci.message_end_time)
        out.append((ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length, msgs))
    return out


def damages(data: bytes, chunks: list[tuple[int, int, Counter[Key]]], rnd: random.Random
            ) -> Iterator[tuple[str, bytes, tuple[int, int]]]:
    """(kind, damaged copy, damaged byte range) cases; the range is what a chunk must avoid to count as
    untouched."""
    size = len(data)
    first = chunks[0]
    summary_start = int.from_bytes(data[size - 8 - 20:size - 8 - 12], "little")  # the Footer's field
    for cut in sorted(rnd.sample(range(9, size), 25)):
        yield "truncation", data[:cut], (cut, size)
    for _ in range(30):
        i = rnd.randrange(size)
        b = bytearray(data)
        b[i] ^= 1 << rnd.randrange(8)
        yield "flip", bytes(b), (i, i + 1)
    for _ in range(15):
        i = rnd.randrange(size - 8)
        b = bytearray(data)
        b[i:i + 8] = rnd.randbytes(8)
        yield "overwrite", bytes(b), (i, i + 8)
    for start, _, _ in chunks[::3]:
        for delta in (-1, 1, 1000):
            b = bytearray(data)
            length = int.from_bytes(b[start + 1:start + 9], "little") + delta
            b[start + 1:start + 9] = length.to_bytes(8, "little")
            yield f"chunk length {delta:+d}", bytes(b), (start + 1, start + 9)
    for _ in range(5):
        i = rnd.randrange(first[0] + 50, first[1])
        b = bytearray(data)
        b[i] ^= 0xFF
        yield "first chunk", bytes(b), (i, i + 1)
    for _ in range(10):
        i = rnd.randrange(summary_start, size - 8)
        b = bytearray(data)
        b[i] ^= 1 << rnd.randrange(8)
        yield "summary", bytes(b), (i, i + 1)


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.ZSTD, CompressionType.LZ4],
                         ids=lambda c: c.name.lower())
def test_recover_keeps_every_intact_chunk_and_invents_nothing(tmp_path: Path,
                                                              compression: CompressionType) -> None:
    src = write_source(tmp_path / "src.mcap", compression)
    data = src.read_bytes()
    chunks = chunks_of(src)
    everything: Counter[Key] = sum((c for _, _, c in chunks), Counter())
    assert sum(everything.values()) == N and len(chunks) > 10
    assert salvage(src).intact and verify(src) == []
    rnd = random.Random(16 + compression.value if isinstance(compression.value, int) else 16)
    kinds: Counter[str] = Counter()
    short = 0
    for n, (kind, damaged, (lo, hi)) in enumerate(damages(data, chunks, rnd)):
        case = tmp_path / f"case{n}.mcap"
        case.write_bytes(damaged)
        untouched: Counter[Key] = sum((c for a, b, c in chunks if b <= lo or a >= hi), Counter())
        report = recover(case, keep_original=False)
        got = Counter((m.topic, m.log_time_ns, m.data) for m in open_bag(case))  # strict: complete now
        invented = got - everything
        assert not invented, (kind, lo, sorted(invented)[:3])
        missing = untouched - got
        assert not missing, (kind, lo, hi, len(missing), report.files[0].damage)
        kept = sum(got.values())
        assert kept == report.messages_kept
        if kept < N:
            short += 1
            assert report.files[0].damage, (kind, lo)  # what was dropped, and why
        if damaged != data:
            assert verify(case) == [], (kind, lo)  # the rewritten file is intact
        kinds[kind] += 1
        case.unlink()
    print(f"\n{compression.name}: {sum(kinds.values())} damaged copies ({dict(kinds)}); messages lost in "
          f"{short}")


def test_a_damaged_first_chunk_takes_its_definitions_from_the_summary(tmp_path: Path) -> None:
    """The first chunk holds the only Schema and Channel records of the data section; with it damaged the
    other chunks' messages are kept with the summary's definitions (issue 16: 0 of 200 were kept)."""
    src = write_source(tmp_path / "src.mcap", CompressionType.ZSTD)
    chunks = chunks_of(src)
    b = bytearray(src.read_bytes())
    b[(chunks[0][0] + chunks[0][1]) // 2] ^= 0x01
    case = tmp_path / "case.mcap"
    case.write_bytes(bytes(b))
    s = salvage(case)
    assert s.summary == "intact" and not s.intact
    assert [d.start for d in s.damage] == [chunks[0][0]] and "CRC" in s.damage[0].what
    report = recover(case)
    assert report.messages_kept == N - sum(chunks[0][2].values()) and report.messages_lost == sum(
        chunks[0][2].values())
    assert (tmp_path / "case.mcap.orig").read_bytes() == bytes(b)


def test_a_chunk_one_byte_short_is_read_by_its_crc(tmp_path: Path) -> None:
    src = write_source(tmp_path / "src.mcap", CompressionType.NONE)
    start = chunks_of(src)[0][0]
    b = bytearray(src.read_bytes())
    length = int.from_bytes(b[start + 1:start + 9], "little")
    b[start + 1:start + 9] = (length - 1).to_bytes(8, "little")
    case = tmp_path / "case.mcap"
    case.write_bytes(bytes(b))
    assert verify(case) == [f"{case}: bytes {start}-{start + 9}: Chunk record's opcode or a length field "
                            f"is damaged ({length - 40} bytes of records) (repaired: read by its CRC)"]
    assert recover(case).messages_kept == N


def test_a_damaged_statistics_record_is_not_declared_complete(tmp_path: Path) -> None:
    """A flip in the summary: info --verify names it, recover rewrites the file (was: "nothing to
    recover", and info still refused it)."""
    src = write_source(tmp_path / "src.mcap", CompressionType.NONE)
    with open(src, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    data = src.read_bytes()
    at = data.rindex(b"\x0b", 0, len(data) - 100)  # the Statistics opcode in the summary
    b = bytearray(data)
    b[at + 9 + 8] ^= 0x04  # its message count
    case = tmp_path / "case.mcap"
    case.write_bytes(bytes(b))
    assert any("summary section: CRC mismatch" in line for line in verify(case))
    report = recover(case)
    assert report.changed and report.messages_kept == N and verify(case) == []


def test_recover_leaves_an_intact_bag_byte_for_byte_and_reindex_keeps_qos(tmp_path: Path) -> None:
    bag = tmp_path / "cdr_test"
    shutil.copytree(Path(__file__).parents[2] / "fixtures" / "rosbag2" / "cdr_test", bag)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    report = recover(bag)
    assert not report.changed and {p.name: p.read_bytes() for p in bag.iterdir()} == before
    assert verify(bag) == []
    report = recover(bag, reindex=True)
    assert report.metadata_written and (bag / "metadata.yaml.orig").read_bytes() == before["metadata.yaml"]
    assert (bag / "cdr_test_0.mcap").read_bytes() == before["cdr_test_0.mcap"]
    assert open_bag(bag).info.message_count == 7  # the new metadata.yaml reads
    new = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    was = yaml.safe_load(before["metadata.yaml"])["rosbag2_bagfile_information"]
    assert new["ros_distro"] == "" and "ros_distro" not in was  # not invented
    assert [t["topic_metadata"]["name"] for t in new["topics_with_message_count"]] == \
        [t["topic_metadata"]["name"] for t in was["topics_with_message_count"]]
    assert [[q["depth"] for q in t["topic_metadata"]["offered_qos_profiles"]]
            for t in new["topics_with_message_count"]] == [[4], [3]]  # the QoS kept
    assert new["starting_time"] == was["starting_time"] and new["duration"] == was["duration"]


def test_a_file_listed_twice_is_read_once_and_recover_merges_it(tmp_path: Path) -> None:
    bag = tmp_path / "cdr_test"
    shutil.copytree(Path(__file__).parents[2] / "fixtures" / "rosbag2" / "cdr_test", bag)
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    meta.write_text(text.replace("relative_file_paths:\n    - cdr_test_0.mcap",
                                 "relative_file_paths:\n    - cdr_test_0.mcap\n    - cdr_test_0.mcap"))
    assert meta.read_text() != text
    b = open_bag(bag)
    assert b.info.message_count == 7 and any("more than once" in w for w in b.info.warnings)
    assert any("more than once" in line for line in verify(bag))
    report = recover(bag)
    assert report.metadata_written and any("more than once" in n for n in report.notes)
    assert verify(bag) == [] and open_bag(bag).info.message_count == 7


def test_an_empty_file_is_recovered_to_an_empty_bag(tmp_path: Path) -> None:
    empty = tmp_path / "e.mcap"
    empty.write_bytes(b"")
    assert verify(empty) == [f"{empty}: bytes 0-0: the file is empty (0 bytes): nothing to salvage"]
    report = recover(empty)
    assert report.changed and report.messages_kept == 0
    assert open_bag(empty).info.message_count == 0 and verify(empty) == []


def test_info_takes_start_and_end_from_the_chunk_indexes_when_the_statistics_disagree(tmp_path: Path) -> None:
    """A Statistics record whose span differs from the chunk indexes' (its CRC made to match again, so the
    summary reads): info shows the chunks' span, with a warning; --verify names the disagreement."""
    import struct
    import zlib

    src = write_source(tmp_path / "src.mcap", CompressionType.NONE)
    data = bytearray(src.read_bytes())
    size = len(data)
    foot = size - 8 - 29
    summary_start = struct.unpack_from("<Q", data, foot + 9)[0]
    at = data.index(b"\x0b", summary_start)  # the Statistics opcode (the summary's records in order)
    while struct.unpack_from("<Q", data, at + 1)[0] > size:  # not a record start: look further
        at = data.index(b"\x0b", at + 1)
    start_at = at + 9 + 8 + 2 + 4 + 4 + 4  # message_count, schema, channel, attachment, metadata counts
    start_at += 4  # chunk_count
    struct.pack_into("<Q", data, start_at, T0 - 5 * 10**9)  # message_start_time 5 s too early
    crc = zlib.crc32(bytes(data[summary_start:foot]) + bytes(data[foot:foot + 25]))
    struct.pack_into("<I", data, foot + 25, crc)
    case = tmp_path / "case.mcap"
    case.write_bytes(bytes(data))
    info = open_bag(case).info
    assert info.start_ns == T0 and any("chunk indexes' span is shown" in w for w in info.warnings)
    assert any("Statistics record says the messages span" in line for line in verify(case))
