"""Run brake scenarios (``exo_core.brake.scenario``) against a live ``brake_logic`` node over DDS.

For each scenario :func:`run_dds` starts the node as a separate process (``-p autostart:=true`` and the
scenario's contact table, ``config:`` applied, as ``-p`` parameters), waits until every topic is matched on
both sides (the
node's /diagnostics summary says it has our publishers) and its latched outputs are in, then publishes
:func:`~exo_core.brake.scenario.expand`'s messages from this process at ``start + t`` (wrench header stamp =
a base + ``sample.stamp``; a boolean contact carries no stamp, the node stamps it on receipt) and
records what the node outputs, at the scenario time of the middleware's receive timestamp (this
process's executor delay is not the node's), as :class:`~exo_core.brake.scenario.Observation` s: one per
received brake, phase or event message, with the commands made of the latest of the three latched
topics and the events decoded from ``/diagnostics``. :func:`~exo_core.brake.scenario.check_expectations`
judges them, with the node's latched state at the start as the initial state (what the node did before
the start is not part of the scenario).

A ``restart`` stops the scenario clock at its time t: the running node gets SIGTERM (it must exit 0
having published both knees locked: checked, part of the verdict), a new node process starts without
autostart, is configured through its lifecycle service, matched, and activated (the logic's restart,
``initial_state``), and the clock runs on from t. So the scenario sees the restart at t exactly, as the
pure runner does, and the downtime of a real process restart (0.5-3 s: start-up and discovery) is cut
out of the timeline; what the new process outputs during the cut counts at t. The old process's
outputs after the SIGTERM are checked separately (both locked) and are not part of the timeline.

Timing over DDS: every ``within`` of an expectation is widened by an *allowance* (default 5 ms: DDS
both ways plus the node's work, p99 ~2 ms measured here), and by how late this process sent the
messages scheduled in that window (:func:`runner_lateness`: the node cannot answer a message before it
is sent; a CI run once failed on a flight fault 0.5 ms past its window, its message sent 9.5 ms late).
The recovery/staleness decisions, which the core takes on clock time, come up to one sample later
than in the pure run. A run in which this
process published a message more than 10 ms late, or the node reports (``max_tick_gap`` in its final
summary) that its staleness timer came more than 10 ms late, was *disturbed*: the machine was too busy
to say anything about timing; :func:`run_dds` repeats a disturbed run that failed (``retries``), and
a run that failed only on time (every output right and at most 50 ms late: a slow moment of a loaded
host, or a slow node; a node that is always slow fails every attempt).

Latency (s): for every expectation, ``latency`` is from t to the node's matching output, as
``check_expectations`` reports it; ``transport`` is from the message that triggered the same output in
the pure run (:func:`~exo_core.brake.scenario.run_scenario`, same stamps) to its arrival here: DDS both ways
plus the node's work. :attr:`DdsResult.command_latencies` does the same for every brake command change
and :attr:`DdsResult.event_latencies` for every /diagnostics event of the run (the DDS and pure
sequences aligned by leg and command, or kind, leg and fault).
"""

from __future__ import annotations

import dataclasses
import difflib
import gc
import math
import os
import shlex
import signal
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from trajectory_msgs.msg import JointTrajectory

from exo_core.brake.machine import EPS, SAFE_COMMANDS, Brake, Commands, Event, FootSample, JointSample, Phase
from exo_core.brake.scenario import (
    Expectation,
    ExpectationResult,
    Message,
    Observation,
    Scenario,
    ScenarioResult,
    check_expectations,
    expand,
    run_scenario,
)
from exo_core.common.errors import ExoError
from exo_core.common.types import Leg
from exo_core.docs import leaves
from exo_core.monitor.references import step_reference
from exo_nodes.interfaces import brake as bi
from exo_nodes.interfaces import walk as wi
from exo_nodes.interfaces.walk_msgs import reference_msg
from exo_nodes.runtime.lifecycle import spin_in_background
from exo_nodes.runtime.processes import Child, spawn, stop

