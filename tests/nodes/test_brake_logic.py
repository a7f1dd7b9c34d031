"""The brake_logic node in its own process over real DDS: walking, signals, latching, lifecycle, faults."""

from __future__ import annotations

import math
import re
import signal
import sys
from pathlib import Path

import pytest
from _brake_client import BrakeClient
from _harness import DISCOVERY_TIMEOUT, Processes, stop, wait_for
from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.lifecycle import TransitionCallbackReturn

from exo_core.brake.machine import Brake, Phase
from exo_core.brake.scenario import load_scenario
from exo_core.common.types import Leg
from exo_nodes.interfaces import brake as bi
from exo_nodes.runtime.scenario_runner import run_dds

ROOT = Path(__file__).resolve().parents[2]
LOCKED, UNLOCKED = Brake.LOCKED, Brake.UNLOCKED
SINGLE_LEFT = {Leg.LEFT: 700.0, Leg.RIGHT: 0.0}  # left single support: the right (swing) knee may be free


def is_event(kind: str, fault: str | None = None):
    return lambda v: v["kind"] == kind and (fault is None or v["fault"] == fault)


def change_state(client: BrakeClient, transition: int) -> None:
    srv = client.node.create_client(ChangeState, "/brake_logic/change_state")
    assert srv.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
    future = srv.call_async(ChangeState.Request(transition=Transition(id=transition)))
    wait_for(future.done, DISCOVERY_TIMEOUT, f"transition {transition}")
    assert future.result().success


def left_single_support(ros, processes: Processes, *args: str, via: str = "module",
                        name: str = "brake_logic") -> tuple[BrakeClient, object]:
    """A node fed left single support (after its start-up recovery: right knee free), and the client."""
    client = BrakeClient(ros, f"client_of_{name}")
    client.loads = dict(SINGLE_LEFT)
    proc = processes.node("brake_logic", "-p", "autostart:=true", *args, via=via, name=name)
    return client, proc


def test_follows_a_walking_scenario_as_the_core_does(tmp_path: Path, ros_domain: int) -> None:
    result, = run_dds([load_scenario(ROOT / "scenarios" / "walk_100.yaml")], log_dir=tmp_path, retries=2)
    if not result.passed and result.runner_late:  # as in test_scenarios_dds.py
        pytest.skip(f"inconclusive, this machine is too busy: {result.disturbance}\n{result.report()}")
    assert result.passed, result.report()
    # the same events, in the same order, as the pure core on the same messages (after the start-up)
    pure = [(e.kind, e.leg, e.fault) for o in result.pure.observations for e in o.events if e.time > 0]
    # the pure run stops at the scenario's end; the DDS run records TAIL (= stale_timeout) longer, where a
    # staleness fault of the now silent feet is due and may or may not arrive before the recording stops
    horizon = result.scenario.end + result.scenario.config.stale_timeout / 2
    dds = [(e.kind, e.leg, e.fault) for o in result.observations if o.t < horizon for e in o.events]
    assert dds == pure
    assert result.exits == (("SIGINT", 0, True),)
    assert max(result.command_latencies) < 0.05, result.report()


@pytest.mark.parametrize("sig, via", [(signal.SIGINT, "module"), (signal.SIGTERM, "launcher"),
                                      (signal.SIGTERM, "cli")],
                         ids=["SIGINT-module", "SIGTERM-ros2-run-launcher", "SIGTERM-exo-run"])
def test_signal_publishes_both_locked_then_exits_0(ros, processes: Processes, monkeypatch: pytest.MonkeyPatch,
                                                   sig: signal.Signals, via: str) -> None:
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)  # `ros2 run`'s lookup, for via="launcher"
    client, proc = left_single_support(ros, processes, via=via)
    with client.feeding():
        client.ready(proc)
        client.wait_commands(LOCKED, UNLOCKED, Phase.LEFT_STANCE)
        before = {leg: len(client.brakes[leg].messages) for leg in Leg}
        report = stop(proc, sig)
        assert report.clean and report.signals == [sig.name], str(report)
        final = {leg: bi.brake_of(client.brakes[leg].wait(before[leg] + 1)[-1]) for leg in Leg}
    assert final == {Leg.LEFT: LOCKED, Leg.RIGHT: LOCKED}  # sent after the signal, before the exit
    assert client.phase.messages[-1].data == Phase.SAFE.value
    _, status = client.wait_status(bi.SUMMARY, lambda v: v["lifecycle"] == f"stopping ({sig.name})")
    assert bi.status_values(status)["right"] == "locked"


