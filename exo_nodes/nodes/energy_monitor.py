"""energy_monitor: the human's energy per step from the published data, and the graph's recording
(contract: msgs_doc/energy_monitor.md).

``exo/joint_states`` and ``exo/double_support`` feed ``exo_core.monitor.energy.EnergyMeter``; each completed
step
goes out on ``exo/energy`` (std_msgs/Float64MultiArray, :data:`~exo_nodes.interfaces.walk.ENERGY_LABELS`)
and as one log line. With ``bag`` set, :class:`~exo_nodes.runtime.recorder.Recorder` records every topic of
the
graph; the two inputs are then read from its raw subscriptions. Missed messages (joint-state stamp gaps,
steps lost) are counted, summarised on ``/diagnostics`` every ``summary_period`` and logged at exit.
SIGINT/SIGTERM: ``on_exit`` closes the bag (complete, indexed) first. Parameters are read at start.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout
from trajectory_msgs.msg import JointTrajectory

from exo_core.monitor.energy import DoubleSupport, EnergyMeter, MonitorConfig, StepEnergy
from exo_nodes.interfaces import brake as bi
from exo_nodes.interfaces import walk as wi
from exo_nodes.interfaces.qos import deeper
from exo_nodes.runtime.clocks import ClockCheck
from exo_nodes.runtime.lifecycle import ExecutorKind, executor_kind, run_node
from exo_nodes.runtime.parameters import config_from_node, declare_config
from exo_nodes.runtime.recorder import DEPTH, Recorder, Tap

HARDWARE_ID = "exo_energy_monitor"
EXECUTOR: ExecutorKind = "events"


def double_support_of(msg: JointTrajectory, t_touchdown: float) -> DoubleSupport:
    """An ``exo/double_support`` message (DS_POINTS layout) in JOINT_NAMES order; NaN if it is malformed."""
    nan = np.full(6, math.nan)
    try:
        order = [list(msg.joint_names).index(n) for n in wi.JOINT_NAMES]
        pts = msg.points
        rates = tuple(np.asarray(pts[i].velocities, float)[order] for i in range(len(wi.DS_POINTS)))
        minus, plus = (np.asarray(pts[i].effort, float)[order] for i in (1, 4))
        wait = pts[4].time_from_start.sec + 1e-9 * pts[4].time_from_start.nanosec
    except (ValueError, IndexError):
        return DoubleSupport(t_touchdown, 0.0, (nan,) * 5, nan, nan)
    return DoubleSupport(t_touchdown, wait, rates, minus, plus)  # type: ignore[arg-type]


def energy_msg(step: StepEnergy, origin: float) -> Float64MultiArray:
    """One step on ``exo/energy``: ENERGY_LABELS values; ``step`` counts from 1 (the first step), as the
    plant's diagnostics do; times in ROS seconds (``origin`` + meter time)."""
    dim = MultiArrayDimension(label=",".join(wi.ENERGY_LABELS), size=len(wi.ENERGY_LABELS),
                              stride=len(wi.ENERGY_LABELS))
    values = (step.index + 1, step.W_ss, step.W_ds, step.W, origin + step.t_start, origin + step.t_end)
    return Float64MultiArray(layout=MultiArrayLayout(dim=[dim]), data=[float(v) for v in values])


def energy_of(msg: Float64MultiArray) -> dict[str, float]:
    """An ``exo/energy`` message as {label: value}."""
    return dict(zip(msg.layout.dim[0].label.split(","), msg.data, strict=True))