T = TypeVar("T")
NODE_NAME = "brake_logic"
DEFAULT_NODE_CMD = (sys.executable, "-m", "exo_nodes.nodes.brake_logic")
READY_TIMEOUT = 20.0  # s: process start-up (~1 s) + discovery (0.3-2.7 s measured) with a wide margin
STOP_TIMEOUT = 5.0  # s: a node must exit this long after SIGINT/SIGTERM
TAIL = 0.05  # s: how long outputs are still recorded after the scenario's end
DEFAULT_ALLOWANCE = 0.005  # s: added to every `within` for DDS both ways (see the module docstring)
LATE_LIMIT = 0.01  # s: a message this late means the run was disturbed (two samples at 200 Hz)
LATE_MARGIN = 0.05  # s: a failed run whose outputs all come within this much more was only late


class RunnerError(ExoError):
    """The node could not be started, matched or driven (one line, names its log file)."""


def wait_for(predicate: Callable[[], T], timeout: float, what: str) -> T:
    """Poll ``predicate`` until truthy and return it; RunnerError at the deadline."""
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        if time.monotonic() > deadline:
            raise RunnerError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.005)
    return value


class ScenarioClock:
    """Scenario time (s) of a system time (ns): None before the start, frozen during a restart.

    The system clock, as the node's ROS clock and the middleware's receive timestamps use it.
    """

    def __init__(self) -> None:
        self.origin_ns: int | None = None  # system time of scenario time 0 (the stamps' base)
        self._frozen: float | None = None
        self._floor = 0.0  # the latest resume: nothing counts before it

    def at(self, ns: int) -> float | None:
        """The scenario time of system time ``ns``."""
        frozen, origin = self._frozen, self.origin_ns
        if frozen is not None:
            return frozen
        return None if origin is None else max(self._floor, (ns - origin) * 1e-9)

    def now(self) -> float | None:
        return self.at(time.time_ns())

    def run_from(self, t: float) -> None:
        self.origin_ns = time.time_ns() - round(t * 1e9)
        self._floor, self._frozen = t, None

    def freeze(self, t: float) -> None:
        self._frozen = t

    def stop(self) -> None:
        self._frozen = self.origin_ns = None

    def sleep_until(self, t: float) -> None:
        while (now := self.now()) is not None and (left := t - now) > 0:
            time.sleep(left)


def stop_node(proc: Child, sig: signal.Signals) -> int | None:
    """Send ``sig``, wait; SIGKILL after :data:`STOP_TIMEOUT`. The exit status (negative: killed)."""
    [report] = stop([proc], [(sig, STOP_TIMEOUT), (signal.SIGKILL, STOP_TIMEOUT)])
    return report.returncode


def node_parameters(overrides: dict[str, Any]) -> list[str]:
    """``-p name:=value`` for each override (numbers as doubles, booleans lower case)."""
    out = []
    for name, value in overrides.items():
        text = str(value).lower() if isinstance(value, bool) else repr(float(value)) if isinstance(
            value, int | float) else str(value)
        out += ["-p", f"{name}:={text}"]
    return out


def start_node(node_cmd: Sequence[str], parameters: list[str], log_dir: Path, label: str,
               namespace: str = "") -> Child:
    """Start the node: ``node_cmd --ros-args [-r __ns:=NS] parameters`` (output in ``<label>.log``)."""
    argv = [*node_cmd, "--ros-args", *(["-r", f"__ns:={namespace}"] if namespace else []), *parameters]
    try:
        return spawn(argv, label, log_dir)
    except OSError as exc:
        raise RunnerError(f"cannot start the node ({shlex.join(argv[:1])}): {exc.strerror or exc}") from None


