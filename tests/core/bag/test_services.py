"""Service events in a bag as rosbag2 Jazzy records them (exo_core.bag.services): read, counted, shown as
``ros2 bag info`` shows them, skipped by replay with one warning, kept by recover.

The bag is laid out as rosbag2_storage_mcap writes a recorded service: topic ``<service>/_service_event``,
type ``std_srvs/srv/SetBool_Event``, a ``ros2msg`` schema holding the ``.srv`` text, and the events' CDR
bytes as rclpy's own type support serializes ``SetBool.Event`` (not this project's encoder).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rclpy.serialization import serialize_message
from std_srvs.srv import SetBool

from exo_core.bag.cdr import serialize
from exo_core.bag.playback import plan_topics
from exo_core.bag.reader import open_bag
from exo_core.bag.recover import recover, verify
from exo_core.bag.services import count_events, decodable, is_service_event, service_of

T0 = 1_700_000_000_000_000_000
SRV = ("bool data # e.g. for hardware enabling / disabling\n---\nbool success   # indicate successful run "
       "of triggered service\nstring message # informational, e.g. for error messages\n")  # SetBool.srv
TOPIC = "/exo/plant/set_paused/_service_event"
pytestmark = pytest.mark.filterwarnings("ignore:module .sre_:DeprecationWarning")  # lark, via rosidl


def event(kind: int, seq: int, gid: int, *, request: bool | None = None, ok: bool | None = None) -> bytes:
    ev = SetBool.Event()
    ev.info.event_type, ev.info.sequence_number = kind, seq
    ev.info.client_gid = [gid] * 16
    ev.info.stamp.sec = 5
    if request is not None:
        ev.request = [SetBool.Request(data=request)]
    if ok is not None:
        ev.response = [SetBool.Response(success=ok, message="done")]
    return bytes(serialize_message(ev))


def service_bag(path: Path) -> Path:
    with open(path, "wb") as f:
        w = McapWriter(f, compression=CompressionType.ZSTD, chunk_size=300)
        w.start(profile="ros2", library="libmcap 1.4.0")
        s = w.register_schema("std_srvs/srv/SetBool_Event", "ros2msg", SRV.encode())
        e = w.register_channel(TOPIC, "cdr", s, {"offered_qos_profiles": ""})
        x = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n")
        c = w.register_channel("/exo/x", "cdr", x, {"offered_qos_profiles": ""})
        # two clients: gid 1 asks twice (seq 1, 2), gid 2 once; the server logs each request and response
        # as received and sent, the clients as sent and received (introspection on both sides)
        events = [event(0, 1, 1, request=True), event(1, 1, 1, request=True), event(2, 1, 1, ok=True),
                  event(3, 1, 1, ok=True), event(0, 2, 1, request=False), event(1, 2, 1, request=False),
                  event(0, 1, 2, request=True), event(2, 2, 1, ok=False), event(2, 1, 2, ok=True)]
        for i, data in enumerate(events):
            w.add_message(e, T0 + i * 10, data, T0 + i * 10, i)
            w.add_message(c, T0 + i * 10 + 5, serialize("std_msgs/msg/Float64", {"data": float(i)}), T0, i)
        w.finish()
    return path


def test_a_service_event_topic_is_told_apart_by_name_and_type() -> None:
    assert is_service_event(TOPIC, "std_srvs/srv/SetBool_Event")
    assert not is_service_event("/exo/_service_event_x", "std_srvs/srv/SetBool_Event")
    assert not is_service_event(TOPIC, "std_msgs/msg/String")
    assert service_of(TOPIC, "std_srvs/srv/SetBool_Event") == ("/exo/plant/set_paused",
                                                             "std_srvs/srv/SetBool")
    name, text = decodable("std_srvs/srv/SetBool_Event", SRV)
    assert name == "std_srvs/msg/SetBoolEvent" and "std_srvs/SetBoolRequest[<=1] request" in text
    assert decodable("std_msgs/msg/String", "string data\n") == ("std_msgs/msg/String", "string data\n")


def test_service_events_are_read_decoded_and_counted_as_ros2_bag_info_does(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from exo_cli.main import main

    path = service_bag(tmp_path / "svc.mcap")
    bag = open_bag(path)  # was: "does not parse as ros2msg"
    msgs = [m for m in bag if m.topic == TOPIC]
    assert len(msgs) == 9
    first = bag.decode(msgs[0])
    info = first.info
    assert (info.event_type, info.sequence_number, list(info.client_gid)) == (0, 1, [1] * 16)
    assert first.request[0].data is True and first.response == []
    last = bag.decode(msgs[-1])
    assert last.response[0].success is True and last.response[0].message == "done"
    assert count_events(m.data for m in msgs) == (3, 3)  # distinct (client, sequence): as rosbag2 counts
    (service,) = bag.services()
    assert (service.name, service.type, service.request_count, service.response_count) == \
        ("/exo/plant/set_paused", "std_srvs/srv/SetBool", 3, 3)
    assert main(["bag", "info", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "Service:           1" in out
    assert ("Service information: Service: /exo/plant/set_paused | Type: std_srvs/srv/SetBool | "
            "Request Count: 3 | Response Count: 3 | Serialization Format: cdr") in out
    topics = [line for line in out if "Topic: " in line]
    assert len(topics) == 1 and "/exo/x" in topics[0]  # the event topic is shown as a service only
    assert "Messages:          18" in out


def test_replay_skips_service_events_with_one_warning_and_recover_keeps_them(tmp_path: Path) -> None:
    path = service_bag(tmp_path / "svc.mcap")
    plans, warnings = plan_topics(open_bag(path).info.topics)
    assert [p.topic for p in plans] == ["/exo/x"]
    assert warnings == [f"service events are not replayed: skipped {TOPIC}."]
    b = bytearray(path.read_bytes())
    b[-60] ^= 0xFF  # the summary: the file is rewritten
    path.write_bytes(bytes(b))
    report = recover(path)
    assert report.changed and report.messages_kept == 18 and verify(path) == []
    bag = open_bag(path)
    assert bag.topics[TOPIC].type == "std_srvs/srv/SetBool_Event" and bag.schema_text(TOPIC) == SRV
    assert bag.services()[0].request_count == 3