def test_late_joiner_gets_the_latched_state(ros, processes: Processes) -> None:
    client, proc = left_single_support(ros, processes)
    with client.feeding():
        client.ready(proc)
        client.wait_commands(LOCKED, UNLOCKED, Phase.LEFT_STANCE)
        late = BrakeClient(ros, "late_joiner")
        late.ready(proc, inputs=False)
        assert late.commands() == (LOCKED, UNLOCKED, Phase.LEFT_STANCE)
        assert [len(late.brakes[leg].messages) for leg in Leg] == [1, 1]  # the latched sample, nothing older


def test_restart_mid_single_support_locks_until_a_consistent_pattern(ros, processes: Processes) -> None:
    client, first = left_single_support(ros, processes)
    with client.feeding():
        client.ready(first)
        client.wait_commands(LOCKED, UNLOCKED, Phase.LEFT_STANCE)
        n = len(client.brakes[Leg.RIGHT].messages)
        assert stop(first, signal.SIGTERM).clean
        assert bi.brake_of(client.brakes[Leg.RIGHT].wait(n + 1)[-1]) is LOCKED  # the dying node's last word
        k = len(client.diagnostics.messages)
        second = processes.node("brake_logic", "-p", "autostart:=true", name="brake_logic_again")
        # the new node's first (latched) command is both locked; the right knee is free again only with the
        # recovery, in the same step, and only after the restart and stale faults of a node without data
        client.wait_commands(LOCKED, UNLOCKED, Phase.LEFT_STANCE)
        new_right = [bi.brake_of(m) for m in client.brakes[Leg.RIGHT].messages[n + 1:]]
        assert new_right == [LOCKED, UNLOCKED], new_right
        i, unlock = client.wait_status(bi.EVENT, is_event("unlock"), after=k)
        recovered = next(s for s in client.diagnostics.messages[i].status
                         if bi.status_values(s)["kind"] == "recovered")
        assert bi.status_values(recovered)["count.restart"] == "1"
        assert re.search(r"fail-safe left after .*restart", recovered.message), recovered.message
        assert bi.status_values(unlock)["leg"] == "right"
        assert stop(second).clean


def test_lifecycle_states_other_than_active_command_both_locked(ros, processes: Processes) -> None:
    client = BrakeClient(ros)
    client.loads = dict(SINGLE_LEFT)
    proc = processes.node("brake_logic")  # no autostart: unconfigured
    with client.feeding():
        client.ready(proc, inputs=False)
        assert client.commands() == (LOCKED, LOCKED, Phase.SAFE)
        change_state(client, Transition.TRANSITION_CONFIGURE)
        client.ready(proc)  # inactive, subscribed, fed: input ignored; two summaries later still locked
        i, _ = client.wait_status(bi.SUMMARY, lambda v: v["lifecycle"] == "inactive")
        client.wait_status(bi.SUMMARY, lambda v: v["lifecycle"] == "inactive", after=i + 1)
        assert client.commands() == (LOCKED, LOCKED, Phase.SAFE)
        assert all(m.data for leg in Leg for m in client.brakes[leg].messages)  # never unlocked so far
        for _ in (1, 2):  # activation = a restart: safe until recovery_time of a consistent pattern
            k = len(client.diagnostics.messages)
            change_state(client, Transition.TRANSITION_ACTIVATE)
            client.wait_status(bi.EVENT, is_event("fault", "restart"), after=k)
            client.wait_commands(LOCKED, UNLOCKED, Phase.LEFT_STANCE)
            i, _ = client.wait_status(bi.EVENT, is_event("unlock"), after=k)
            step = client.diagnostics.messages[i].status
            assert any(bi.status_values(s)["kind"] == "recovered" for s in step)
            change_state(client, Transition.TRANSITION_DEACTIVATE)
            client.wait_commands(LOCKED, LOCKED, Phase.SAFE)
        change_state(client, Transition.TRANSITION_CLEANUP)  # unconfigured again
        client.wait_status(bi.SUMMARY, lambda v: v["lifecycle"] == "unconfigured")
        assert client.commands() == (LOCKED, LOCKED, Phase.SAFE)
    assert stop(proc).clean