class BrakeLink:
    """This process's ROS end: contact publishers to the node, subscriptions to its outputs.

    Its own rclpy context and a spin thread; :meth:`close` shuts it down in the clean order.
    """

    def __init__(self, namespace: str = "") -> None:
        self.namespace = namespace.rstrip("/")
        self.status_name = f"{self.namespace}/{NODE_NAME}".lstrip("/")
        self.clock = ScenarioClock()
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node("exo_scenario_runner", namespace=self.namespace or "/", context=self.context)
        pub, sub = self.node.create_publisher, self.node.create_subscription
        self.wrench = {leg: pub(WrenchStamped, bi.wrench_topic(leg), bi.CONTACT_QOS) for leg in Leg}
        self.contact = {leg: pub(Bool, bi.contact_topic(leg), bi.CONTACT_QOS) for leg in Leg}
        self.encoders = pub(JointState, bi.ENCODER_TOPIC, bi.CONTACT_QOS)  # a predictive scenario's
        self.reference = pub(JointTrajectory, wi.REFERENCE_TOPIC, wi.LATCHED_QOS)  # its plan (latched)
        self.joints = False  # the scenario's policy reads the encoders (matched() waits for them too)
        # callbacks with the message info: times are the middleware's receive timestamps, so this
        # process's executor delay is not counted as the node's
        self.outputs = [sub(Bool, bi.brake_topic(leg), partial(self._on_brake, leg), bi.LATCHED_QOS)
                        for leg in Leg]
        self.outputs.append(sub(String, bi.PHASE_TOPIC, self._on_phase, bi.LATCHED_QOS))
        sub(DiagnosticArray, bi.DIAGNOSTICS_TOPIC, self._on_diagnostics, 1000)  # deep: no event is dropped
        self.change_state = self.node.create_client(ChangeState, f"{self.namespace}/{NODE_NAME}/change_state")
        self._lock = threading.Lock()
        self.recording = False
        self.reset()
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = spin_in_background(self.executor, "brake-link")

    def reset(self, timeline: bool = True) -> None:
        """Forget the latest outputs (a new node process is coming) and, with ``timeline``, the records."""
        with self._lock:
            self.latest: dict[str, Any] = {}
            self.received = {"left": 0, "right": 0, "phase": 0}
            self.summary: dict[str, str] = {}  # the node's latest /diagnostics summary
            if timeline:
                self.records: list[tuple[float, int, str | None, Any, tuple[Event, ...]]] = []

    def _record(self, info: dict[str, Any], key: str | None, value: Any, events: Sequence[Any] = ()) -> None:
        with self._lock:
            if key is not None:
                self.latest[key] = value
                self.received[key] += 1
            t = self.clock.at(info["received_timestamp"])
            if t is None or not self.recording:
                return
            decoded = tuple(e for s in events if (e := bi.event_of(s, self.status_name, t)) is not None)
            if key is not None or decoded:
                self.records.append((t, len(self.records), key, value, decoded))

    def timeline(self, initial: Commands) -> tuple[Observation, ...]:
        """The records as observations in order of receipt (the three topics' callbacks may run in another
        order), each with the commands made of the latest left, right and phase at that time."""
        latest: dict[str, Any] = {"left": initial.left, "right": initial.right, "phase": initial.phase}
        out = []
        with self._lock:
            records = sorted(self.records)
        for t, _, key, value, events in records:
            if key is not None:
                latest[key] = value
            out.append(Observation(t, Commands(latest["left"], latest["right"], latest["phase"]), events))
        return tuple(out)

    def _on_brake(self, leg: Leg, msg: Bool, info: dict[str, Any]) -> None:
        self._record(info, leg.value, bi.brake_of(msg))

    def _on_phase(self, msg: String, info: dict[str, Any]) -> None:
        self._record(info, "phase", Phase(msg.data))

    def _on_diagnostics(self, msg: DiagnosticArray, info: dict[str, Any]) -> None:
        for status in msg.status:
            if (summary := bi.summary_of(status, self.status_name)) is not None:
                self.summary = summary
        self._record(info, None, None, tuple(msg.status))

    def commands(self) -> Commands | None:
        """The node's current commands (the latest of each latched topic), None until all three came."""
        v = self.latest
        if len(v) < 3:
            return None
        return Commands(v["left"], v["right"], v["phase"])

    def plan(self, scenario: Scenario) -> None:
        """Publish the scenario's step plan on ``exo/reference`` (latched), for a policy that reads it."""
        self.joints = scenario.policy.uses_joints
        if scenario.plan is not None:
            ref = step_reference(scenario.plan.step_length, scenario.plan.step_duration, scenario.leg_length)
            self.reference.publish(reference_msg(ref, bi.time_msg(0)))

    def prepare(self, sample: FootSample | JointSample) -> Callable[[int], None]:
        """A function publishing ``sample`` (message built now): ``send(base_ns)``, a load's or an encoder
        reading's header stamp being ``base_ns`` + the sample's stamp."""
        if isinstance(sample, JointSample):
            joints, at = bi.encoder_msg(sample, "encoders", 0), round(sample.stamp * 1e9)

            def send_joints(base_ns: int) -> None:
                joints.header.stamp = bi.time_msg(base_ns + at)
                self.encoders.publish(joints)
            return send_joints
        if sample.load is None:
            msg, pub = Bool(data=bool(sample.contact)), self.contact[sample.leg]
            return lambda base_ns: pub.publish(msg)
        wrench, offset = bi.wrench_msg(sample.load, 0, f"{sample.leg.value}_foot"), round(sample.stamp * 1e9)
        publisher = self.wrench[sample.leg]

        def send(base_ns: int) -> None:
            wrench.header.stamp = bi.time_msg(base_ns + offset)
            publisher.publish(wrench)
        return send

    def matched(self) -> bool:
        """Every contact publisher has the node's subscription, every output its publisher, and the node
        says (in its /diagnostics summary, sent when an input matches) that it has our publishers: a
        writer can see its reader some time before the reader sees the writer, and a best-effort reader
        drops what comes before."""
        pubs = [*self.wrench.values(), *self.contact.values(), *([self.encoders] if self.joints else [])]
        return (all(p.get_subscription_count() > 0 for p in pubs)
                and all(s.get_publisher_count() > 0 for s in self.outputs)
                and all(bi.matched_inputs(self.summary).get(p.topic_name, 0) > 0 for p in pubs))

    def unmatched(self) -> bool:
        """No node is left on the contact topics (the previous process is gone from the graph)."""
        return all(p.get_subscription_count() == 0 for p in [*self.wrench.values(), *self.contact.values()])

    def transition(self, transition: int, timeout: float = READY_TIMEOUT) -> None:
        """Ask the node's lifecycle service for a transition; RunnerError unless it succeeds."""
        label = {Transition.TRANSITION_CONFIGURE: "configure",
                 Transition.TRANSITION_ACTIVATE: "activate"}.get(transition, str(transition))
        if not self.change_state.wait_for_service(timeout_sec=timeout):
            raise RunnerError(f"no lifecycle service {self.change_state.srv_name} after {timeout:g} s")
        future = self.change_state.call_async(ChangeState.Request(transition=Transition(id=transition)))
        wait_for(future.done, timeout, f"the node's reply to {label}")
        if not future.result().success:
            raise RunnerError(f"the node refused the lifecycle transition {label}")

    def close(self) -> None:
        self.executor.shutdown()
        self._thread.join(5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@dataclass(frozen=True)
class Verdict:
    """One expectation over DDS: the DDS result, the pure one, and the transport latency (s)."""

    dds: ExpectationResult
    pure: ExpectationResult
    transport: float | None  # s: triggering message -> matching output here; None: no triggered output
    slack: float = 0.0  # s: how late this runner sent the messages in the window, added to its ``within``


@dataclass
class DdsResult:
    """Outcome of one scenario over DDS."""

    scenario: Scenario
    verdicts: tuple[Verdict, ...]
    observations: tuple[Observation, ...]
    pure: ScenarioResult
    command_latencies: tuple[float, ...]  # s, per brake command change matched to the pure run's
    event_latencies: tuple[float, ...]  # s, per /diagnostics event matched to the pure run's
    allowance: float  # s added to every `within` over DDS
    exits: tuple[tuple[str, int | None, bool], ...]  # (signal, exit status, both knees locked after it)
    problems: list[str] = field(default_factory=list)  # what failed besides the expectations
    late: tuple[float, float] = (0.0, 0.0)  # s: the most a message went out after its time, and that time
    node_gap: float = 0.0  # s: the longest gap between the node's staleness ticks (its own report)
    attempts: int = 1  # runs it took (a disturbed failed run is repeated: run_dds' retries)
    late_only: bool = False  # failed, but every expectation holds with LATE_MARGIN more: the node was slow

    @property
    def passed(self) -> bool:
        return not self.problems and all(v.dds.passed for v in self.verdicts)

    @property
    def runner_late(self) -> bool:
        """This process published a message more than LATE_LIMIT after its time."""
        return self.late[0] > LATE_LIMIT

    @property
    def disturbance(self) -> str:
        """Why this run's timing says little ("": it does not): this process or the node fell behind."""
        why = []
        if self.runner_late:
            why.append(f"messages went out up to {self.late[0] * 1e3:.0f} ms late (at t={self.late[1]:g} s)")
        period = self.scenario.config.stale_timeout / 2
        if self.node_gap > period + LATE_LIMIT:
            why.append(f"the node's {period * 1e3:g} ms timer once came after {self.node_gap * 1e3:.0f} ms")
        return "; ".join(why) + (": this machine was too busy for the schedule" if why else "")

    @property
    def disturbed(self) -> bool:
        """This process or the node could not keep time (an overloaded machine): the timing says little."""
        return bool(self.disturbance)

    def report(self) -> str:
        ok = sum(v.dds.passed for v in self.verdicts)
        lines = [f"{'PASS' if self.passed else 'FAIL'} {self.scenario.name}: {ok}/{len(self.verdicts)} "
                 f"expectations over DDS (within + {self.allowance * 1e3:g} ms) ({self.scenario.source})"
                 + (f", run {self.attempts} times" if self.attempts > 1 else ""),
                 f"  from the triggering message: brake commands {latency_text(self.command_latencies)}; "
                 f"events {latency_text(self.event_latencies)}"]
        for v in self.verdicts:
            r = v.dds
            lat = "" if r.latency is None else f" [{r.latency * 1e3:.1f} ms after t" + (
                "" if v.transport is None else f"; message to output {v.transport * 1e3:.2f} ms") + "]"
            if v.slack >= 5e-4:
                lat += f" (within + {v.slack * 1e3:.1f} ms: this runner sent the window's messages that late)"
            lines.append(f"  {'ok  ' if r.passed else 'FAIL'} #{r.expectation.index} "
                         f"{v.pure.expectation.describe()}: {r.detail}{lat}")
        lines += [f"  FAIL {p}" for p in self.problems]
        if self.disturbed:
            lines.append(f"  note: {self.disturbance}")
        if self.late_only:
            lines.append(f"  note: only late: every expectation holds {LATE_MARGIN * 1e3:g} ms past its "
                         "window")
        return "\n".join(lines)

    def as_json(self) -> dict[str, Any]:
        def ms(x: float | None) -> float | None:
            return None if x is None else round(x * 1e3, 3)
        expectations = [{"index": v.dds.expectation.index, "expectation": v.pure.expectation.describe(),
                         "passed": v.dds.passed, "detail": v.dds.detail, "latency_ms": ms(v.dds.latency),
                         "core_latency_ms": ms(v.pure.latency), "transport_ms": ms(v.transport),
                         "runner_late_ms": ms(v.slack)}
                        for v in self.verdicts]
        return {"name": self.scenario.name, "source": self.scenario.source, "passed": self.passed,
                "expectations": expectations,
                "allowance_ms": self.allowance * 1e3,
                "command_latency_ms": latency_stats(self.command_latencies),
                "event_latency_ms": latency_stats(self.event_latencies),
                "command_latencies_ms": [round(x * 1e3, 3) for x in self.command_latencies],
                "event_latencies_ms": [round(x * 1e3, 3) for x in self.event_latencies],
                "exits": [{"signal": s, "status": rc, "locked": locked} for s, rc, locked in self.exits],
                "problems": self.problems, "disturbance": self.disturbance,
                "late_ms": round(self.late[0] * 1e3, 3), "node_tick_gap_ms": round(self.node_gap * 1e3, 3),
                "attempts": self.attempts, "late_only": self.late_only}


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q`` quantile (0-1) by nearest rank."""
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def latency_stats(values: Sequence[float]) -> dict[str, Any]:
    """n, median, p99, max in ms."""
    if not values:
        return {"n": 0}
    return {"n": len(values), "median": round(statistics.median(values) * 1e3, 3),
            "p99": round(percentile(values, 0.99) * 1e3, 3), "max": round(max(values) * 1e3, 3)}


def latency_text(values: Sequence[float]) -> str:
    s = latency_stats(values)
    if not s["n"]:
        return "none"
    return f"n {s['n']}, median {s['median']:.2f} ms, p99 {s['p99']:.2f} ms, max {s['max']:.2f} ms"


def runner_lateness(pub_times: dict[float, float], lo: float, hi: float) -> float:
    """The most (s) a message scheduled in [lo, hi] went out after its time (0: none late or none sent).

    The node cannot answer a message before it is sent: an expectation's window is widened by this, so
    that the verdict is on the node, not on this process's scheduling (which LATE_LIMIT bounds).
    """
    return max((max(0.0, p - t) for t, p in pub_times.items() if lo - EPS <= t <= hi + EPS), default=0.0)


def judge(expectations: Sequence[Expectation], observations: Sequence[Observation], initial: Commands,
          pub_times: dict[float, float], allowance: float
          ) -> tuple[tuple[ExpectationResult, ...], list[float]]:
    """The DDS verdicts: each timed expectation's ``within`` widened by ``allowance`` and by
    :func:`runner_lateness` over its window (returned too, s); count expectations as they are."""
    slacks = [0.0 if e.count is not None else runner_lateness(pub_times, e.t, e.t + e.within)
              for e in expectations]
    widened = [e if e.count is not None else dataclasses.replace(e, within=e.within + allowance + slack)
               for e, slack in zip(expectations, slacks, strict=True)]
    return check_expectations(widened, observations, initial), slacks


def _trigger_time(pub_times: dict[float, float], t: float) -> float:
    """When the message scheduled at ``t`` went out (a timer tick of the pure run: ``t`` itself)."""
    return pub_times.get(t, t)


Keyed = list[tuple[float, tuple[Any, ...]]]  # (time, what) of a timeline's events or brake changes


def _events(observations: Sequence[Observation]) -> Keyed:
    return [(e.time, (e.kind, e.leg, e.fault)) for o in observations for e in o.events]


def _brake_changes(observations: Sequence[Observation], initial: Commands) -> Keyed:
    out: Keyed = []
    prev = initial
    for o in observations:
        out += [(o.t, (leg, o.commands.brake(leg))) for leg in Leg
                if o.commands.brake(leg) is not prev.brake(leg)]
        prev = o.commands
    return out


def aligned_latencies(pure: Keyed, dds: Keyed, pub_times: dict[float, float],
                      restarts: set[float]) -> list[float]:
    """Pair the DDS items with the pure run's (same sequence of what, by difflib) and give, per pair, the
    DDS time minus when the pure item's triggering message went out (restarts' outputs left out)."""
    matcher = difflib.SequenceMatcher(a=[k for _, k in pure], b=[k for _, k in dds], autojunk=False)
    return [dds[block.b + i][0] - _trigger_time(pub_times, pure[block.a + i][0])
            for block in matcher.get_matching_blocks() for i in range(block.size)
            if pure[block.a + i][0] not in restarts]


def _transport(dds: ExpectationResult, pure: ExpectationResult, pure_run: ScenarioResult,
               pub_times: dict[float, float], restarts: set[float]) -> float | None:
    """Triggering message -> matching output (None: no message triggered it, e.g. a restart)."""
    if dds.latency is None or pure.latency is None:
        return None
    t = pure.expectation.t
    match = t + pure.latency
    if match in restarts or (pure.latency == 0 and all(o.t != t for o in pure_run.observations)):
        return None  # a restart's output, or already in that state at t
    return t + dds.latency - _trigger_time(pub_times, match)


class ScenarioRun:
    """One scenario against one node process at a time (see the module docstring)."""

    def __init__(self, link: BrakeLink, scenario: Scenario, node_cmd: Sequence[str], log_dir: Path,
                 allowance: float = 0.0) -> None:
        self.link, self.scenario, self.node_cmd, self.log_dir = link, scenario, list(node_cmd), log_dir
        self.allowance = allowance
        # the scenario's whole contact table, not only its overrides: the node's defaults are not the
        # table's (exo_core.brake.machine.NODE_DEFAULTS), and the pure run uses the table's
        whole = {leaf.name: leaf.default for leaf in leaves(scenario.config)}
        self.parameters = node_parameters({**whole, **scenario.overrides})
        self.exits: list[tuple[str, int | None, bool]] = []
        self.problems: list[str] = []
        self.starts = 0
        self.node_gap = 0.0  # s: the longest the node's staleness timer was late (its own report)

    def start(self, autostart: bool) -> Child:
        self.link.reset(timeline=self.starts == 0)
        self.starts += 1
        proc = start_node(self.node_cmd, ["-p", f"autostart:={str(autostart).lower()}", *self.parameters],
                          self.log_dir, f"{self.scenario.name}-{self.starts}", self.link.namespace)

        def alive(what: str) -> bool:
            if proc.popen.poll() is not None:
                raise RunnerError(f"the node exited with status {proc.popen.returncode} before {what}: "
                                  f"{proc.tail(1) or '(no output)'} (log: {proc.log})")
            return True

        link = self.link
        try:
            if not autostart:
                wait_for(lambda: alive("its lifecycle service") and link.change_state.service_is_ready(),
                         READY_TIMEOUT, f"the node's lifecycle service (log: {proc.log})")
                link.transition(Transition.TRANSITION_CONFIGURE)
            wait_for(lambda: alive("matching") and link.matched() and link.commands() is not None,
                     READY_TIMEOUT, f"the node's topics to match (log: {proc.log})")
        except BaseException:
            stop_node(proc, signal.SIGINT)  # SIGKILL only if that fails (else stale participants)
            raise
        return proc

    def stop(self, proc: Child, sig: signal.Signals) -> None:
        """Stop ``proc`` with ``sig``: it must exit 0 having published both knees locked."""
        link = self.link
        before = dict(link.received)
        rc = stop_node(proc, sig)
        try:  # the final commands, then the final summary ("stopping (SIGINT)")
            wait_for(lambda: all(link.received[k] > before[k] for k in ("left", "right"))
                     and link.summary.get("lifecycle", "").startswith("stopping"), 2.0, "the final messages")
        except RunnerError:
            pass
        c = link.commands()
        locked = all(link.received[k] > before[k] for k in ("left", "right")) and c is not None and (
            c.left is Brake.LOCKED and c.right is Brake.LOCKED)
        self.node_gap = max(self.node_gap, float(link.summary.get(bi.MAX_TICK_GAP, 0.0)))
        self.exits.append((sig.name, rc, locked))
        if rc != 0 or not locked:
            final = "both knees locked" if locked else "no both-locked command"
            self.problems.append(f"node stopped by {sig.name}: exit status {rc}, {final} (log: {proc.log})")
        wait_for(self.link.unmatched, READY_TIMEOUT, "the stopped node to leave the graph")

    def restart(self, proc: Child, t: float) -> Child:
        """The clock stops at ``t``; SIGTERM, a new process, configure, match, activate; the clock runs on."""
        link = self.link
        link.clock.freeze(t)
        link.recording = False
        self.stop(proc, signal.SIGTERM)
        link.recording = True
        proc = self.start(autostart=False)
        link.transition(Transition.TRANSITION_ACTIVATE)
        link.clock.run_from(t)
        return proc

    def run(self) -> DdsResult:
        link, clock, s = self.link, self.link.clock, self.scenario
        pure = run_scenario(s)
        end = s.end  # a property that expands the scenario: once
        pub_times: dict[float, float] = {}  # scheduled t -> when its first message went out
        restarts: set[float] = set()
        late = (0.0, 0.0)
        # messages built beforehand and no garbage collection while the clock runs: less to do on time
        plan = [(x.t, link.prepare(x.sample) if isinstance(x, Message) else None) for x in expand(s)
                if x.t <= end + EPS]
        link.plan(s)
        proc = self.start(autostart=True)
        gc.disable()
        try:
            initial = link.commands() or SAFE_COMMANDS
            link.recording = True
            clock.run_from(0.0)
            for t, send in plan:
                clock.sleep_until(t)
                if send is None:
                    proc = self.restart(proc, t)
                    restarts.add(t)
                    continue
                now = clock.now() or t
                pub_times.setdefault(t, now)
                late = max(late, (now - t, t))
                send(clock.origin_ns or 0)
            clock.sleep_until(end + TAIL)
        finally:
            gc.enable()
            link.recording = False
            clock.stop()
            if proc.popen.poll() is None:
                self.stop(proc, signal.SIGINT)
        observations = link.timeline(initial)
        results, slacks = judge(s.expectations, observations, initial, pub_times, self.allowance)
        late_only = not all(r.passed for r in results) and all(
            r.passed for r in judge(s.expectations, observations, initial, pub_times,
                                    self.allowance + LATE_MARGIN)[0])
        verdicts = tuple(Verdict(d, p, _transport(d, p, pure, pub_times, restarts), slack)
                         for d, p, slack in zip(results, pure.results, slacks, strict=True))
        commands = aligned_latencies(_brake_changes(pure.observations, SAFE_COMMANDS),
                                     _brake_changes(observations, initial), pub_times, restarts)
        events = aligned_latencies(_events(pure.observations), _events(observations), pub_times, restarts)
        return DdsResult(s, verdicts, observations, pure, tuple(commands), tuple(events), self.allowance,
                         tuple(self.exits), self.problems, late, self.node_gap, late_only=late_only)


def run_dds(scenarios: Sequence[Scenario], node_cmd: Sequence[str] = DEFAULT_NODE_CMD,
            log_dir: Path | None = None, namespace: str = "", allowance: float = DEFAULT_ALLOWANCE,
            progress: Callable[[DdsResult], None] | None = None, retries: int = 1,
            jobs: int = 1) -> list[DdsResult]:
    """Run each scenario against a fresh node process; the results in the order given.

    ``jobs`` > 1 runs that many scenarios at a time, each job under its own namespace
    (``<namespace>/job<k>``: its node and topics; /diagnostics is shared, told apart by status name),
    the longest scenarios first. A run that failed while this process or the node could not keep time
    (:attr:`DdsResult.disturbed`), or that failed only on time (:attr:`DdsResult.late_only`: the right
    outputs, up to ``LATE_MARGIN`` late), is repeated, up to ``retries`` times; the last run is the result.
    Logs in ``log_dir`` (default: a temporary directory); ``progress`` is called with each result as it
    comes.
    """
    if log_dir is None:
        log_dir = Path(tempfile.mkdtemp(prefix="exo-scenario-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("HOME", str(log_dir))  # rclpy needs a logging directory
    results: dict[int, DdsResult] = {}
    order = sorted(range(len(scenarios)), key=lambda i: -scenarios[i].end) if jobs > 1 else list(range(
        len(scenarios)))
    lock = threading.Lock()
    errors: list[BaseException] = []

    def job(ns: str) -> None:
        link = BrakeLink(ns)
        try:
            while True:
                with lock:
                    if not order or errors:
                        return
                    i = order.pop(0)
                for attempt in range(1, retries + 2):
                    result = dataclasses.replace(ScenarioRun(link, scenarios[i], node_cmd, log_dir,
                                                             allowance).run(), attempts=attempt)
                    if result.passed or not (result.disturbed or result.late_only):
                        break
                with lock:
                    results[i] = result
                    if progress is not None:
                        progress(result)
        except BaseException as exc:  # noqa: B036 - re-raised in the calling thread
            with lock:
                errors.append(exc)
        finally:
            link.close()

    if jobs <= 1:
        job(namespace)
    else:
        threads = [threading.Thread(target=job, args=(f"{namespace.rstrip('/')}/job{k}",), name=f"job{k}")
                   for k in range(jobs)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    if errors:
        raise errors[0]
    return [results[i] for i in range(len(scenarios))]
