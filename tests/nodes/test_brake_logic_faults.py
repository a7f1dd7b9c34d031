"""The brake_logic node under operator and program errors, over real DDS: invalid lifecycle requests from
every state while a knee is free, an exception in a callback, what every transition republishes, the
heartbeat.
Contract: msgs_doc/brake_logic.md ("Lifecycle and safety behaviour", "Publications")."""

from __future__ import annotations

import re
from pathlib import Path

from _brake_client import BrakeClient
from _harness import DISCOVERY_TIMEOUT, Inbox, Processes, stop, wait_for
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from std_msgs.msg import Bool

from exo_core.brake.machine import Brake, Phase
from exo_core.common.types import Leg
from exo_nodes.interfaces import brake as bi

LOCKED, UNLOCKED = Brake.LOCKED, Brake.UNLOCKED
SINGLE_LEFT = {Leg.LEFT: 700.0, Leg.RIGHT: 0.0}  # left single support: the right (swing) knee may be free
FAULTY = Path(__file__).with_name("_faulty_brake_node.py")
FAULT_LOAD = 4321.0  # _faulty_brake_node.FAULT_LOAD
# every transition id lifecycle_msgs defines, and a few it does not; labels of every kind
IDS = sorted({v for k, v in vars(Transition).items() if k.startswith("TRANSITION_")} | {9, 100, 255})
LABELS = ["configure", "cleanup", "activate", "deactivate", "shutdown", "create", "destroy",
          "unconfigured_shutdown", "no_such_transition"]
AVAILABLE = {  # the transitions of each primary state (by id and by label), as rcl_lifecycle defines them
    "unconfigured": {(1, "configure"), (5, "shutdown")},
    "inactive": {(2, "cleanup"), (3, "activate"), (6, "shutdown")},
    "active": {(4, "deactivate"), (7, "shutdown")},
    "finalized": set(),
}


class Lifecycle:
    """The node's change_state and get_state services, called from the test's ROS session."""

    def __init__(self, client: BrakeClient) -> None:
        self.change = client.node.create_client(ChangeState, "/brake_logic/change_state")
        self.get = client.node.create_client(GetState, "/brake_logic/get_state")
        assert self.change.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
        assert self.get.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)

    def request(self, transition_id: int = 0, label: str = "") -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id, label=label))
        future = self.change.call_async(request)
        wait_for(future.done, DISCOVERY_TIMEOUT, f"a reply to transition {transition_id} {label!r}")
        return bool(future.result().success)

    def state(self) -> str:
        future = self.get.call_async(GetState.Request())
        wait_for(future.done, DISCOVERY_TIMEOUT, "get_state")
        return str(future.result().current_state.label)

    def refuse_all_invalid(self, state: str) -> int:
        """Every unavailable transition (by id, then by label) is refused, the state stays; how many."""
        ids = {i for i, _ in AVAILABLE[state]}
        labels = {name for _, name in AVAILABLE[state]}
        sent = 0
        for i in IDS:
            if i not in ids:
                assert not self.request(i), f"transition id {i} in {state} was not refused"
                sent += 1
        for name in LABELS:
            if name not in labels:
                assert not self.request(label=name), f"transition {name!r} in {state} was not refused"
                sent += 1
        assert self.state() == state
        return sent


def test_every_invalid_transition_is_refused_from_every_state_while_a_knee_is_free(
        ros, processes: Processes) -> None:
    client = BrakeClient(ros)
    client.loads = dict(SINGLE_LEFT)
    proc = processes.node("brake_logic", "-p", "autostart:=true")
    with client.feeding():
        client.ready(proc)
        client.wait_commands(LOCKED, UNLOCKED, Phase.LEFT_STANCE)
        lifecycle = Lifecycle(client)
        seen = {leg: len(client.brakes[leg].messages) for leg in Leg}
        refused = lifecycle.refuse_all_invalid("active")
        assert proc.alive()
        # nothing changed, and input is still processed: the right foot's touchdown locks its knee
        assert {leg: len(client.brakes[leg].messages) for leg in Leg} == seen
        assert client.commands() == (LOCKED, UNLOCKED, Phase.LEFT_STANCE)
        client.loads[Leg.RIGHT] = 700.0
        client.wait_commands(LOCKED, LOCKED, Phase.DOUBLE_SUPPORT)
        for transition, state in ((Transition.TRANSITION_DEACTIVATE, "inactive"),
                                  (Transition.TRANSITION_CLEANUP, "unconfigured"),
                                  (Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, "finalized")):
            assert lifecycle.request(transition)
            refused += lifecycle.refuse_all_invalid(state)
            assert proc.alive() and client.commands() == (LOCKED, LOCKED, Phase.SAFE)
    report = stop(proc)
    assert report.clean, str(report)  # SIGINT in finalized: no "Shutdown transtion not possible" error
    errors = [line for line in report.stderr.splitlines() if "[ERROR]" in line]
    assert all("] fault at " in line or ": fault at " in line for line in errors), errors  # faults only
    warnings = re.findall(r"change_state refused: (.*)", report.stderr)
    assert len(warnings) == refused
    assert "transition 'activate' is not available in state active (available: deactivate (4), " \
           "shutdown (7))." in warnings