@pytest.mark.parametrize("override, sentence", [
    ("load_off:=150.0", "load_off must be below load_on (100 N) for the hysteresis, got 150 N."),
    ("debounce:=-1.0", "debounce must be in [0, 0.2] s, got -1.0."),
    ("load_on:=heavy", "load_on must be a number ((0, 5000] N), got 'heavy'."),
])
def test_bad_parameter_is_one_line_and_exit_2(processes: Processes, override: str, sentence: str) -> None:
    proc = processes.node("brake_logic", "-p", "autostart:=true", "-p", override, name="bad_parameter")
    assert proc.popen.wait(DISCOVERY_TIMEOUT) == 2
    err = proc.stderr()
    lines = err.strip().splitlines()
    assert lines == [f"brake_logic: error: {sentence}"], err  # the node, not the path of its module


def test_nan_load_is_a_fault_on_diagnostics(ros, processes: Processes) -> None:
    client = BrakeClient(ros)  # standing: both feet loaded
    proc = processes.node("brake_logic", "-p", "autostart:=true")
    with client.feeding():
        client.ready(proc)
        client.wait_commands(LOCKED, LOCKED, Phase.DOUBLE_SUPPORT)
        k = len(client.diagnostics.messages)
        client.injected.append((Leg.LEFT, math.nan))
        _, status = client.wait_status(bi.EVENT, is_event("fault", "non_finite"), after=k)
        values = bi.status_values(status)
        assert status.level == DiagnosticStatus.ERROR and status.message == "left foot: load is nan."
        assert status.hardware_id == bi.HARDWARE_ID
        assert {k: values[k] for k in ("leg", "phase", "left", "right", "count.non_finite")} == {
            "leg": "left", "phase": "safe", "left": "locked", "right": "locked", "count.non_finite": "1"}
        client.wait_commands(LOCKED, LOCKED, Phase.DOUBLE_SUPPORT)  # recovers on the valid samples
        # /rosout too, with the reason: the fault at ERROR, the recovery at WARN
        proc.wait_for_output("fault at", timeout=10.0)
        proc.wait_for_output("recovered at", timeout=10.0)
    err = proc.stderr()
    assert any("[ERROR]" in line and "fault at" in line and "left foot: load is nan." in line
               for line in err.splitlines()), err
    assert any("[WARN]" in line and "recovered at" in line for line in err.splitlines()), err
    assert stop(proc).clean


@pytest.mark.parametrize("frozen, named", [(False, "a zero or unset stamp?"), (True, "frozen")])
def test_a_zero_or_frozen_stamp_is_named_and_counted(ros, processes: Processes, frozen: bool,
                                                      named: str) -> None:
    """A foot publisher that leaves header.stamp at zero, or repeats one stamp: its samples are stale on
    arrival, rejected with that said (not "no valid contact data" while 200 Hz input arrives), counted."""
    import time

    client = BrakeClient(ros)
    proc = processes.node("brake_logic", "-p", "autostart:=true")
    with client.feeding():
        client.ready(proc)
        client.wait_commands(LOCKED, LOCKED, Phase.DOUBLE_SUPPORT)
        k = len(client.diagnostics.messages)
        client.stamps[Leg.LEFT] = time.time_ns() if frozen else 0
        _, status = client.wait_status(bi.EVENT, is_event("fault", "stale"), after=k)
        assert status.message.startswith("left foot: sample stamped ") and named in status.message, \
            status.message
        client.wait_status(bi.SUMMARY, lambda v: int(v["rejected_samples"]) >= 10, after=k)
        assert client.commands()[:2] == (LOCKED, LOCKED)  # contact unknown: both knees stay locked
    assert stop(proc).clean


