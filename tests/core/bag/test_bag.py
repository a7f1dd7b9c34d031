"""exo_core.bag and exo_core.bag.msgdefs: rosbag2 MCAP bags without ROS (no rclpy import here).

Independent checks: ``mcap`` / ``mcap_ros2`` (the reference MCAP library and its decoder),
``rosbags`` (an independent rosbag2 reader, its own CDR decoder and RIHS01 hasher), and a real
rosbag2 recording (``tests/fixtures/rosbag2/cdr_test``, see its SOURCE.txt).
"""

from __future__ import annotations

import math
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from exo_core.bag.cdr import serialize
from exo_core.bag.errors import BagWriteError, CorruptBagError, TruncatedBagError
from exo_core.bag.msgdefs import (
    SEPARATOR,
    MessageDefinitionError,
    MissingMessagePackageError,
    message_definition,
    message_prefixes,
)
from exo_core.bag.qos import QosProfile, QosTime, parse_qos_yaml, qos_yaml
from exo_core.bag.reader import open_bag
from exo_core.bag.recover import recover
from exo_core.bag.writer import BagWriter
from exo_core.bag.yamlout import _yaml_dump
from exo_core.common.errors import ExoError

REPO = Path(__file__).resolve().parents[3]
FIXTURE = REPO / "tests" / "fixtures" / "rosbag2" / "cdr_test"
T0 = 1_700_000_000_000_000_000

# One realistic value per message type the product records or replays.
SAMPLES: dict[str, dict[str, Any]] = {
    "std_msgs/msg/Header": {"stamp": {"sec": 12, "nanosec": 345}, "frame_id": "base_link"},
    "std_msgs/msg/String": {"data": "knee brake: engaged (ü)"},
    "std_msgs/msg/Float64": {"data": -1.25e-3},
    "std_msgs/msg/Bool": {"data": True},
    "std_msgs/msg/Float64MultiArray": {
        "layout": {"dim": [{"label": "joint", "size": 2, "stride": 2}], "data_offset": 0},
        "data": [0.5, -2.0],
    },
    "sensor_msgs/msg/JointState": {
        "header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": ""},
        "name": ["left_knee", "right_knee"],
        "position": [0.1, -0.2],
        "velocity": [1.5, 0.0],
        "effort": [12.0, -3.5],
    },
    "sensor_msgs/msg/Imu": {
        "header": {"stamp": {"sec": 3, "nanosec": 4}, "frame_id": "imu"},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        "orientation_covariance": [0.01] * 9,
        "angular_velocity": {"x": 0.1, "y": 0.2, "z": 0.3},
        "angular_velocity_covariance": [0.0] * 9,
        "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 9.81},
        "linear_acceleration_covariance": [-1.0] + [0.0] * 8,
    },
    "geometry_msgs/msg/WrenchStamped": {
        "header": {"stamp": {"sec": 5, "nanosec": 6}, "frame_id": "foot"},
        "wrench": {"force": {"x": 1.0, "y": 2.0, "z": 700.0}, "torque": {"x": 0.5, "y": 0.0, "z": -0.5}},
    },
    "geometry_msgs/msg/PoseStamped": {
        "header": {"stamp": {"sec": 7, "nanosec": 8}, "frame_id": "map"},
        "pose": {"position": {"x": 1.0, "y": 2.0, "z": 3.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.7071, "w": 0.7071}},
    },
    "trajectory_msgs/msg/JointTrajectory": {
        "header": {"stamp": {"sec": 9, "nanosec": 10}, "frame_id": ""},
        "joint_names": ["left_knee", "right_knee"],
        "points": [
            {"positions": [0.0, 0.1], "velocities": [0.0, 0.0], "accelerations": [], "effort": [],
             "time_from_start": {"sec": 0, "nanosec": 500_000_000}},
            {"positions": [0.3, 0.2], "velocities": [], "accelerations": [], "effort": [1.0, 2.0],
             "time_from_start": {"sec": 1, "nanosec": 0}},
        ],
    },
    "diagnostic_msgs/msg/DiagnosticArray": {
        "header": {"stamp": {"sec": 11, "nanosec": 12}, "frame_id": ""},
        "status": [{"level": 1, "name": "brake/left", "message": "warm", "hardware_id": "b1",
                    "values": [{"key": "temperature", "value": "61.5"}]}],
    },
    "visualization_msgs/msg/MarkerArray": {
        "markers": [{
            "header": {"stamp": {"sec": 13, "nanosec": 14}, "frame_id": "base_link"},
            "ns": "feet", "id": 3, "type": 4, "action": 0,
            "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "scale": {"x": 0.05, "y": 0.05, "z": 0.05},
            "color": {"r": 1.0, "g": 0.5, "b": 0.0, "a": 1.0},
            "lifetime": {"sec": 1, "nanosec": 0}, "frame_locked": False,
            "points": [{"x": 0.0, "y": 0.0, "z": 0.0}, {"x": 0.1, "y": 0.0, "z": 0.2}],
            "colors": [], "text": "heel", "mesh_resource": "",
        }],
    },
    "rosgraph_msgs/msg/Clock": {"clock": {"sec": 1_700_000_000, "nanosec": 999}},
}
SAMPLES["sensor_msgs/msg/JointState#empty-effort"] = {
    "header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": ""},
    "name": ["k"], "position": [0.5], "velocity": [], "effort": [],
}
TYPES = sorted({k.split("#")[0] for k in SAMPLES})


