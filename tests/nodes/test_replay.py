"""The replay node over real DDS: a replay process, subscribers in this test process.

Bags are written with exo_core.bag.writer.BagWriter (and the real rosbag2 fixture). Every test that needs all
messages starts the replay paused, waits until its subscriptions match, then resumes it with the ``~/resume``
service (discovery takes 0.3-2.7 s; nothing is published before it). No timing is asserted here: lateness is
measured in bench/bench_replay.py.

Bytes: the replay publishes each message's recorded CDR bytes unchanged; on the wire RTPS pads a serialized
payload to a multiple of 4 bytes (and rmw_fastrtps does not set the XCDR padding bits), so a subscriber with
``raw=True`` gets the recorded bytes followed by 0-3 zero bytes (:func:`on_wire`).
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from _harness import DISCOVERY_TIMEOUT, Inbox, Processes, stop, wait_for, wait_for_match
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from exo_core.bag.cdr import serialize
from exo_core.bag.qos import QosProfile, qos_yaml
from exo_core.bag.reader import open_bag
from exo_core.bag.writer import BagWriter

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "tests" / "fixtures" / "rosbag2" / "cdr_test"
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
LATCHED = qos_yaml(QosProfile(history="keep_last", depth=1, durability="transient_local"))
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LOSSLESS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_SUB = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
EXIT_TIMEOUT = 20.0


def joints(i: int) -> bytes:
    return serialize("sensor_msgs/msg/JointState", {
        "header": {"stamp": {"sec": 1_700_000_000, "nanosec": i * MS}, "frame_id": ""},
        "name": ["left_knee", "right_knee"], "position": [0.01 * i, -0.01 * i], "velocity": [0.5, -0.5],
        "effort": [] if i % 3 == 0 else [1.0, 2.0]})


def text(s: str) -> bytes:
    return serialize("std_msgs/msg/String", {"data": s})


def write_bag(path: Path, streams: dict[str, tuple[str, str | None, list[tuple[int, bytes]]]]) -> Path:
    """``{topic: (type, qos_yaml or None, [(ms after T0, cdr)])}`` as a bag directory."""
    with BagWriter(path, chunk_size=512) as w:
        for topic, (type_name, qos, _) in streams.items():
            w.add_topic(topic, type_name, qos)
        for topic, (_, _, msgs) in streams.items():
            for ms, data in msgs:
                w.write(topic, data, T0 + ms * MS)
    return path


@pytest.fixture
def walk_bag(tmp_path: Path) -> Path:
    """JointState at 200 Hz for 0.5 s, a latched String at the start, a String every 100 ms."""
    return write_bag(tmp_path / "walk", {
        "/exo/joint_states": ("sensor_msgs/msg/JointState", None, [(5 * i, joints(i)) for i in range(100)]),
        "/exo/mode": ("std_msgs/msg/String", LATCHED, [(0, text("walking"))]),
        "/exo/note": ("std_msgs/msg/String", None, [(100 * i + 1, text(f"note {i}")) for i in range(5)]),
    })


def replay(processes: Processes, bag: Path, *params: str, name: str = "replay") -> Any:
    """Start the replay node (``python -m exo_nodes.nodes.replay``) on ``bag`` with ``-p`` parameters."""
    args = ["-p", f"bag:={bag}"]
    for p in params:
        args += ["-p", p]
    return processes.node("replay", *args, "-r", f"__node:={name}", name=name)


_clients: dict[tuple[int, str], Any] = {}


def client(node: Any, srv_type: Any, service: str) -> Any:
    """A client of ``service`` whose server has been discovered (made once per node)."""
    key = (id(node), service)
    if key not in _clients:
        c = node.create_client(srv_type, service)
        assert c.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT), f"no service {service}"
        _clients[key] = c
    return _clients[key]


def call(node: Any, srv_type: Any, service: str, request: Any = None) -> Any:
    request = request if request is not None else srv_type.Request()
    future = client(node, srv_type, service).call_async(request)
    wait_for(future.done, DISCOVERY_TIMEOUT, f"a reply from {service}")
    return future.result()


def subscribe(node: Any, msg_type: Any, topic: str, qos: QoSProfile) -> Inbox:
    inbox = Inbox()
    sub = node.create_subscription(msg_type, topic, inbox, qos, raw=True)
    wait_for_match(sub)
    return inbox


def exited(proc: Any, timeout: float = EXIT_TIMEOUT) -> int:
    rc: int = proc.popen.wait(timeout)
    return rc


def on_wire(data: bytes) -> bytes:
    """The recorded bytes as a raw subscription receives them: padded with zeros to a multiple of 4."""
    return data + b"\0" * (-len(data) % 4)


def recorded(bag: Path, **kw: Any) -> dict[str, list[bytes]]:
    """Each topic's messages in the bag, in order, as they arrive on the wire."""
    out: dict[str, list[bytes]] = {}
    for m in open_bag(bag, **kw).messages():
        out.setdefault(m.topic, []).append(on_wire(m.data))
    return out