def test_an_exception_in_a_callback_locks_both_knees_first_then_exits_1(ros, processes: Processes) -> None:
    client = BrakeClient(ros)
    client.loads = dict(SINGLE_LEFT)
    proc = processes.script(FAULTY, "-p", "autostart:=true", "-r", "__node:=brake_logic", name="faulty")
    with client.feeding():
        client.ready(proc)
        client.wait_commands(LOCKED, UNLOCKED, Phase.LEFT_STANCE)
        n = {leg: len(client.brakes[leg].messages) for leg in Leg}
        client.injected.append((Leg.LEFT, FAULT_LOAD))
        assert proc.popen.wait(DISCOVERY_TIMEOUT) == 1
        client.wait_commands(LOCKED, LOCKED, Phase.SAFE)
    # the halt's message is the node's only one after the defect (nothing unlocked after it), then the summary
    assert [bi.brake_of(m) for m in client.brakes[Leg.RIGHT].messages[n[Leg.RIGHT]:]] == [LOCKED]
    client.wait_status(bi.SUMMARY, lambda v: v["lifecycle"] == "stopping (error)")
    err = proc.stderr()
    assert "RuntimeError: defect injected by the test" in err
    assert err.index("halted (error): both knees locked") < err.index("stopping: error")


def test_every_exit_from_active_republishes_everything_and_finalized_runs_only_the_heartbeat(
        ros, processes: Processes) -> None:
    client = BrakeClient(ros)
    client.loads = dict(SINGLE_LEFT)
    heartbeat = {leg: Inbox() for leg in Leg}
    for leg in Leg:
        client.node.create_subscription(Bool, bi.heartbeat_topic(leg), heartbeat[leg], bi.HEARTBEAT_QOS)
    proc = processes.node("brake_logic", "-p", "autostart:=true")
    with client.feeding():
        client.ready(proc)
        client.wait_commands(LOCKED, UNLOCKED, Phase.LEFT_STANCE)
        k = len(heartbeat[Leg.RIGHT].messages)  # the heartbeat repeats the command, unchanged
        assert not any(m.data for m in heartbeat[Leg.RIGHT].wait(k + 5, timeout=DISCOVERY_TIMEOUT)[k:])
        lifecycle = Lifecycle(client)
        for transition in (Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP,
                           Transition.TRANSITION_UNCONFIGURED_SHUTDOWN):
            n = {leg: len(client.brakes[leg].messages) for leg in Leg}
            p = len(client.phase.messages)
            assert lifecycle.request(transition)
            for leg in Leg:  # both knees, changed or not, and the phase
                assert client.brakes[leg].wait(n[leg] + 1)[-1].data
            assert client.phase.wait(p + 1)[-1].data == Phase.SAFE.value
        assert lifecycle.state() == "finalized"
        k = {leg: len(heartbeat[leg].messages) for leg in Leg}
        summaries = len(client.statuses(bi.SUMMARY))
        for leg in Leg:  # the heartbeat goes on in finalized: both locked
            assert all(m.data for m in heartbeat[leg].wait(k[leg] + 5, timeout=DISCOVERY_TIMEOUT)[k[leg]:])
        wait_for(lambda: len(heartbeat[Leg.LEFT].messages) >= k[Leg.LEFT] + 150, DISCOVERY_TIMEOUT,
                 "1.5 s of heartbeats")  # > 1 summary period of the node's own time
        finalized = [s for _, s in client.statuses(bi.SUMMARY)[summaries:]
                     if bi.status_values(s)["lifecycle"] == "finalized"]
        assert finalized == []  # no summary in finalized
    assert stop(proc).clean