def _same(expected: Any, actual: Any, where: str = "") -> None:
    """Recursively compare a sample (dicts/lists) with a decoded message (any reader's objects)."""
    if isinstance(expected, dict):
        for k, v in expected.items():
            _same(v, getattr(actual, k), f"{where}.{k}")
    elif isinstance(expected, list):
        actual = list(actual)
        assert len(actual) == len(expected), where
        for i, (e, a) in enumerate(zip(expected, actual, strict=True)):
            _same(e, a, f"{where}[{i}]")
    elif isinstance(expected, float):
        assert math.isclose(float(actual), expected, rel_tol=1e-6, abs_tol=1e-9), (where, actual, expected)
    else:
        assert actual == expected, (where, actual, expected)


def _rosbags_store(types: dict[str, str]) -> Any:
    store = get_typestore(Stores.EMPTY)
    for name, text in types.items():
        store.register(get_types_from_msg(text, name))
    return store


@pytest.fixture(scope="module")
def all_types_bag(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, list[tuple[str, str, int, dict[str, Any]]]]:
    """One bag with every sample type on its own topic, 3 messages each, interleaved."""
    path = tmp_path_factory.mktemp("bags") / "all_types"
    written = []
    with BagWriter(path, chunk_size=1024) as w:
        for key in SAMPLES:
            t = key.split("#")[0]
            w.add_topic("/" + key.replace("/", "_").replace("#", "_"), t)
        for i in range(3):
            for j, (key, value) in enumerate(SAMPLES.items()):
                t = key.split("#")[0]
                topic = "/" + key.replace("/", "_").replace("#", "_")
                stamp = T0 + i * 10_000_000 + j
                w.write(topic, serialize(t, value), stamp)
                written.append((topic, t, stamp, value))
        assert w.messages_written == len(written)
        assert all(n == 3 for n in w.topic_counts.values())
    return path, written


# ----------------------------------------------------------------------------------- msgdefs