def test_every_message_arrives_byte_identical_in_order_with_the_recorded_qos(ros, processes: Processes,
                                                                            walk_bag: Path) -> None:
    node = ros.node("replay_listener")
    proc = replay(processes, walk_bag, "start_paused:=true")
    inboxes = {"/exo/joint_states": subscribe(node, JointState, "/exo/joint_states", RELIABLE),
               "/exo/mode": subscribe(node, String, "/exo/mode", LATCHED_SUB),
               "/exo/note": subscribe(node, String, "/exo/note", RELIABLE)}
    qos = {t: node.get_publishers_info_by_topic(t)[0].qos_profile for t in inboxes}
    assert qos["/exo/mode"].durability == DurabilityPolicy.TRANSIENT_LOCAL  # latched stays latched
    assert qos["/exo/mode"].reliability == ReliabilityPolicy.RELIABLE
    assert qos["/exo/joint_states"].durability == DurabilityPolicy.VOLATILE
    assert call(node, Trigger, "/replay/is_paused").success
    resumed = call(node, Trigger, "/replay/resume")
    assert resumed.success and resumed.message == "playing"
    expected = recorded(walk_bag)
    for topic, inbox in inboxes.items():
        got = inbox.wait(len(expected[topic]), timeout=EXIT_TIMEOUT, what=f"messages on {topic}")
        assert got == expected[topic], topic  # same bytes, same order, nothing lost or added
    assert exited(proc) == 0, proc.stderr()
    assert "106 messages published; lateness over 106 timed publishes: p50" in proc.stderr()


def test_a_latched_topic_reaches_a_late_joiner(ros, processes: Processes, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "latched", {
        "/mode": ("std_msgs/msg/String", LATCHED, [(0, text("standing"))]),
        "/tick": ("std_msgs/msg/String", None, [(50 * i, text(f"t{i}")) for i in range(200)])})
    node = ros.node("late_joiner")
    proc = replay(processes, bag)
    ticks = subscribe(node, String, "/tick", RELIABLE)
    ticks.wait(1, timeout=EXIT_TIMEOUT, what="a tick")  # playback is past /mode's only message
    late = Inbox()
    node.create_subscription(String, "/mode", late, LATCHED_SUB, raw=True)
    assert late.wait(1, timeout=DISCOVERY_TIMEOUT, what="the latched message") == [on_wire(text("standing"))]
    report = stop(proc)
    assert report.clean, str(report)


@pytest.mark.parametrize("path", [FIXTURE, FIXTURE / "cdr_test_0.mcap"], ids=["directory", "bare_mcap"])
def test_the_real_rosbag2_fixture_replays(ros, processes: Processes, path: Path) -> None:
    from test_msgs.msg import Arrays, BasicTypes

    node = ros.node("fixture_listener")
    proc = replay(processes, path, "start_paused:=true", "progress:=always")
    arrays = subscribe(node, Arrays, "/array_topic", LATCHED_SUB)
    basics = subscribe(node, BasicTypes, "/test_topic", LATCHED_SUB)
    assert call(node, Trigger, "/replay/toggle_paused").message == "playing"
    expected = recorded(FIXTURE)
    assert arrays.wait(4, timeout=EXIT_TIMEOUT) == expected["/array_topic"]
    assert basics.wait(3, timeout=EXIT_TIMEOUT) == expected["/test_topic"]
    assert exited(proc) == 0, proc.stderr()
    assert "[DONE]  Bag Time 15864064" in proc.stderr() and "Published 7" in proc.stderr()  # progress line


def set_rate(node: Any, service: str, rate: Any) -> Any:
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(rate))
    request = SetParameters.Request(parameters=[ParameterMsg(name="rate", value=value)])
    return call(node, SetParameters, service, request).results[0]


