"""The brake logic's ROS interface: topic names, QoS profiles, and messages <-> ``exo_core.brake.machine``
values.

Shared by the node (:mod:`exo_nodes.nodes.brake_logic`), the DDS scenario runner and the tests, so both ends
use
the same names and profiles; ``msgs_doc/brake_logic.md`` documents them (a test checks the live node
against that file).

Topic names are relative to the node's namespace, with no prefix of their own (``left/foot_wrench``:
``/exo/left/foot_wrench`` in the graph's default namespace ``/exo``, ``/left/foot_wrench`` in the root
one). ``/diagnostics`` is absolute, as everywhere in ROS.

Time: the core compares times with a 1 ns tolerance (``exo_core.brake.machine.EPS``), but a ROS time as a
float
of seconds since 1970 (~1.8e9 s) only resolves ~0.2 us. Stamps and clock readings are therefore turned into
seconds relative to an origin taken in integer nanoseconds (:class:`TimeBase`: the node's activation),
exact to the nanosecond for days of running.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Header

from exo_core.brake.machine import (
    Brake,
    BrakeState,
    Commands,
    Event,
    EventKind,
    Fault,
    FootSample,
    JointSample,
    Phase,
)
from exo_core.common.types import Leg

PHASE_TOPIC = "brake_state"
ACK_TOPIC = "brake_ack"
ENCODER_TOPIC = "encoders"
#: Joint names of the encoder readings (:func:`encoder_msg`): knee and hip angles, rad.
ENCODER_NAMES = ("left_knee", "right_knee", "left_hip", "right_hip")
#: Joint names of the acknowledgement (:func:`ack_msg`), left then right.
ACK_NAMES = ("left_knee_brake", "right_knee_brake")
DIAGNOSTICS_TOPIC = "/diagnostics"
HARDWARE_ID = "exo_knee_brakes"
EVENT, SUMMARY = "event", "summary"  # the two kinds of status, after "<node>: " in DiagnosticStatus.name
PUBLISHERS = "publishers."  # summary keys: publishers.<input topic> = publishers matched
MAX_TICK_GAP = "max_tick_gap"  # summary key: longest time between two staleness ticks since activation, s
HALT_LATENCY = "halt_latency"  # exit summary key: from the signal (or error) to both locked published, s

# Contact input: best effort matches publishers of either reliability (a reliable subscription would get
# nothing from a best-effort sensor driver), and a lost sample is better than a late retransmitted one:
# the core's staleness timeout covers losses. Depth 10: 50 ms of one foot at 200 Hz.
CONTACT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
# Brake commands and phase: latched, so a late joiner (a brake driver restarting) gets the current command.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Acknowledgement: reliable (a lost one would stall a lockstep simulator until its timeout), volatile (an
# old one means nothing to a late joiner), a few deep.
ACK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
# Heartbeat: every knee's command repeated every heartbeat_period and at once on change
# (exo_core.brake.watchdog).
# Best effort, depth 1: a late retransmission of an old command is worse than a lost one (the driver's
# deadline covers losses); a driver must subscribe best effort (a reliable reader matches nothing here).
HEARTBEAT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
# /diagnostics: reliable and deep enough that a burst of events (a fault locks both knees: 2-3 statuses)
# is never overwritten before it is sent; volatile as diagnostic_updater's.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                             reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def wrench_topic(leg: Leg) -> str:
    """``<leg>/foot_wrench`` (geometry_msgs/WrenchStamped: load = force.z, stamp = header.stamp)."""
    return f"{leg.value}/foot_wrench"


def contact_topic(leg: Leg) -> str:
    """``<leg>/contact`` (std_msgs/Bool: foot in contact; stamp = receive time)."""
    return f"{leg.value}/contact"


def brake_topic(leg: Leg) -> str:
    """``<leg>/knee_brake`` (std_msgs/Bool: true = locked)."""
    return f"{leg.value}/knee_brake"


def heartbeat_topic(leg: Leg) -> str:
    """``<leg>/knee_brake_heartbeat`` (std_msgs/Bool: true = locked; on change and every heartbeat)."""
    return f"{leg.value}/knee_brake_heartbeat"


def applied_topic(leg: Leg) -> str:
    """``<leg>/knee_brake_applied`` (std_msgs/Bool: true = locked; what a brake driver applies)."""
    return f"{leg.value}/knee_brake_applied"


def stamp_ns(stamp: Time) -> int:
    """A ``builtin_interfaces/Time`` in integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def time_msg(ns: int) -> Time:
    """Integer nanoseconds as a ``builtin_interfaces/Time``."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


@dataclass(frozen=True)
class TimeBase:
    """Seconds relative to an origin in integer nanoseconds (see the module docstring)."""

    origin_ns: int

    def seconds(self, ns: int) -> float:
        """``ns`` (a ROS time in nanoseconds) as seconds since the origin."""
        return (ns - self.origin_ns) * 1e-9


def wrench_sample(leg: Leg, msg: WrenchStamped, base: TimeBase) -> FootSample:
    """A foot-load sample: load = force.z (N), stamp = header.stamp (relative to ``base``)."""
    return FootSample(leg, base.seconds(stamp_ns(msg.header.stamp)), load=msg.wrench.force.z)


def wrench_msg(load: float, stamp: int, frame_id: str) -> WrenchStamped:
    """What a foot-load publisher sends: force.z = ``load`` (N) at ``stamp`` (ns)."""
    msg = WrenchStamped(header=Header(stamp=time_msg(stamp), frame_id=frame_id))
    msg.wrench.force.z = float(load)
    return msg


def brake_msg(brake: Brake) -> Bool:
    """true = locked."""
    return Bool(data=brake is Brake.LOCKED)


def encoder_msg(sample: JointSample, frame_id: str, stamp: int, msg: JointState | None = None) -> JointState:
    """``encoders``: the knee and hip angles (rad, :data:`ENCODER_NAMES`) at ``stamp`` (ns).
    ``msg``: a message to fill in and return."""
    if msg is None:
        msg = JointState(name=list(ENCODER_NAMES))
    msg.header.stamp, msg.header.frame_id = time_msg(stamp), frame_id
    msg.position = [*sample.knee, *sample.hip]
    return msg


def joint_sample(msg: JointState, base: TimeBase) -> JointSample:
    """An encoder reading: the angles by name (:data:`ENCODER_NAMES`; NaN when one is missing, which the
    policy rejects), stamp = header.stamp (relative to ``base``)."""
    by_name = dict(zip(msg.name, msg.position, strict=False))
    k = [float(by_name.get(n, math.nan)) for n in ENCODER_NAMES]
    return JointSample(base.seconds(stamp_ns(msg.header.stamp)), (k[0], k[1]), (k[2], k[3]))


def ack_msg(origin: str, stamp: int, commands: Commands, msg: JointState | None = None) -> JointState:
    """``brake_ack``: the input message ``origin`` (its header.frame_id) stamped ``stamp`` (ns) is
    handled, and the commands in force after it: name :data:`ACK_NAMES`, position 1.0 locked / 0.0 free (a
    brake as a digital joint interface, as ros2_control exposes one); header = the input's frame_id and
    stamp. ``msg``: a message to fill in and return (no allocation)."""
    if msg is None:
        msg = JointState(name=list(ACK_NAMES))
    msg.header.stamp, msg.header.frame_id = time_msg(stamp), origin
    msg.position = [float(commands.left is Brake.LOCKED), float(commands.right is Brake.LOCKED)]
    return msg


def ack_of(msg: JointState) -> tuple[str, int, dict[Leg, bool]]:
    """The input (frame_id), its stamp (ns) and the commands (True: locked) an :func:`ack_msg` carries."""
    locked = dict(zip(msg.name, msg.position, strict=True))
    return msg.header.frame_id, stamp_ns(msg.header.stamp), {
        leg: locked[name] >= 0.5 for leg, name in zip(Leg, ACK_NAMES, strict=True)}


def brake_of(msg: Bool) -> Brake:
    """The command a brake message carries."""
    return Brake.LOCKED if msg.data else Brake.UNLOCKED


def _level(event: Event) -> bytes:
    if event.kind is not EventKind.FAULT:
        return DiagnosticStatus.OK
    return DiagnosticStatus.WARN if event.fault is Fault.RESTART else DiagnosticStatus.ERROR


def log_level(event: Event) -> str | None:
    """How an event goes to ``/rosout`` besides ``/diagnostics``: a fault at ``"error"`` (the restart's
    fail-safe at ``"warning"``, as its status level), a recovery from the fail-safe at ``"warning"``, every
    other event (touchdowns, locks, releases: hundreds a minute) not at all (None)."""
    if event.kind is EventKind.FAULT:
        return "warning" if event.fault is Fault.RESTART else "error"
    return "warning" if event.kind is EventKind.RECOVERED else None


def _value(x: Leg | Fault | None) -> str:
    return "none" if x is None else x.value


def _state_values(commands: Commands, counts: Iterable[tuple[Fault, int]]) -> list[KeyValue]:
    pairs = [("phase", commands.phase.value), ("left", commands.left.value), ("right", commands.right.value)]
    pairs += [(f"count.{f.value}", str(n)) for f, n in counts]
    return [KeyValue(key=k, value=v) for k, v in pairs]


def event_status(node: str, event: Event, state: BrakeState) -> DiagnosticStatus:
    """One core event: level OK (ERROR for a fault, WARN for a restart), message = its reason."""
    values = [KeyValue(key="kind", value=event.kind.value), KeyValue(key="leg", value=_value(event.leg)),
              KeyValue(key="fault", value=_value(event.fault))]
    return DiagnosticStatus(level=_level(event), name=f"{node}: {EVENT}", message=event.reason,
                            hardware_id=HARDWARE_ID,
                            values=values + _state_values(state.commands, state.counts.items()))


def events_array(node: str, stamp: Time, events: Iterable[Event], state: BrakeState) -> DiagnosticArray:
    """The events of one step, one status each, with the state after the step."""
    return DiagnosticArray(header=Header(stamp=stamp), status=[event_status(node, e, state) for e in events])


def summary_array(node: str, stamp: Time, lifecycle: str, state: BrakeState | None, commands: Commands,
                  extra: Mapping[str, str]) -> DiagnosticArray:
    """The summary: lifecycle state, phase and commands, active faults, fault counters, then ``extra``:
    the node's own values (publishers matched per input topic: ``publishers./exo/left/foot_wrench``...;
    ``max_tick_gap``).

    Level OK when active outside the fail-safe; WARN when locked by the lifecycle (not active) or by a
    restart only; ERROR when any other fault keeps the knees locked.
    """
    if state is None:
        level, text = DiagnosticStatus.WARN, f"{lifecycle}: both knees locked (logic not active)"
        values = _state_values(commands, ())
    else:
        faults = sorted(f.value for f in state.active)
        level = (DiagnosticStatus.OK if not faults else DiagnosticStatus.ERROR
                 if faults != [Fault.RESTART.value] else DiagnosticStatus.WARN)
        text = (f"{commands.phase.value}: left {commands.left.value}, right {commands.right.value}"
                + (f" (fail-safe: {state.reason})" if faults else ""))
        values = _state_values(commands, state.counts.items()) + [
            KeyValue(key="active_faults", value=", ".join(faults)),
            KeyValue(key="rejected_samples", value=str(state.rejected))]
    values += [KeyValue(key=k, value=v) for k, v in extra.items()]
    status = DiagnosticStatus(level=level, name=f"{node}: {SUMMARY}", message=text, hardware_id=HARDWARE_ID,
                              values=[KeyValue(key="lifecycle", value=lifecycle), *values])
    return DiagnosticArray(header=Header(stamp=stamp), status=[status])


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """The key/value pairs of a status as a dict."""
    return {kv.key: kv.value for kv in status.values}


def summary_of(status: DiagnosticStatus, node: str) -> dict[str, str] | None:
    """The values of a :func:`summary_array` status of ``node`` (else None)."""
    return status_values(status) if status.name == f"{node}: {SUMMARY}" else None


def matched_inputs(summary: Mapping[str, str]) -> dict[str, int]:
    """Publishers matched per input topic, from :func:`summary_of`'s values."""
    return {k.removeprefix(PUBLISHERS): int(v) for k, v in summary.items() if k.startswith(PUBLISHERS)}


def event_of(status: DiagnosticStatus, node: str, time: float) -> Event | None:
    """The core event an :func:`event_status` of ``node`` carries (at ``time``), else None."""
    if status.name != f"{node}: {EVENT}":
        return None
    v = status_values(status)
    leg = None if v["leg"] == "none" else Leg(v["leg"])
    fault = None if v["fault"] == "none" else Fault(v["fault"])
    return Event(time, EventKind(v["kind"]), leg, fault, status.message)


def commands_of(left: Bool, right: Bool, phase: str) -> Commands:
    """Commands from the three latched topics."""
    return Commands(brake_of(left), brake_of(right), Phase(phase))
