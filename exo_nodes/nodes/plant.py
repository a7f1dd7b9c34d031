"""plant: the simulated walker in simulated time, the clock of the graph (contract: msgs_doc/plant.md).

Solves its own plan from the gait parameters (the planner's, so both agree) and walks it with
:class:`exo_core.sim.lockstep.LockstepPlant` through its simulated sensors (``sensors.*``: a device
profile): per tick, from one sensor instant to the next, it publishes ``/clock``, the sensor readings
that arrive then (the insoles' foot wrenches, with ``encoders`` the knee and hip encoders), the joint
states (markers at ~30 Hz), and on ``/diagnostics`` the plant's events and each completed step. With the
exoskeleton and ``lockstep`` each tick waits until the brake logic has acknowledged every reading sent
(``exo/brake_ack``, which carries its commands; exo_core.sim.lockstep); otherwise brake commands act as
they arrive on their latched topics (the brakes' own delays aside). Ticks run on a steady-clock timer,
paced at ``real_time_factor``. With the exoskeleton the walk starts once the brake logic is there (its
latched commands received, the sensor topics subscribed, with lockstep its acknowledgement matched) and
``paused`` is false. The planner's ``exo/reference`` gives (L, T): a different one is re-solved here,
warm-started, and walked from the next step (re-solving stops simulated time meanwhile); its
difference from this solution is logged. After a fall or the last of ``steps`` the plant stops
integrating and republishes the last state once a second.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import replace
from functools import partial

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from exo_core.common.errors import ExoError
from exo_core.common.types import Leg
from exo_core.docs import leaves
from exo_core.gait.planning import GaitPlanner, GaitRequest, plan_summary
from exo_core.monitor.references import (
    ds_points,
    reference_difference,
    reference_samples,
    spec_from_reference,
)
from exo_core.sim.lockstep import LockstepPlant, Pacer, PlantRunConfig, Tick, sim_ns
from exo_core.sim.plant import Plant, PlantConfig, PlantSample
from exo_core.sim.sensors import ENCODERS, Reading, foot_source, source
from exo_nodes.interfaces import brake as bi
from exo_nodes.interfaces import walk as wi
from exo_nodes.interfaces import walk_msgs as m
from exo_nodes.runtime.clocks import ClockCheck
from exo_nodes.runtime.lifecycle import ExecutorKind, run_node
from exo_nodes.runtime.parameters import config_from_node, declare_config
from exo_nodes.runtime.startup import load_kernels

TABLES = (GaitRequest, PlantConfig, PlantRunConfig)
NAMES = {leaf.name for table in TABLES for leaf in leaves(table)}
RUNTIME = ("paused", "real_time_factor")  # the parameters that may change while the plant runs
FIXED = ("{} is read at start-up: restart the plant to change it (its gait follows the planner's reference "
         "topic).")
BATCH = 0.02  # s of wall time: longest run of ticks in one callback
# EventsExecutor: in lockstep each tick starts from the acknowledgement's callback, dispatched directly; the
# SingleThreadedExecutor rebuilds its wait set at every message (bench/bench_graph.py, bench/README.md).
EXECUTOR: ExecutorKind = "events"


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__("plant")
        m.allow_max(self, "real_time_factor")
        if self.get_parameter("use_sim_time").value:  # it would listen to its own /clock at every tick
            self.set_parameters([Parameter("use_sim_time", value=False)])
            self.get_logger().info("use_sim_time ignored: the plant is the clock (its timers are steady)")
        for table in TABLES:
            declare_config(self, table, validate_changes=False)
        self.request, config = config_from_node(self, GaitRequest), config_from_node(self, PlantConfig)
        self.run = config_from_node(self, PlantRunConfig)
        os.nice(self.run.nice)
        self.planner = GaitPlanner()
        load_kernels(self.get_logger().info, "flow", "double-support", "plant")  # status lines (exo launch)
        solver, self.plan = self.planner.solve(self.request, config.friction)
        self.sim = LockstepPlant(Plant(solver, self.plan, config), self.run)
        self.pacer, self.status = Pacer(self.run.real_time_factor), self.get_fully_qualified_name()[1:]
        self.started, self.walk_wall, self.last_wall = False, 0.0, time.monotonic()
        self.released = False  # the lockstep was released (the brake logic stopped acknowledging): warned
        pub, self.messages = self.create_publisher, m.StateMessages()
        self.clock = pub(ClockMsg, wi.CLOCK_TOPIC, wi.CLOCK_QOS)
        self.joints = pub(JointState, wi.JOINT_STATES_TOPIC, wi.STREAM_QOS)
        self.wrenches = {leg: pub(WrenchStamped, bi.wrench_topic(leg), wi.STREAM_QOS) for leg in Leg}
        self.inputs = {foot_source(leg): pub_ for leg, pub_ in self.wrenches.items()}  # by reading source
        if self.run.encoders:
            self.inputs[ENCODERS] = pub(JointState, bi.ENCODER_TOPIC, wi.STREAM_QOS)
        self.last_readings: list = []  # the last tick's readings (sent again for a late brake logic)
        self.markers = pub(MarkerArray, wi.MARKERS_TOPIC, wi.STREAM_QOS)
        self.ds = pub(JointTrajectory, wi.DS_APPLIED_TOPIC, wi.EVENT_QOS)
        self.diagnostics = pub(DiagnosticArray, bi.DIAGNOSTICS_TOPIC, bi.DIAGNOSTICS_QOS)
        for leg in Leg:
            self.create_subscription(Bool, bi.brake_topic(leg), partial(self.on_brake, leg), bi.LATCHED_QOS)
        self.acks = self.create_subscription(JointState, bi.ACK_TOPIC, self.on_ack, bi.ACK_QOS)
        self.create_subscription(JointTrajectory, wi.REFERENCE_TOPIC, self.on_reference, wi.LATCHED_QOS)
        self.clocks = ClockCheck(self, is_clock=True)  # one WARN for a planner stamping on another clock
        self.add_on_set_parameters_callback(self.on_set)
        self.add_post_set_parameters_callback(self.on_changed)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.001, self.on_timer, clock=steady)
        self.create_timer(1.0, self.on_summary, clock=steady)
        self.publish_state(markers=True)
        self.get_logger().info(plan_summary(self.plan) + ("; waits for the brake logic" * self.request.exo))

    def on_brake(self, leg: Leg, msg: Bool) -> None:
        if self.request.exo:
            self.sim.command(leg, msg.data)
            self.on_timer()

    def on_ack(self, msg: JointState) -> None:
        origin, stamp, commands = bi.ack_of(msg)
        self.sim.acknowledge(origin, stamp, commands, time.monotonic())
        self.on_timer()

    def on_reference(self, msg: JointTrajectory) -> None:
        self.clocks.stamp(wi.REFERENCE_TOPIC, bi.stamp_ns(msg.header.stamp), sim_ns(self.sim.plant.time))
        ref = m.reference_of(msg)
        spec = spec_from_reference(ref, self.sim.plant.biped.leg_length)
        if spec != self.plan.spec:
            try:
                self.request = replace(self.request, step_length=spec.step_length,
                                       step_duration=spec.step_duration,
                                       trunk_lean=math.radians(spec.trunk_angle))
                _, self.plan = self.planner.solve(self.request, self.sim.plant.config.friction)
            except ExoError as exc:
                self.get_logger().error(f"the planner's reference cannot be walked here: {exc}")
                return
            self.sim.plant.set_plan(self.plan)
            self.get_logger().info(f"from the next step: {plan_summary(self.plan)}")
        dp, dv = reference_difference(reference_samples(self.plan), ref)
        self.get_logger().info(f"the planner's reference differs from this plant's plan by {dp:.2e} rad, "
                               f"{dv:.2e} rad/s at most")

    def on_set(self, params: list[Parameter]) -> SetParametersResult:
        fixed = [p.name for p in params if p.name in NAMES and p.name not in RUNTIME
                 and p.value != self.get_parameter(p.name).value]  # a file's unchanged values pass
        if fixed:
            return SetParametersResult(successful=False, reason=FIXED.format(fixed[0]))
        try:
            m.proposed(self, PlantRunConfig, params)
        except ExoError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def on_changed(self, params: list[Parameter]) -> None:
        self.run = config_from_node(self, PlantRunConfig)
        self.pacer = Pacer(self.run.real_time_factor)
        self.pacer.restart(time.monotonic(), self.sim.plant.time)

    def ready(self, now: float) -> bool:
        if not self.started and not self.run.paused and (not self.request.exo or (
                set(self.sim.received) == set(Leg)
                and all(p.get_subscription_count() for p in self.inputs.values())
                and (not self.sim.lockstep or self.acks.get_publisher_count()))):
            self.started = True  # the first tick publishes the state at the start again, with its readings
            self.pacer.restart(now, self.sim.plant.time)
            how = "in lockstep with" if self.sim.lockstep else "without lockstep to"
            self.get_logger().info(f"walking ({how} the brake logic)" if self.request.exo else "walking")
        return self.started and not self.run.paused and self.sim.running

    def on_timer(self) -> None:
        now = time.monotonic()
        self.clocks.retry(now)  # a pending wrong-clock warning, once its publisher is named
        if not self.ready(now):
            self.last_wall = now
            return
        end, sim = now + BATCH, self.sim
        while sim.running and now < end and self.pacer.due(now, sim.plant.time) and not sim.blocked(now):
            self.publish_tick(sim.tick())
            now = time.monotonic()
        if sim.stats.released is not None and not self.released:
            self.released = True
            self.get_logger().warning(f"{bi.ACK_TOPIC} silent for {self.run.ack_timeout:g} s: the brake "
                                      "logic is gone; walking on with the brakes as last commanded")
        self.walk_wall, self.last_wall = self.walk_wall + now - self.last_wall, now

    def publish_tick(self, tick: Tick) -> None:
        msgs = self.messages
        msgs.fill_clock(tick.stop.time)
        self.clock.publish(msgs.clock)
        self.publish_readings(tick.readings)  # what the brake logic answers: first, the rest after
        sample = self.publish_state(tick.markers, clock=False)
        for r in tick.records:
            if r.applied is not None:  # None: no feasible double support (the fall is reported below)
                self.ds.publish(m.ds_msg(ds_points(r.applied, r.stance), m.sim_time(r.applied.t_touchdown)))
        statuses = [m.event_status(self.status, e) for e in tick.events]
        statuses += [m.step_status(self.status, r) for r in tick.completed]
        if tick.ended:
            statuses.append(self.summary())
            if self.sim.plant.fallen:  # one call site per severity (rclpy)
                self.get_logger().error(statuses[-1].message)
            else:
                self.get_logger().info(statuses[-1].message)
        if statuses:
            self.diagnostics.publish(m.diagnostics(sample.time, statuses))

    def publish_readings(self, readings: list[Reading]) -> None:
        for r in readings:
            self.inputs[source(r.sample)].publish(self.messages.fill_reading(r))
        self.last_readings = readings

    def publish_state(self, markers: bool, clock: bool = True) -> PlantSample:
        plant, msgs = self.sim.plant, self.messages
        if clock:
            msgs.fill_clock(plant.time)
            self.clock.publish(msgs.clock)
        sample = plant.sample()
        msgs.fill_joints(sample)
        self.joints.publish(msgs.joints)
        if markers:
            self.markers.publish(m.markers_msg(sample))
        return sample

    def summary(self) -> DiagnosticStatus:
        return m.summary_status(self.status, self.sim, self.started, self.walk_wall)

    def on_summary(self) -> None:
        if not self.sim.running:  # the last state again
            self.publish_state(markers=True)
        elif self.started and self.sim.lockstep and self.sim.acked is None:  # a brake logic activated late
            self.publish_state(markers=True)
            self.publish_readings(self.last_readings)
        self.diagnostics.publish(m.diagnostics(self.sim.plant.time, [self.summary()]))

    def on_exit(self, reason: str) -> None:
        self.diagnostics.publish(m.diagnostics(self.sim.plant.time, [self.summary()]))


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args, executor=EXECUTOR)


if __name__ == "__main__":
    sys.exit(main())