def test_pause_resume_play_next_and_rate_services(ros, processes: Processes, tmp_path: Path) -> None:
    """The controls, with a QoS override making /tick lossless (reliable KEEP_ALL) at any rate."""
    bag = write_bag(tmp_path / "ticks", {
        "/tick": ("std_msgs/msg/String", None, [(10 * i, text(f"t{i}")) for i in range(500)])})
    overrides = tmp_path / "qos.yaml"
    overrides.write_text("/tick:\n  history: keep_all\n  reliability: reliable\n")
    node = ros.node("controller")
    proc = replay(processes, bag, "start_paused:=true", f"qos_profile_overrides_path:={overrides}",
                  name="player")
    ticks = subscribe(node, String, "/tick", LOSSLESS)
    for srv_type, service in ((Trigger, "pause"), (Trigger, "resume"), (Trigger, "play_next"),
                              (SetParameters, "set_parameters"), (GetParameters, "get_parameters")):
        client(node, srv_type, f"/player/{service}")  # discovered before the clock runs
    assert call(node, Trigger, "/player/pause").success is False  # already paused
    steps = [call(node, Trigger, "/player/play_next") for _ in range(3)]
    assert [s.success for s in steps] == [True] * 3
    assert [s.message for s in steps] == [f"/tick at {T0 + 10 * i * MS}" for i in range(3)]
    assert ticks.wait(3) == [on_wire(text(f"t{i}")) for i in range(3)]
    refused = set_rate(node, "/player/set_parameters", 0.0)
    assert not refused.successful and "rate" in refused.reason
    assert call(node, Trigger, "/player/resume").success  # at rate 1: 5 s of bag left
    assert call(node, Trigger, "/player/play_next").success is False  # only while paused
    assert set_rate(node, "/player/set_parameters", 4.0).successful  # while playing
    got = call(node, GetParameters, "/player/get_parameters", GetParameters.Request(names=["rate"]))
    assert got.values[0].double_value == 4.0
    loop = ParameterMsg(name="loop", value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True))
    refused = call(node, SetParameters, "/player/set_parameters", SetParameters.Request(parameters=[loop]))
    assert not refused.results[0].successful and "read-only" in refused.results[0].reason  # start-up only
    assert ticks.wait(500, timeout=EXIT_TIMEOUT) == [on_wire(text(f"t{i}")) for i in range(500)]
    assert exited(proc) == 0, proc.stderr()
    assert "500 messages published; lateness over 497 timed publishes" in proc.stderr()


CLOCK_WATCHER = '''
import sys, threading
import rclpy
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

rclpy.init()
node = Node("clock_watcher", parameter_overrides=[Parameter("use_sim_time", value=True)])
out = node.create_publisher(String, "watcher/report", 100)
state = {"ticks": 0, "ticks_at_jump": None, "last": None}

def report(text):
    out.publish(String(data=text))

def on_jump(jump):
    state["ticks_at_jump"] = state["ticks"]
    report(f"jump {jump.clock_change.name} {jump.delta.nanoseconds} now {node.get_clock().now().nanoseconds}")

def on_tick():  # a timer on ROS time: after a backward jump it fires again one period after the new now
    state["ticks"] += 1
    now = node.get_clock().now().nanoseconds
    if state["ticks_at_jump"] is not None and state["ticks"] == state["ticks_at_jump"] + 2:
        report(f"timer after jump {now}")
    state["last"] = now

handle = node.get_clock().create_jump_callback(
    JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1), on_clock_change=False),
    post_callback=on_jump)
node.create_timer(0.02, on_tick)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
node.destroy_node()
rclpy.try_shutdown()
'''


def test_clock_follows_the_bag_and_goes_back_at_each_loop(ros, processes: Processes, tmp_path: Path) -> None:
    """--clock with --loop: /clock runs from the window start to its last message, then jumps back.

    A use_sim_time node in a third process sees its clock go back (rclpy calls a jump callback with a negative
    delta and ROS time change), and a timer on ROS time keeps firing after the jump.
    """
    from rosgraph_msgs.msg import Clock

    bag = write_bag(tmp_path / "short", {
        "/tick": ("std_msgs/msg/String", None, [(100 * i, text(f"t{i}")) for i in range(6)])})
    script = tmp_path / "clock_watcher.py"
    script.write_text(CLOCK_WATCHER)
    node = ros.node("clock_listener")
    reports = Inbox()
    report_sub = node.create_subscription(String, "watcher/report", reports, RELIABLE)
    watcher = processes.script(script, name="clock_watcher")
    clocks = Inbox()
    clock_sub = node.create_subscription(Clock, "/clock", clocks, QoSProfile(depth=100,
                                         reliability=ReliabilityPolicy.BEST_EFFORT))
    proc = replay(processes, bag, "loop:=true", "clock:=50.0", "start_paused:=true")
    wait_for_match(clock_sub)
    wait_for_match(report_sub)
    wait_for(lambda: node.count_subscribers("/clock") >= 2, DISCOVERY_TIMEOUT, "the watcher on /clock")
    paused = clocks.wait(3)
    assert {m.clock.sec * 10**9 + m.clock.nanosec for m in paused} == {T0}  # paused: bag time stands still
    call(node, Trigger, "/replay/resume")
    wait_for(lambda: any(m.data.startswith("timer after jump") for m in reports.messages), EXIT_TIMEOUT,
             "the watcher's timer after a jump")
    report = stop(proc)
    assert report.clean, str(report)
    times = [m.clock.sec * 10**9 + m.clock.nanosec for m in clocks.messages]
    assert all(T0 <= t <= T0 + 520 * MS for t in times)  # never past the last message (+ one clock period)
    backs = [i for i in range(1, len(times)) if times[i] < times[i - 1]]
    assert backs and all(times[i] < T0 + 100 * MS for i in backs)  # back to (near) the window start
    jump = next(m.data for m in reports.messages if m.data.startswith("jump "))
    change, delta, _, now = jump.split()[1:]
    assert change == "ROS_TIME_NO_CHANGE" and int(delta) < 0 and T0 <= int(now) < T0 + 100 * MS
    after = next(m.data for m in reports.messages if m.data.startswith("timer after jump"))
    assert T0 <= int(after.split()[-1]) < T0 + 500 * MS
    assert stop(watcher).returncode == 0


