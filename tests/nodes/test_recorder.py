"""The recorder node (``ros2 run exo_nodes recorder``, ``exo record``) over DDS, with ros2 bag record's
options.

A publisher in this test process sends known messages; the recorder, a process of its own started the way
``ros2 run`` starts it (the installed launcher, ``ros2 bag record``'s options on its command line), records
them; after SIGINT the bag is read strictly (exo_core.bag), by rosbags and by the mcap library (CRCs
checked). Counts are exact: every publisher is reliable and the recorder's subscriptions are matched before
the first message is sent.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest
from _harness import Processes, find_executable, start_process, stop, wait_for
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader as RosbagsReader
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, String

from exo_core.bag.reader import open_bag
from exo_core.bag.recover import verify

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def recorder(processes: Processes, monkeypatch: pytest.MonkeyPatch, *options: str):  # noqa: ANN201
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
    argv = [str(find_executable("exo_nodes", "recorder")), *options]
    proc = processes.add(start_process(argv, "recorder", processes.log_dir))
    proc.wait_for_output("recording into", timeout=60.0)
    return proc


def matched(pub, n: int = 1) -> None:  # noqa: ANN001
    wait_for(lambda: pub.get_subscription_count() >= n, 30.0, f"the recorder on {pub.topic_name}")


def test_records_the_selected_topics_split_and_zstd_compressed(ros, processes: Processes, tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "rec"
    proc = recorder(processes, monkeypatch, "/x", "-e", "/chat.*", "--exclude-topics", "/chatter_not",
                    "-o", str(out), "-d", "0.3", "--storage-preset-profile", "zstd_fast")
    node = ros.node("talker")
    chatter = node.create_publisher(String, "/chatter", RELIABLE)
    x = node.create_publisher(Float64, "/x", RELIABLE)
    hidden = node.create_publisher(String, "/chatter/_hidden", RELIABLE)  # matches -e, but hidden
    excluded = node.create_publisher(String, "/chatter_not", RELIABLE)
    other = node.create_publisher(String, "/other", RELIABLE)
    for pub in (chatter, x):
        matched(pub)
    n = 400
    for i in range(n):
        chatter.publish(String(data=f"hello {i}"))
        x.publish(Float64(data=float(i)))
        for p in (hidden, excluded, other):
            p.publish(String(data="not recorded"))
        time.sleep(0.002)  # ~1 s in all: several files of 0.3 s
    time.sleep(0.5)
    assert stop(proc).clean, proc.stderr()
    bag = open_bag(out)  # strict: the recorder closed it
    counts = {t.name: t.message_count for t in bag.info.topics}
    assert counts == {"/chatter": n, "/x": n}, counts
    assert [bag.decode(m).data for m in bag.messages(["/chatter"])] == [f"hello {i}" for i in range(n)]
    assert len(bag.files) >= 3  # split by duration
    for f in bag.files:  # zstd chunks, as the mcap library reads them (CRCs checked)
        with open(f, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            summary = reader.get_summary()
            assert summary is not None and {c.compression for c in summary.chunk_indexes} == {"zstd"}
            assert sum(1 for _ in reader.iter_messages()) == summary.statistics.message_count
    with RosbagsReader(out) as rb:
        assert rb.message_count == 2 * n
    assert verify(out) == []
    assert f"{2 * n} messages recorded on 2 topics" in proc.stderr()


def test_all_topics_with_sim_time_and_hidden_ones_only_when_asked(ros, processes: Processes, tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "all"
    proc = recorder(processes, monkeypatch, "-a", "--use-sim-time", "-o", str(out), "-b", "4096")
    node = ros.node("talker")
    clock = node.create_publisher(Clock, "/clock", RELIABLE)
    chatter = node.create_publisher(String, "/chatter", RELIABLE)
    hidden = node.create_publisher(String, "/_hidden", RELIABLE)
    for pub in (clock, chatter):
        matched(pub)
    sim = 100 * 10**9  # simulated time: 100 s
    clock.publish(Clock(clock=_time(sim)))
    time.sleep(0.5)  # the recorder's clock has taken it
    for i in range(50):
        chatter.publish(String(data="x" * 200 + str(i)))
        hidden.publish(String(data="hidden"))
        time.sleep(0.002)
    time.sleep(0.5)
    assert stop(proc).clean, proc.stderr()
    bag = open_bag(out)
    topics = {t.name for t in bag.info.topics}
    assert {"/clock", "/chatter"} <= topics and "/_hidden" not in topics, topics
    times = [m.log_time_ns for m in bag.messages(["/chatter"])]
    assert len(times) == 50 and all(sim <= t < sim + 10**9 for t in times), times[:3]  # /clock's time
    assert len(bag.files) >= 2  # split by size


def test_bad_options_are_one_line_and_no_selection_idles(processes: Processes, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    import subprocess

    for argv, part in ((["record", "-a", "-d", "-1"], "-d/--max-bag-duration must be in [0, inf) s"),
                       (["record"], "nothing to record"),
                       (["record", "-a", "-e", "("], "is not a regular expression")):
        p = subprocess.run([sys.executable, "-m", "exo_cli.main", *argv], capture_output=True, text=True,
                           timeout=60)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and part in lines[0], p.stderr
    existing = tmp_path / "exists"
    (existing / "x").mkdir(parents=True)
    p = subprocess.run([sys.executable, "-m", "exo_cli.main", "record", "-a", "-o", str(existing)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "already exists" in p.stderr and "Traceback" not in p.stderr, p.stderr
    idle = processes.node("recorder")
    idle.wait_for_output("nothing to record", timeout=60.0)
    assert stop(idle).clean


def _time(ns: int):  # noqa: ANN202
    from builtin_interfaces.msg import Time

    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def test_service_events_are_recorded_and_shown_as_services(ros, processes: Processes, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """A service with introspection on (its events on /toggle/_service_event): --all-services records them
    as rosbag2 Jazzy does, and the bag counts each call's request and response."""
    from rclpy.qos import qos_profile_system_default
    from rclpy.service_introspection import ServiceIntrospectionState
    from std_srvs.srv import SetBool

    out = tmp_path / "svc"
    node = ros.node("server")
    srv = node.create_service(SetBool, "/toggle", lambda req, res: SetBool.Response(success=req.data))
    srv.configure_introspection(node.get_clock(), qos_profile_system_default,
                                ServiceIntrospectionState.CONTENTS)
    proc = recorder(processes, monkeypatch, "--all-services", "-o", str(out))
    client = ros.node("client").create_client(SetBool, "/toggle")
    assert client.wait_for_service(timeout_sec=30.0)
    wait_for(lambda: node.count_subscribers("/toggle/_service_event") >= 1, 30.0,
             "the recorder's subscription")
    for i in range(3):
        future = client.call_async(SetBool.Request(data=bool(i % 2)))
        wait_for(future.done, 30.0, "the service's reply")
    time.sleep(1.0)
    assert stop(proc).clean, proc.stderr()
    bag = open_bag(out)
    topics = {t.name: t.type for t in bag.info.topics}
    assert topics == {"/toggle/_service_event": "std_srvs/srv/SetBool_Event"}, topics
    (service,) = bag.services()
    assert (service.name, service.type, service.request_count, service.response_count) == \
        ("/toggle", "std_srvs/srv/SetBool", 3, 3)
    events = [bag.decode(m) for m in bag]
    assert [e.info.event_type for e in events] == [1, 2] * 3  # REQUEST_RECEIVED, RESPONSE_SENT
    assert [e.response[0].success for e in events if e.response] == [False, True, False]