def test_schema_text_is_byte_identical_to_real_rosbag2_fixture() -> None:
    with open(FIXTURE / "cdr_test_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    names = sorted(s.name for s in summary.schemas.values())
    assert names == ["test_msgs/msg/Arrays", "test_msgs/msg/BasicTypes"]
    for schema in summary.schemas.values():
        assert schema.encoding == "ros2msg"
        assert message_definition(schema.name).data == schema.data, schema.name


@pytest.mark.parametrize("type_name", TYPES)
def test_schema_follows_rosbag2_conventions(type_name: str) -> None:
    d = message_definition(type_name)
    assert d.name == type_name and d.encoding == "ros2msg"
    sections = d.text.split(f"\n{SEPARATOR}\nMSG: ")
    # Root text is the installed .msg file verbatim; each dependency section is "name\n" + its file.
    assert sections[0] == d.files[0].read_text()
    names = []
    for sec, path in zip(sections[1:], d.files[1:], strict=True):
        name, body = sec.split("\n", 1)
        pkg, typ = name.split("/")  # rosbag2 writes the name as spelt in the field: pkg/Type
        assert path == next(Path(p) for p in message_prefixes()
                            if (Path(p) / "share" / pkg).is_dir()) / "share" / pkg / "msg" / f"{typ}.msg"
        assert body == path.read_text()
        names.append(name)
    assert tuple(names) == d.dependencies and len(set(names)) == len(names)
    # Independent: rosbags parses the schema and derives the same RIHS01 hash as the .json file,
    # so every dependency is present and complete.
    store = _rosbags_store({type_name: d.text})
    assert d.type_hash.startswith("RIHS01_") and store.hash_rihs01(type_name) == d.type_hash
    # And mcap_ros2 can build a decoder from it.
    from mcap_ros2._dynamic import generate_dynamic

    assert type_name in generate_dynamic(type_name, d.text)


def test_schema_dependency_order_and_bare_names(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    share = tmp_path / "prefix" / "share" / "exo_test_msgs" / "msg"
    share.mkdir(parents=True)
    (share / "Outer.msg").write_text("# outer\nstd_msgs/Header header\nInner[] inner\nInner one\nfloat64 x\n")
    (share / "Inner.msg").write_text("builtin_interfaces/Time t\nstring<=5 s\nint32 A=1\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    d = message_definition("exo_test_msgs/msg/Outer")
    # Dependencies of one file are visited in sorted order ("exo_test_msgs/Inner" < "std_msgs/Header"),
    # depth first, each once.
    assert d.dependencies == ("exo_test_msgs/Inner", "builtin_interfaces/Time", "std_msgs/Header")
    assert d.text.startswith("# outer\nstd_msgs/Header header\n")
    assert f"\n{SEPARATOR}\nMSG: exo_test_msgs/Inner\nbuiltin_interfaces/Time t\n" in d.text
    assert d.text.count("MSG: builtin_interfaces/Time") == 1
    assert d.type_hash == ""  # no .json type description shipped


def test_missing_package_names_package_and_wheel() -> None:
    with pytest.raises(MissingMessagePackageError) as e:
        message_definition("exo_nonexistent_msgs/msg/Foo")
    assert e.value.package == "exo_nonexistent_msgs" and e.value.wheel == "ros-jazzy-exo-nonexistent-msgs"
    assert "exo_nonexistent_msgs" in str(e.value)
    assert "pip install ros-jazzy-exo-nonexistent-msgs" in str(e.value)
    assert isinstance(e.value, ExoError)
    with pytest.raises(MessageDefinitionError, match="no msg/NoSuchType.msg"):
        message_definition("std_msgs/msg/NoSuchType")
    with pytest.raises(MessageDefinitionError, match="not of the form"):
        message_definition("std_msgs::String")


# ------------------------------------------------------------------------------------ QoS


def test_qos_strings_follow_rosbag2() -> None:
    text = qos_yaml(QosProfile(history="keep_last", depth=10, deadline=QosTime(0, 0)))
    assert text.startswith("- history: keep_last\n  depth: 10\n  reliability: reliable\n"
                           "  durability: volatile\n  deadline:\n    sec: 0\n    nsec: 0\n"
                           "  lifespan:\n    sec: 9223372036\n")
    assert text.endswith("  avoid_ros_namespace_conventions: false") and "\n\n" not in text
    assert parse_qos_yaml(text) == [QosProfile(history="keep_last", depth=10, deadline=QosTime(0, 0))]
    # The v7 integer form in the real fixture: history 3 = unknown, reliability 1 = reliable,
    # durability 1 = transient_local.
    meta = yaml.safe_load((FIXTURE / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    q = parse_qos_yaml(meta["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"])
    assert q == [QosProfile(history="unknown", depth=4, reliability="reliable", durability="transient_local",
                            deadline=QosTime(0, 0), lifespan=QosTime(0, 0),
                            liveliness_lease_duration=QosTime(0, 0))]
    assert qos_yaml([]) == "" and parse_qos_yaml("") == []
    for bad in ("- history: sideways\n  depth: 1", "{a: 1}", "- [", "- history: keep_last"):
        with pytest.raises(ExoError):
            parse_qos_yaml(bad)
    with pytest.raises(ExoError):
        QosProfile(reliability="maybe")


def test_yaml_layout_matches_yaml_cpp_of_real_fixture() -> None:
    """Re-emitting the real rosbag2 metadata.yaml with our emitter gives the same bytes."""
    raw = (FIXTURE / "metadata.yaml").read_text()
    assert _yaml_dump(yaml.safe_load(raw)) == raw


# ------------------------------------------------------------------------------ round trips


def test_round_trip_own_reader(all_types_bag: tuple[Path, list[Any]]) -> None:
    path, written = all_types_bag
    for source in (path, path / "all_types_0.mcap"):
        bag = open_bag(source)
        got = list(bag)
        assert [(m.topic, m.type, m.log_time_ns) for m in got] == [(t, ty, s) for t, ty, s, _ in written]
        for m, (_, _, _, value) in zip(got, written, strict=True):
            _same(value, bag.decode(m), m.topic)
            assert parse_qos_yaml(m.qos_yaml) == [QosProfile()]
        info = bag.info
        assert info.message_count == len(written) and not info.truncated and info.warnings == ()
        assert info.start_ns == written[0][2] and info.end_ns == written[-1][2]
        assert {t.name: t.message_count for t in info.topics} == {t: 3 for t, _, _, _ in written}
        assert all(t.type_hash == message_definition(t.type).type_hash for t in info.topics)
        text = info.format()
        assert f"Messages:          {len(written)}" in text and "Storage id:        mcap" in text


def test_round_trip_mcap_reference_reader(all_types_bag: tuple[Path, list[Any]]) -> None:
    path, written = all_types_bag
    with open(path / "all_types_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == len(written)
        assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 1
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert ch.metadata["topic_type_hash"] == message_definition(schema.name).type_hash
            assert schema.data == message_definition(schema.name).data
        decoded = list(reader.iter_decoded_messages(log_time_order=True))
        assert len(decoded) == len(written)
        for (_, ch, msg, obj), (topic, _, stamp, value) in zip(decoded, written, strict=True):
            assert (ch.topic, msg.log_time, msg.publish_time) == (topic, stamp, stamp)
            _same(value, obj, topic)
        meta = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert len(meta) == 1
        serialized = yaml.safe_load(meta[0].metadata["serialized_metadata"])
    on_disk = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert serialized == on_disk


def test_round_trip_rosbags_reader(all_types_bag: tuple[Path, list[Any]]) -> None:
    path, written = all_types_bag
    store = _rosbags_store({t: message_definition(t).text for t in TYPES})
    for source in (path, path / "all_types_0.mcap"):
        with RosbagsReader(source) as r:
            assert r.message_count == len(written)
            got = [(c.topic, c.msgtype, t, store.deserialize_cdr(raw, c.msgtype))
                   for c, t, raw in r.messages()]
            assert {c.topic: c.msgcount for c in r.connections} == {t: 3 for t, _, _, _ in written}
            for c in r.connections:
                # The hash comes from metadata.yaml (rosbags reads no channel hash from a bare .mcap).
                assert c.digest == (message_definition(c.msgtype).type_hash if source == path else "")
                assert c.ext.offered_qos_profiles[0].depth == 0  # type: ignore[union-attr]
        assert [(t, ty, s) for t, ty, s, _ in got] == [(t, ty, s) for t, ty, s, _ in written]
        for (topic, _, _, obj), (_, _, _, value) in zip(got, written, strict=True):
            _same(value, obj, topic)


def test_metadata_yaml_is_what_rosbag2_and_rosbags_expect(all_types_bag: tuple[Path, list[Any]]) -> None:
    path, written = all_types_bag
    raw = (path / "metadata.yaml").read_text()
    assert not raw.endswith("\n")  # yaml-cpp's `fout << node` writes no final newline
    info = yaml.safe_load(raw)["rosbag2_bagfile_information"]
    assert list(info) == ["version", "storage_identifier", "duration", "starting_time", "message_count",
                          "topics_with_message_count", "compression_format", "compression_mode",
                          "relative_file_paths", "files", "custom_data", "ros_distro"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["message_count"] == len(written)
    assert info["starting_time"]["nanoseconds_since_epoch"] == written[0][2]
    assert info["duration"]["nanoseconds"] == written[-1][2] - written[0][2]
    assert info["relative_file_paths"] == ["all_types_0.mcap"] and info["custom_data"] is None
    assert info["files"] == [{"path": "all_types_0.mcap", "starting_time": info["starting_time"],
                              "duration": info["duration"], "message_count": len(written)}]
    with open(path / "all_types_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    channels = {c.topic: c for c in summary.channels.values()}
    for entry in info["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        ch = channels[tm["name"]]
        assert list(tm) == ["name", "type", "serialization_format", "offered_qos_profiles",
                            "type_description_hash"]
        assert tm["serialization_format"] == "cdr" and entry["message_count"] == 3
        # v9: a YAML list here, the same profiles as the channel's YAML string.
        assert isinstance(tm["offered_qos_profiles"], list)
        assert tm["offered_qos_profiles"] == yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert tm["type_description_hash"] == ch.metadata["topic_type_hash"]
    # rosbags matches the metadata.yaml connections to the MCAP channels (QoS and hash must agree,
    # otherwise it yields nothing) and reads the summary fields.
    with RosbagsReader(path) as r:
        assert sum(1 for _ in r.messages()) == len(written)
        assert r.ros_distro == "jazzy"
        assert r.start_time == written[0][2] and r.duration == written[-1][2] - written[0][2] + 1


def test_real_fixture_reads() -> None:
    for source in (FIXTURE, FIXTURE / "cdr_test_0.mcap", FIXTURE / "metadata.yaml"):
        bag = open_bag(source)
        msgs = list(bag)
        assert [m.topic for m in msgs] == ["/test_topic", "/array_topic"] * 3 + ["/array_topic"]
        assert [m.log_time_ns for m in msgs] == sorted(m.log_time_ns for m in msgs)
        assert bag.topics["/test_topic"].type == "test_msgs/msg/BasicTypes"
        assert bag.topics["/array_topic"].message_count == 4
        assert bag.info.duration_ns == 151137181 and bag.info.start_ns == 1586406456763032325
        for m in msgs:
            obj = bag.decode(m)
            if m.topic == "/array_topic":
                assert list(obj.bool_values) == [True, False, True] and obj.alignment_check == 0
                assert list(obj.string_values_default) == ["", "max value", "min value"]
            else:
                assert obj.bool_value is False and obj.uint64_value == 0
        # test_msgs is installed (ros-jazzy-test-msgs, test extra): the installed definitions decode too.
        arrays = next(m for m in msgs if m.topic == "/array_topic")
        from exo_core.bag.cdr import deserialize

        assert list(deserialize("test_msgs/msg/Arrays", arrays.data).int32_values_default) == [
            0, 2147483647, -2147483648]
    assert open_bag(FIXTURE).info.metadata_version == 7


def test_split_bag_reads_in_time_order(tmp_path: Path) -> None:
    path = tmp_path / "split"
    rnd = random.Random(3)
    stamps = []
    with BagWriter(path, chunk_size=256, max_file_size=2048) as w:
        w.add_topic("/a", "std_msgs/msg/Float64")
        w.add_topic("/b", "std_msgs/msg/String")
        for i in range(300):
            s = T0 + i * 1000 + rnd.randrange(-5000, 5000)  # slightly out of order
            stamps.append(s)
            if i % 3:
                w.write("/a", serialize("std_msgs/msg/Float64", {"data": float(i)}), s)
            else:
                w.write("/b", serialize("std_msgs/msg/String", {"data": str(i)}), s)
        files = w.files
    assert len(files) > 3
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    names = [f"split_{i}.mcap" for i in range(len(files))]
    assert info["relative_file_paths"] == [f.name for f in files] == names
    assert sum(f["message_count"] for f in info["files"]) == 300
    bag = open_bag(path)
    got = [m.log_time_ns for m in bag]
    assert got == sorted(stamps)
    assert len(bag.info.files) == len(files)
    with RosbagsReader(path) as r:
        assert sorted(t for _, t, _ in r.messages()) == sorted(stamps)
    # A time window and a topic filter.
    lo, hi = sorted(stamps)[50], sorted(stamps)[150]
    window = list(bag.messages(["/a"], start_ns=lo, end_ns=hi))
    assert window and all(m.topic == "/a" and lo <= m.log_time_ns < hi for m in window)


def test_writer_api_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "w"
    w = BagWriter(path, background_flush=False)
    cid = w.add_topic("/x", "std_msgs/msg/Float64")
    assert w.add_topic("/x", "std_msgs/msg/Float64") == cid
    latched = qos_yaml(QosProfile(durability="transient_local"))
    assert w.add_topic("/y", "std_msgs/msg/Float64", latched) == cid + 1
    with pytest.raises(BagWriteError, match="declared with type"):
        w.add_topic("/x", "std_msgs/msg/String")
    with pytest.raises(BagWriteError, match="not declared"):
        w.write("/z", b"\0\1\0\0", T0)
    with pytest.raises(BagWriteError, match="log_time_ns"):
        w.write("/x", b"\0\1\0\0", -1)
    with pytest.raises(BagWriteError, match="must be bytes"):
        w.write("/x", "text", T0)  # type: ignore[arg-type]
    with pytest.raises(BagWriteError):
        w.add_topic("/q", "std_msgs/msg/Float64", "- nonsense")
    with pytest.raises(MissingMessagePackageError, match="ros-jazzy-no-such-msgs"):
        w.add_topic("/n", "no_such_msgs/msg/X")
    w.write("/x", serialize("std_msgs/msg/Float64", {"data": 1.0}), T0, T0 - 5)
    w.close()
    w.close()
    with pytest.raises(BagWriteError, match="closed"):
        w.write("/x", b"", T0)
    with pytest.raises(BagWriteError, match="already exists"):
        BagWriter(path)
    with pytest.raises(BagWriteError, match="storage_id"):
        BagWriter(tmp_path / "s", storage_id="sqlite3")
    rec = next(open_bag(path).records())
    assert (rec.log_time_ns, rec.publish_time_ns) == (T0, T0 - 5)
    assert open_bag(path).topics["/y"].message_count == 0


def test_empty_bag(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "e") as w:
        w.add_topic("/x", "std_msgs/msg/Float64")
    bag = open_bag(tmp_path / "e")
    assert list(bag) == [] and bag.info.message_count == 0 and bag.topics["/x"].message_count == 0
    with RosbagsReader(tmp_path / "e") as r:
        assert list(r.messages()) == [] and [c.topic for c in r.connections] == ["/x"]


def test_flush_period_writes_chunks_without_new_messages(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "f", flush_period=0.1) as w:
        w.add_topic("/x", "std_msgs/msg/Float64")
        f = w.files[0]
        w.write("/x", serialize("std_msgs/msg/Float64", {"data": 1.0}), T0)
        before = f.stat().st_size
        deadline = time.monotonic() + 2.0
        while f.stat().st_size == before and time.monotonic() < deadline:
            time.sleep(0.01)
        assert f.stat().st_size > before  # the background thread closed the chunk
        assert [m.log_time_ns for m in open_bag(f, allow_truncated=True)] == [T0]


# ---------------------------------------------------------------------------- kill -9


_CHILD = textwrap.dedent("""
    import sys, time
    from exo_core.bag.cdr import serialize
    from exo_core.bag.writer import BagWriter
    w = BagWriter(sys.argv[1], background_flush=True)
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    period = 1 / 400
    n = 0
    nxt = time.monotonic()
    while True:
        now = time.time_ns()
        data = serialize("sensor_msgs/msg/JointState", {
            "header": {"stamp": {"sec": now // 10**9, "nanosec": now % 10**9}, "frame_id": ""},
            "name": ["left_knee", "right_knee"], "position": [0.1 * n, 0.2], "velocity": [1.0, 2.0],
            "effort": [3.0, 4.0]})
        w.write("/joint_states", data, now)
        n += 1
        print(n, now, flush=True)  # after the write: the parent knows how many were handed over
        nxt += period
        time.sleep(max(0.0, nxt - time.monotonic()))
""")


def test_sigkill_loses_at_most_one_second_and_recover_repairs(tmp_path: Path) -> None:
    path = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(path)], stdout=subprocess.PIPE, text=True,
                             env=env, cwd=REPO)
    assert child.stdout is not None
    try:
        first = child.stdout.readline().split()  # the first message is written
        assert first, "child did not start"
        time.sleep(2.0)
        kill_ns = time.time_ns()
        child.send_signal(signal.SIGKILL)
        child.wait(10)
        lines = child.stdout.read().split("\n")
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    reported = [int(x.split()[0]) for x in lines if x.strip()]
    written = max(reported) if reported else 1  # messages handed to write() before the kill (or 1 more)
    mcap_file = path / "killed_0.mcap"
    assert not (path / "metadata.yaml").exists()

    with pytest.raises(TruncatedBagError) as e:
        list(open_bag(path))
    assert str(mcap_file) in str(e.value) and f"exo bag recover {path}" in str(e.value)

    bag = open_bag(path, allow_truncated=True)
    msgs = list(bag)
    assert bag.info.truncated
    stamps = [m.log_time_ns for m in msgs]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    lost_s = (kill_ns - stamps[-1]) / 1e9
    # ~400 Hz for ~2 s; at most 1 s (400 messages) may be lost.
    assert len(msgs) >= written - 400 and len(msgs) > 400, (len(msgs), written)
    assert lost_s <= 1.0, lost_s
    bag.decode(msgs[-1])
    print(f"\nkill -9 at ~400 Hz after 2 s: {written} written, {len(msgs)} intact "
          f"({written - len(msgs)} lost), last intact message {lost_s * 1000:.0f} ms before the kill")

    report = recover(path)
    assert report.metadata_written and report.changed and report.messages_kept == len(msgs)
    assert report.files[0].backup == path / "killed_0.mcap.orig"
    again = open_bag(path)
    assert [m.log_time_ns for m in again] == stamps and not again.info.truncated
    with RosbagsReader(path) as r:
        assert sum(1 for _ in r.messages()) == len(msgs)
    with open(mcap_file, "rb") as f:
        assert make_reader(f).get_summary() is not None
    assert recover(path).changed is False  # idempotent


# -------------------------------------------------------------------------- bad input


def _small_bag(tmp_path: Path, name: str = "small", **kw: Any) -> Path:
    path = tmp_path / name
    with BagWriter(path, chunk_size=200, background_flush=False, **kw) as w:
        w.add_topic("/js", "sensor_msgs/msg/JointState")
        w.add_topic("/s", "std_msgs/msg/String")
        for i in range(8):
            js = SAMPLES["sensor_msgs/msg/JointState"]
            w.write("/js", serialize("sensor_msgs/msg/JointState", js), T0 + i)
            if i % 3 == 0:
                w.write("/s", serialize("std_msgs/msg/String", {"data": f"m{i}"}), T0 + i)
    return path


def _foreign_mcap(path: Path, *, encoding: str = "ros2msg", text: str = "float64 data\n", schema: bool = True,
                  msg_encoding: str = "cdr") -> Path:
    with open(path, "wb") as f:
        w = McapWriter(f, compression=CompressionType.NONE)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("std_msgs/msg/Float64", encoding, text.encode()) if schema else 0
        cid = w.register_channel("/x", msg_encoding, sid, {"offered_qos_profiles": ""})
        w.add_message(cid, T0, b"\0\1\0\0" + bytes(8), T0)
        w.finish()
    return path


def test_foreign_and_corrupt_input_is_a_clean_error(tmp_path: Path) -> None:
    (tmp_path / "text.mcap").write_text("hello, I am not an MCAP file at all")
    cases: list[tuple[Path, str]] = [
        (tmp_path / "text.mcap", "not an MCAP file"),
        (_foreign_mcap(tmp_path / "proto.mcap", encoding="protobuf"), "encoding 'protobuf'"),
        (_foreign_mcap(tmp_path / "garbage.mcap", text="this is { not a msg"), "does not parse"),
        (_foreign_mcap(tmp_path / "noschema.mcap", schema=False), "has no schema"),
        (_foreign_mcap(tmp_path / "json.mcap", msg_encoding="json"), "message encoding 'json'"),
    ]
    (tmp_path / "empty.mcap").write_bytes(b"")
    cases.append((tmp_path / "empty.mcap", "truncated"))
    bag = _small_bag(tmp_path)
    for name, content, match in [
        ("notyaml", "rosbag2_bagfile_information: [\n", "not YAML"),
        ("nokey", "something: 1\n", "no rosbag2_bagfile_information"),
        ("sqlite", "rosbag2_bagfile_information: {version: 9, storage_identifier: sqlite3, "
                   "relative_file_paths: [a.db3]}", "storage_identifier 'sqlite3'"),
        ("missing", "rosbag2_bagfile_information: {version: 9, storage_identifier: mcap, "
                    "relative_file_paths: [gone.mcap]}", "gone.mcap"),
        ("version", "rosbag2_bagfile_information: {version: 99, storage_identifier: mcap, "
                    "relative_file_paths: []}", "version 99"),
    ]:
        d = tmp_path / name
        shutil.copytree(bag, d)
        (d / "metadata.yaml").write_text(content)
        cases.append((d, match))
    (tmp_path / "nothing").mkdir()
    cases.append((tmp_path / "nothing", "not a bag"))
    cases.append((tmp_path / "absent", "does not exist"))
    for path, match in cases:
        with pytest.raises(ExoError, match=match) as e:
            list(open_bag(path))
        assert path.name in str(e.value), (path, str(e.value))
        if match not in ("truncated", "not a bag", "does not exist"):
            assert isinstance(e.value, CorruptBagError), (path, e.value)


def _check_case(path: Path, deadline_s: float) -> str:
    """Open, iterate, decode (strict, then tolerant); the outcome. Fails on a non-Exo error or a hang."""

    def alarm(*_: Any) -> None:
        raise TimeoutError(f"{path}: took longer than {deadline_s} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, deadline_s)
    outcome = []
    try:
        for tolerant in (False, True):
            try:
                bag = open_bag(path, allow_truncated=tolerant)
                for m in bag:
                    bag.decode(m)
                outcome.append("ok")
            except TruncatedBagError:
                outcome.append("truncated")
            except ExoError:
                outcome.append("error")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    return "/".join(outcome)


def _mutations(data: bytes, rnd: random.Random, n: int) -> Iterator[bytes]:
    for _ in range(n):
        b = bytearray(data)
        kind = rnd.randrange(4)
        if kind == 0:
            for _ in range(rnd.randrange(1, 4)):
                b[rnd.randrange(len(b))] ^= 1 << rnd.randrange(8)
        elif kind == 1:
            i = rnd.randrange(len(b))
            b[i:i + 8] = rnd.randbytes(8)
        elif kind == 2:
            i = rnd.randrange(len(b))
            del b[i:i + rnd.randrange(1, 64)]
        else:
            i = rnd.randrange(len(b))
            b[i:i] = rnd.randbytes(rnd.randrange(1, 32))
        yield bytes(b)


@pytest.mark.slow
@pytest.mark.parametrize("chunk_crc", [True, False])
def test_fuzz_truncations_and_mutations_end_cleanly(tmp_path: Path, chunk_crc: bool) -> None:
    src = _small_bag(tmp_path, chunk_crc=chunk_crc) / "small_0.mcap"
    data = src.read_bytes()
    assert _check_case(src, 5.0) == "ok/ok"
    n_full = len(list(open_bag(src)))
    case = tmp_path / "case.mcap"
    t_start = time.monotonic()
    outcomes: dict[str, int] = {}
    kept_by_cut = []
    for cut in range(0, len(data), 4 if chunk_crc else 9):
        case.write_bytes(data[:cut])
        out = _check_case(case, 2.0)
        outcomes[out] = outcomes.get(out, 0) + 1
        if cut > 100:
            assert out.startswith("truncated"), (cut, out)  # strict: told to recover
        try:
            kept_by_cut.append(len(list(open_bag(case, allow_truncated=True))))
        except ExoError:
            kept_by_cut.append(0)
    assert kept_by_cut[-1] == n_full  # cut in the summary: every message is still there
    assert max(kept_by_cut[: len(kept_by_cut) // 3]) < n_full
    rnd = random.Random(1234 + chunk_crc)
    for i, mutated in enumerate(_mutations(data, rnd, 300 if chunk_crc else 150)):
        case.write_bytes(mutated)
        out = _check_case(case, 2.0)
        outcomes[out] = outcomes.get(out, 0) + 1
        if i % 10 == 0:  # recover must also end cleanly, and then read strictly
            d = tmp_path / f"r{i}"
            d.mkdir()
            shutil.copy(case, d / "r_0.mcap")
            try:
                recover(d, keep_original=False)
                list(open_bag(d))
            except ExoError:
                pass
    assert "ok/ok" in outcomes and any(k.startswith("truncated") for k in outcomes)
    # no bound on the total time: each case has its own deadline (a hang fails there); the total took
    # 13.7 s once in CI on a busy host, against ~5 s usually
    print(f"\n{sum(outcomes.values())} cases in {time.monotonic() - t_start:.1f} s: {outcomes}")


def test_fuzz_metadata_yaml(tmp_path: Path) -> None:
    bag = _small_bag(tmp_path)
    raw = (bag / "metadata.yaml").read_bytes()
    rnd = random.Random(7)
    for i, mutated in enumerate(_mutations(raw, rnd, 80)):
        d = tmp_path / f"m{i}"
        shutil.copytree(bag, d)
        (d / "metadata.yaml").write_bytes(mutated)
        _check_case(d, 2.0)


def test_recover_bare_mcap_and_complete_bag(tmp_path: Path) -> None:
    bag = _small_bag(tmp_path)
    r = recover(bag)
    assert not r.changed and r.messages_kept == 11 and r.messages_lost == 0
    data = (bag / "small_0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    kept = len(list(open_bag(cut, allow_truncated=True)))
    r = recover(cut)
    assert r.changed and r.messages_kept == kept and not r.metadata_written
    assert r.files[0].bytes_discarded >= 0 and (tmp_path / "cut.mcap.orig").exists()
    assert len(list(open_bag(cut))) == kept
    with RosbagsReader(cut) as rb:
        assert sum(1 for _ in rb.messages()) == kept
    with pytest.raises(ExoError, match="not an MCAP"):
        (tmp_path / "x.mcap").write_text("nope")
        recover(tmp_path / "x.mcap")


def test_killed_split_bag(tmp_path: Path) -> None:
    """Killed while writing the third file of a split bag: no metadata.yaml, last file cut."""
    path = tmp_path / "ks"
    with BagWriter(path, chunk_size=256, max_file_size=4096) as w:
        w.add_topic("/a", "std_msgs/msg/Float64")
        for i in range(400):
            w.write("/a", serialize("std_msgs/msg/Float64", {"data": float(i)}), T0 + i)
        files = w.files
    assert len(files) >= 3
    (path / "metadata.yaml").unlink()
    last = files[-1]
    with open(last, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    ci = summary.chunk_indexes[-1]  # cut in the middle of the last chunk
    last.write_bytes(last.read_bytes()[: ci.chunk_start_offset + ci.chunk_length // 2])
    with pytest.raises(TruncatedBagError, match=last.name):
        open_bag(path)
    tolerant = [m.log_time_ns for m in open_bag(path, allow_truncated=True)]
    assert tolerant == sorted(tolerant) and 0 < len(tolerant) < 400 and tolerant[0] == T0
    report = recover(path)
    assert [f.was_complete for f in report.files] == [True] * (len(files) - 1) + [False]
    assert report.messages_kept == len(tolerant)
    assert [m.log_time_ns for m in open_bag(path)] == tolerant
    with RosbagsReader(path) as r:
        assert [t for _, t, _ in r.messages()] == tolerant


def test_zstd_chunks_and_a_split_by_duration_read_everywhere(tmp_path: Path) -> None:
    """``zstd_level`` writes zstd chunks (as rosbag2's zstd_fast preset), ``max_duration`` starts a new file
    before a message that far after the file's first: the bag reads strictly, with rosbags and with the
    mcap library (CRCs checked), every message once, in order."""
    path = tmp_path / "z"
    with BagWriter(path, chunk_size=512, zstd_level=1, max_duration=10**9) as w:
        w.add_topic("/a", "std_msgs/msg/String")
        for i in range(300):
            w.write("/a", serialize("std_msgs/msg/String", {"data": f"message {i} " * 4}), T0 + i * 10**7)
        files = w.files
    assert len(files) == 3  # 3 s of log time, a file per second
    for f in files:
        with open(f, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            summary = reader.get_summary()
            assert summary is not None and {c.compression for c in summary.chunk_indexes} == {"zstd"}
            times = [m.log_time for _, _, m in reader.iter_messages()]
            assert times[-1] - times[0] < 10**9 and len(times) == 100
    assert [m.log_time_ns for m in open_bag(path)] == [T0 + i * 10**7 for i in range(300)]
    with RosbagsReader(path) as rb:
        assert rb.message_count == 300
        assert sum(1 for _ in rb.messages()) == 300
    with pytest.raises(BagWriteError, match="zstd_level 30 is not an integer in"):
        BagWriter(tmp_path / "bad", zstd_level=30)