def killed_bag(tmp_path: Path) -> tuple[Path, int]:
    """A bag whose writer was killed: no summary, a cut last chunk (and the metadata.yaml of a finished bag
    removed, as a killed recorder leaves none)."""
    path = write_bag(tmp_path / "killed", {
        "/tick": ("std_msgs/msg/String", None, [(10 * i, text(f"t{i:03d}")) for i in range(300)])})
    mcap = path / "killed_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])
    (path / "metadata.yaml").unlink()
    return path, 300


def cli(processes: Processes, *args: str, name: str = "exo") -> Any:
    from _harness import start_process

    argv = [sys.executable, "-m", "exo_cli.main", *args]
    return processes.add(start_process(argv, name, processes.log_dir))


def test_a_truncated_bag_is_refused_or_played_in_part(ros, processes: Processes, tmp_path: Path) -> None:
    bag, total = killed_bag(tmp_path)
    refused = cli(processes, "replay", str(bag), name="refused")
    assert exited(refused) == 2
    line = refused.stderr().strip()
    assert "\n" not in line and "truncated" in line and f"exo bag recover {bag}" in line, line
    node = ros.node("truncated_listener")
    proc = cli(processes, "replay", str(bag), "--allow-truncated", "--start-paused", "--rate", "2",
               name="allowed")
    ticks = subscribe(node, String, "/tick", RELIABLE)
    call(node, Trigger, "/replay/resume")
    assert exited(proc) == 0, proc.stderr()
    readable = recorded(bag, allow_truncated=True)["/tick"]
    assert 0 < len(readable) < total
    assert ticks.wait(len(readable), timeout=EXIT_TIMEOUT) == readable


def fake_type_bag(tmp_path: Path) -> Path:
    from exo_core.bag.msgdefs import MessageDefinition

    path = tmp_path / "foreign"
    d = MessageDefinition("nonexistent_msgs/msg/Gizmo", "ros2msg", "int32 x\n", "", (), ())
    with BagWriter(path) as w:
        w.add_topic("/gizmo", "nonexistent_msgs/msg/Gizmo", definition=d)
        w.add_topic("/tick", "std_msgs/msg/String")
        w.write("/gizmo", serialize("nonexistent_msgs/msg/Gizmo", {"x": 3}, definition=d), T0)
        w.write("/tick", text("t"), T0 + MS)
    return path


BAD_INPUTS: dict[str, tuple[Callable[[Path], list[str]], str]] = {
    "missing bag": (lambda p: ["replay", str(p / "nope")], "does not exist"),
    "not a bag": (lambda p: ["replay", str(p / "not.mcap")], "not an MCAP file (bad magic at byte 0)"),
    "unknown type": (lambda p: ["replay", str(p / "foreign")],
                     "/gizmo: message package 'nonexistent_msgs' (type nonexistent_msgs/msg/Gizmo) is not "
                     "installed; install it with `pip install ros-jazzy-nonexistent-msgs`"),
    "bad regex": (lambda p: ["replay", str(p / "foreign"), "--regex", "*"], "is not a regular expression"),
    "bad remap": (lambda p: ["replay", str(p / "foreign"), "--remap", "/a"], "remap rule '/a'"),
    "bad rate": (lambda p: ["replay", str(p / "foreign"), "--rate", "-1"], "argument -r/--rate"),
    "bad overrides": (lambda p: ["replay", str(p / "foreign"), "--qos-profile-overrides-path",
                                 str(p / "q.yaml")], "QoS override file"),
    "corrupt info": (lambda p: ["bag", "info", str(p / "not.mcap")], "not.mcap: not an MCAP file"),
    "corrupt recover": (lambda p: ["bag", "recover", str(p / "not.mcap")], "not.mcap: not an MCAP file"),
}