def test_brake_commands_go_out_first_phase_and_events_reported_after_in_order(
        ros_domain: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """In-process, not spun (the report timer never fires by itself): what each step publishes at once and
    what it leaves to the report, and that a transition flushes the pending reports in order."""
    import rclpy
    import rclpy.node

    from exo_nodes.nodes import brake_logic
    from exo_nodes.nodes.brake_logic import BrakeLogic

    context = rclpy.Context()
    # a name of its own: this node stays in the graph of the test process after destroy_node, try_shutdown
    # and context.destroy (seen with rmw_fastrtps), and a second "brake_logic" there made the by-name graph
    # queries of the doc check that runs next read this node instead of the live one (a CI failure)
    rclpy.init(args=["--ros-args", "-r", "__node:=brake_logic_in_process"], context=context)
    monkeypatch.setattr(rclpy.node, "get_default_context", lambda: context)  # BrakeLogic() takes none
    node = BrakeLogic()
    monkeypatch.setattr(brake_logic, "REPORT_LATE", math.inf)  # a host stall between two calls: not overdue
    try:
        sent: list[tuple[str, object]] = []
        for leg, pub in node.brakes.items():
            monkeypatch.setattr(pub, "publish", lambda m, leg=leg: sent.append((leg.value, m.data)))
        monkeypatch.setattr(node.phase, "publish", lambda m: sent.append(("phase", m.data)))
        monkeypatch.setattr(node.diagnostics, "publish", lambda m: sent.append(("diagnostics", (
            bi.stamp_ns(m.header.stamp), [bi.status_values(s).get("kind") for s in m.status]))))
        node.set_parameters([rclpy.parameter.Parameter(k, value=0.0)
                             for k in ("debounce", "min_swing_time", "recovery_time")])
        for step in (node.trigger_configure, node.trigger_activate):
            assert step() == TransitionCallbackReturn.SUCCESS
        t0 = node.base.origin_ns
        clock = iter(range(t0 + 5_000_000, t0 + 100_000_000, 5_000_000))  # the node clock, 5 ms a step
        monkeypatch.setattr(node, "clock_ns", lambda: next(clock))

        def wrench(leg: Leg, load: float) -> list[tuple[str, object]]:
            n = len(sent)
            node.on_wrench(leg, bi.wrench_msg(load, node.clock_ns(), "foot"))  # stamped 5 ms before receipt
            return sent[n:]

        assert wrench(Leg.LEFT, 800.0) == []
        assert wrench(Leg.RIGHT, 800.0) == []  # recovered: double support (a phase change, pending)
        assert [p for p in node.pending if isinstance(p, Phase)] == [Phase.DOUBLE_SUPPORT]
        assert not node.reporter.is_canceled()  # the one-shot report is due
        node.report()
        assert sent[-2:] == [("phase", "double_support"), ("diagnostics", (t0 + 20_000_000, ["recovered"]))]
        assert node.reporter.is_canceled() and node.pending == []
        # left foot off: the left knee is unlocked at once, the phase and the events only with the report
        assert wrench(Leg.LEFT, 10.0) == [("left", False)]
        n = len(sent)
        node.report()
        assert sent[n:] == [("phase", "right_stance"),
                            ("diagnostics", (t0 + 30_000_000, ["liftoff", "unlock"]))]
        # left foot on again, then a deactivation before the report: the brakes of both at once, and the
        # phase and events of the step before the fail-safe phase; leaving active republishes both brakes
        assert wrench(Leg.LEFT, 800.0) == [("left", True)]
        n = len(sent)
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert sent[n:] == [("left", True), ("right", True), ("phase", "double_support"),
                            ("diagnostics", (t0 + 40_000_000, ["touchdown", "lock"])), ("phase", "safe")]
        # a flood keeps the report timer waiting behind the messages: reports found more than REPORT_LATE
        # overdue go out with the next message, after that message's brake commands
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert wrench(Leg.LEFT, 800.0) == [] and wrench(Leg.RIGHT, 800.0) == []  # recovered (pending)
        monkeypatch.setattr(brake_logic, "REPORT_LATE", 0.0)
        out = wrench(Leg.LEFT, 10.0)
        assert [(what, v if what != "diagnostics" else v[1]) for what, v in out] == [
            ("left", False), ("phase", "double_support"), ("diagnostics", ["recovered"]),
            ("phase", "right_stance")]
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        context.destroy()


def test_every_reading_is_acknowledged_after_its_commands(
        ros_domain: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """In-process, not spun: ``exo/brake_ack`` goes out for every foot-load (and, with ``predictive``,
    encoder) message handled, with that message's frame_id and stamp, after the brake commands of its step
    and with the commands in force; a rejected message is handled too (its fault locks both); nothing
    outside ``active``."""
    import rclpy
    import rclpy.node

    from exo_core.brake.machine import JointSample
    from exo_nodes.nodes.brake_logic import BrakeLogic

    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "-r", "__node:=brake_logic_ack_in_process"], context=context)
    monkeypatch.setattr(rclpy.node, "get_default_context", lambda: context)
    node = BrakeLogic()
    try:
        sent: list[tuple[str, object]] = []
        for leg, pub in node.brakes.items():
            monkeypatch.setattr(pub, "publish", lambda m, leg=leg: sent.append((leg.value, m.data)))
        monkeypatch.setattr(node.ack, "publish", lambda m: sent.append(("ack", bi.ack_of(m))))
        node.set_parameters([rclpy.parameter.Parameter(k, value=0.0)
                             for k in ("debounce", "min_swing_time", "recovery_time")])
        for step in (node.trigger_configure, node.trigger_activate):
            assert step() == TransitionCallbackReturn.SUCCESS
        t0 = node.base.origin_ns
        monkeypatch.setattr(node, "clock_ns", lambda: t0 + 50_000_000)

        def wrench(leg: Leg, load: float, ms: int) -> list[tuple[str, object]]:
            n = len(sent)
            node.on_wrench(leg, bi.wrench_msg(load, t0 + ms * 1_000_000, f"{leg.value}_foot"))
            return sent[n:]

        def ack(origin: str, ms: int, left: bool, right: bool) -> tuple[str, object]:
            return "ack", (origin, t0 + ms * 1_000_000, {Leg.LEFT: left, Leg.RIGHT: right})

        assert wrench(Leg.LEFT, 800.0, 1) == [ack("left_foot", 1, True, True)]
        assert wrench(Leg.RIGHT, 800.0, 1) == [ack("right_foot", 1, True, True)]
        assert wrench(Leg.LEFT, 10.0, 2) == [("left", False), ack("left_foot", 2, False, True)]  # after
        assert wrench(Leg.RIGHT, 800.0, 3) == [ack("right_foot", 3, False, True)]
        # an older stamp: a fault for the core (both locked at once), acknowledged with its own stamp
        assert wrench(Leg.RIGHT, 800.0, 2) == [("left", True), ack("right_foot", 2, True, True)]
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        n = len(sent)
        node.on_wrench(Leg.LEFT, bi.wrench_msg(800.0, t0 + 4_000_000, "left_foot"))  # inactive: ignored
        assert [s for s in sent[n:] if s[0] == "ack"] == []
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        node.set_parameters([rclpy.parameter.Parameter("policy", value="predictive")])
        for step in (node.trigger_configure, node.trigger_activate):
            assert step() == TransitionCallbackReturn.SUCCESS
        assert node.policy.uses_joints and any(s.topic_name == "/" + bi.ENCODER_TOPIC for s in node.inputs)
        t0 = node.base.origin_ns
        n = len(sent)
        reading = JointSample(0.0, (0.1, 0.0), (0.2, -0.2))
        node.on_encoders(bi.encoder_msg(reading, "encoders", t0 + 5_000_000))
        assert sent[n:] == [ack("encoders", 5, True, True)]  # no plan yet: the policy holds both locked
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        context.destroy()