class EnergyMonitor(Node):
    def __init__(self) -> None:
        super().__init__("energy_monitor")
        declare_config(self, MonitorConfig, read_only=True)  # read at start-up
        self.config = cfg = config_from_node(self, MonitorConfig)
        self.status_name = self.get_fully_qualified_name().lstrip("/")
        self.meter = EnergyMeter(cfg.meter)
        self.base: bi.TimeBase | None = None  # meter time 0 = the first stamp received
        self.clocks = ClockCheck(self)  # one WARN if the joint states' stamps are on another clock
        self.joints_topic = self.resolve_topic_name(wi.JOINT_STATES_TOPIC)
        self.energy = self.create_publisher(Float64MultiArray, wi.ENERGY_TOPIC, wi.EVENT_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, bi.DIAGNOSTICS_TOPIC, bi.DIAGNOSTICS_QOS)
        taps = {wi.JOINT_STATES_TOPIC: Tap(JointState, wi.STREAM_QOS, self.on_joint_state),
                wi.DS_APPLIED_TOPIC: Tap(JointTrajectory, wi.EVENT_QOS, self.on_double_support)}
        self.recorder: Recorder | None = None
        if cfg.bag:
            self.recorder = Recorder(self, cfg.bag, chunk_size=cfg.chunk_size, flush_period=cfg.flush_period,
                                     discovery_period=cfg.discovery_period, taps=taps,
                                     message_info=executor_kind(EXECUTOR) != "events")
            self.inputs = [self.recorder.topics[self.resolve_topic_name(t)].subscription for t in taps]
            self.get_logger().info(f"recording every topic into {self.recorder.path}")
        else:
            self.inputs = [self.create_subscription(tap.msg_type, topic, tap.callback, deeper(tap.qos, DEPTH))
                           for topic, tap in taps.items()]
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(cfg.summary_period, self.publish_summary, clock=steady)

    def seconds(self, stamp: Time) -> float:
        ns = bi.stamp_ns(stamp)
        if self.base is None:
            self.base = bi.TimeBase(ns)
        return self.base.seconds(ns)

    def on_joint_state(self, msg: JointState) -> None:
        now = self.get_clock().now().nanoseconds
        self.clocks.stamp(self.joints_topic, bi.stamp_ns(msg.header.stamp), now)
        t = self.seconds(msg.header.stamp)
        self.report(self.meter.joint_state(t, msg.name, msg.velocity, msg.effort))

    def on_double_support(self, msg: JointTrajectory) -> None:
        self.report(self.meter.double_support(double_support_of(msg, self.seconds(msg.header.stamp))))

    def report(self, steps: list[StepEnergy]) -> None:
        assert self.base is not None
        for s in steps:
            self.energy.publish(energy_msg(s, self.base.origin_ns * 1e-9))
            self.get_logger().info(
                f"step {s.index + 1} ({s.stance.value if s.stance else 'no'} stance): W_ss {s.W_ss:.3f} J, "
                f"W_ds {s.W_ds:.3f} J (T- {s.W_minus:.3f}, wait {s.W_wait:.3f}, T+ {s.W_plus:.3f}), "
                f"W {s.W:.3f} J; {s.samples} samples, {s.missed} missed")

    def summary(self) -> DiagnosticStatus:
        c = self.meter.counts
        values = [(k, str(v)) for k, v in c.items()]
        values += [(f"publishers.{sub.topic_name}", str(sub.get_publisher_count())) for sub in self.inputs]
        text = f"{c.steps} steps, {c.missed} missed messages/steps"
        rec = self.recorder
        if rec is not None:
            values += [("bag", str(rec.path)), ("recorded", str(rec.writer.messages_written)),
                       ("topics", str(len(rec.counts))), ("write_errors", str(rec.errors))]
            values += [(f"not_recorded.{t}", why) for t, why in rec.skipped.items()]
            text += f"; {rec.writer.messages_written} messages recorded on {len(rec.counts)} topics"
        level = DiagnosticStatus.WARN if c.missed or (rec is not None and (rec.errors or rec.skipped)) \
            else DiagnosticStatus.OK
        return DiagnosticStatus(level=level, name=f"{self.status_name}: {bi.SUMMARY}", message=text,
                                hardware_id=HARDWARE_ID, values=[KeyValue(key=k, value=v) for k, v in values])

    def publish_summary(self) -> None:
        header = Header(stamp=self.get_clock().now().to_msg())
        self.diagnostics.publish(DiagnosticArray(header=header, status=[self.summary()]))

    def on_exit(self, reason: str) -> None:
        if self.recorder is not None:
            self.recorder.close()
        status = self.summary()
        pending, base = self.meter.in_progress, self.base
        tail = (f"; the step under way since t = {base.origin_ns * 1e-9 + pending[0]:.3f} s is not reported"
                if pending and base else "")
        self.get_logger().info(f"at exit ({reason}): {status.message}{tail}; "
                               + ", ".join(f"{kv.key} {kv.value}" for kv in status.values))
        self.publish_summary()


def main(args: list[str] | None = None) -> int:
    return run_node(EnergyMonitor, args, executor=EXECUTOR)


if __name__ == "__main__":
    sys.exit(main())