@pytest.fixture
def bad_files(tmp_path: Path) -> Path:
    (tmp_path / "not.mcap").write_bytes(b"PK\x03\x04 a zip file, not an MCAP file")
    (tmp_path / "q.yaml").write_text("/tick:\n  reliability: often\n")
    fake_type_bag(tmp_path)
    return tmp_path


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_is_one_line_and_exit_2(processes: Processes, bad_files: Path, case: str) -> None:
    argv, message = BAD_INPUTS[case]
    proc = cli(processes, *argv(bad_files), name=case.replace(" ", "_"))
    assert exited(proc) == 2
    err = proc.stderr().strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err and message in err, err


@pytest.mark.parametrize(("params", "message"), [
    (["topics:=/a"], "topics must be a list of strings"),
    (["rate:=0.0"], "rate must be in (0, inf)"),
    (["progress:=sometimes"], "progress must be one of: auto, always, never"),
])
def test_bad_node_parameters_are_one_line_and_exit_2(processes: Processes, walk_bag: Path, params: list[str],
                                                     message: str) -> None:
    proc = replay(processes, walk_bag, *params)
    assert exited(proc) == 2
    err = proc.stderr().strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_skip_unknown_types_plays_the_rest(ros, processes: Processes, tmp_path: Path) -> None:
    bag = fake_type_bag(tmp_path)
    node = ros.node("skip_listener")
    proc = replay(processes, bag, "skip_unknown_types:=true", "start_paused:=true")
    ticks = subscribe(node, String, "/tick", RELIABLE)
    call(node, Trigger, "/replay/resume")
    assert ticks.wait(1, timeout=EXIT_TIMEOUT) == [on_wire(text("t"))]
    assert exited(proc) == 0
    assert "skipped /gizmo: message package 'nonexistent_msgs'" in proc.stderr()


def test_sigint_while_looping_stops_cleanly_with_the_statistics(ros, processes: Processes,
                                                               walk_bag: Path) -> None:
    node = ros.node("loop_listener")
    proc = replay(processes, walk_bag, "loop:=true", "topics:=['/exo/note']",
                  "remap:=['/exo/note:=/renamed']")
    notes = subscribe(node, String, "/renamed", RELIABLE)
    notes.wait(6, timeout=EXIT_TIMEOUT)  # into the second pass
    report = stop(proc, signal.SIGINT)
    assert report.clean, str(report)
    assert "messages published; lateness over" in report.stderr


def test_ros2_run_takes_the_bag_and_ros2_bag_plays_options(ros, processes: Processes, walk_bag: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """``ros2 run exo_nodes replay BAG --rate 4 --topics /exo/note`` (the installed launcher, as ros2 run
    starts it) plays the bag as ``ros2 bag play`` would: the positional BAG and the options become the
    node's parameters; ``--help`` lists them, a bad value is one line and exit 2."""
    from _harness import find_executable, start_process

    from exo_nodes.runtime import registry

    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)  # `ros2 run`'s lookup of the installed launcher
    exe = str(find_executable(registry.PACKAGE, "replay"))
    argv = [exe, str(walk_bag), "--rate", "4", "--topics", "/exo/note", "--start-paused",
            "--ros-args", "-r", "__node:=ros2_run_replay"]
    proc = processes.add(start_process(argv, "ros2_run_replay", processes.log_dir))
    node = ros.node("ros2_run_listener")
    notes = subscribe(node, String, "/exo/note", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    assert call(node, Trigger, "/ros2_run_replay/toggle_paused").message == "playing"
    assert notes.wait(5, timeout=EXIT_TIMEOUT) == [on_wire(text(f"note {i}")) for i in range(5)]
    assert exited(proc) == 0, proc.stderr()
    assert "5 messages published" in proc.stderr()  # only /exo/note
    helped = processes.add(start_process([exe, "--help"], "replay_help", processes.log_dir))
    assert exited(helped) == 0 and "--rate" in helped.stdout() and "--topics" in helped.stdout()
    bad = processes.add(start_process([exe, str(walk_bag), "--rate", "0"], "replay_bad",
                                      processes.log_dir))
    assert exited(bad) == 2
    err = bad.stderr().strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err and "--rate" in err, err