def test_a_parameter_file_applied_one_value_at_a_time_is_taken_whole(ros, processes: Processes) -> None:
    """``ros2 param load`` sends a dump's values in one SetParameters request, which rclpy applies one at a
    time: load_off 120 before load_on 150 (the dump's order) must not be judged against the old load_on
    100. Every value is range-checked when set; the cross-field rules when configure reads the set."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    proc = processes.node("brake_logic", "-r", "__node:=loaded")
    node = ros.node("param_loader")

    def call(srv, name, request):
        client = node.create_client(srv, f"/loaded/{name}")
        assert client.wait_for_service(timeout_sec=20.0)
        future = client.call_async(request)
        wait_for(future.done, 20.0, f"a reply from {name}")
        return future.result()

    def value(x: float) -> ParameterValue:
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=x)

    def set_values(**values: float) -> list[tuple[bool, str]]:
        msgs = [ParameterMsg(name=k, value=value(v)) for k, v in values.items()]
        request = SetParameters.Request(parameters=msgs)
        return [(r.successful, r.reason) for r in call(SetParameters, "set_parameters", request).results]

    assert set_values(load_off=120.0, load_on=150.0) == [(True, ""), (True, "")]
    got = call(GetParameters, "get_parameters", GetParameters.Request(names=["load_off", "load_on"])).values
    assert [v.double_value for v in got] == [120.0, 150.0]
    configure = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_CONFIGURE))
    assert call(ChangeState, "change_state", configure).success
    ok, reason = set_values(load_on=-5.0)[0]  # out of range: refused at once
    assert not ok and "load_on" in reason
    assert set_values(load_off=400.0) == [(True, "")]  # breaks load_off < load_on: said, used at configure
    proc.wait_for_output("the parameters as they stand cannot be configured: load_off must be below load_on")
    cleanup = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_CLEANUP))
    assert call(ChangeState, "change_state", cleanup).success
    assert not call(ChangeState, "change_state", configure).success  # the whole set is checked here
    assert stop(proc).clean
