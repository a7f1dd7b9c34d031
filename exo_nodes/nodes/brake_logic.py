"""brake_logic: the knee-brake lifecycle node over a brake policy of ``exo_core.brake.policies`` (contract:
msgs_doc/brake_logic.md): ``policy`` ``contact`` (the foot loads) or ``predictive`` (also the knee and hip
encoders on ``exo/encoders`` and the planner's step from ``exo/reference``).

Every input message is one policy ``step``; a timer at ``stale_timeout / 2`` steps it when no input has
for that long (the staleness check). After each foot-load or encoder step the acknowledgement
(``exo/brake_ack``: the input's frame_id and stamp, and the commands in force) goes out, after the
commands: a lockstep simulator (the plant) runs its next tick once every reading it sent is
acknowledged. Commands go out latched on change and on the heartbeat topics (on change and every
``heartbeat_period`` of the steady clock, in every state: ``exo_core.brake.watchdog``), every core event
on ``/diagnostics``, and a summary once a second.

Hot path (contact message -> brake command, bench/bench_brake.py): the brake commands are published
first, straight from the callback; the phase and the step's /diagnostics events are *reported*
:data:`REPORT_DELAY` later (a one-shot steady-clock timer; in order), or with the next message once they
are :data:`REPORT_LATE` overdue (a flood keeps the timer waiting behind the messages), after that
message's brake commands. Transitions, the summary and a halt flush them at once.
Outside ``active`` the commanded state is both knees locked (phase ``safe``), all of it republished on
every transition out of ``active``, on cleanup and on a halt. A halt (:meth:`on_halt`: a signal, at once,
from the main thread; an exception in any callback, before anything else) locks both knees under the
node's lock, so no step in flight can publish after it, and stops the logic until the process exits.
Invalid lifecycle requests are refused with the reason (``exo_nodes.runtime.lifecycle``). Faults and
recoveries also go to ``/rosout`` with their reason (:func:`exo_nodes.interfaces.brake.log_level`).
Parameters are read on ``configure``; changes take effect at the next configure. A value out of its range is
refused when set; the cross-field rules are checked on the whole set when configure reads it (a parameter
file applied a value at a time, as ``ros2 param load`` does, is taken whole in any order).
"""

from __future__ import annotations

import sys
import threading
import time
from functools import partial

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from trajectory_msgs.msg import JointTrajectory

from exo_core.brake import machine as core
from exo_core.brake.machine import (
    NODE_DEFAULTS,
    Brake,
    BrakeConfig,
    BrakeState,
    Commands,
    Event,
    FootSample,
    Inputs,
    JointSample,
    Phase,
    StepPlan,
    validate_config,
)
from exo_core.brake.policies import Policy, PolicyConfig
from exo_core.brake.watchdog import HeartbeatConfig
from exo_core.common.errors import ParameterError
from exo_core.common.types import Leg
from exo_core.docs import leaves
from exo_core.monitor.references import spec_from_reference
from exo_nodes.interfaces import brake as bi
from exo_nodes.interfaces import walk as wi
from exo_nodes.interfaces.walk_msgs import reference_of
from exo_nodes.runtime.clocks import ClockCheck
from exo_nodes.runtime.lifecycle import ExecutorKind, ExoLifecycleNode, run_node
from exo_nodes.runtime.parameters import config_from_node, declare_config, on_set_parameters

SUMMARY_PERIOD = 1.0  # s: the /diagnostics summary
BRAKE_NAMES = {leaf.name for leaf in leaves(BrakeConfig)}
REPORT_DELAY = 0.001  # s (steady clock): phase and events go out this long after the brake commands
REPORT_LATE = 0.02  # s (steady clock): reports this overdue go out with the next message, after its commands
# EventsExecutor: each message dispatched directly; the default SingleThreadedExecutor rebuilds a wait set
# over all ~25 entities of the node at every message (contact -> brake command ~0.1 ms more at p50, and a
# longer tail: bench/bench_brake.py, bench/README.md).
EXECUTOR: ExecutorKind = "events"


class BrakeLogic(ExoLifecycleNode):
    def __init__(self) -> None:
        super().__init__("brake_logic")
        # each value is range-checked when set; the cross-field rules (load_off < load_on, ...) on the whole
        # set when it is used (configure), so a parameter file applied one value at a time (`ros2 param
        # load`) is taken whole, whatever its order; an inconsistent set meanwhile is a WARN line
        declare_config(self, NODE_DEFAULTS, validator=validate_config, validate_changes=False)
        self.add_on_set_parameters_callback(on_set_parameters(self, BrakeConfig))
        self.add_post_set_parameters_callback(self.on_parameters_set)
        declare_config(self, PolicyConfig)
        declare_config(self, HeartbeatConfig, read_only=True)
        heartbeat = config_from_node(self, HeartbeatConfig)
        self.status_name = self.get_fully_qualified_name().lstrip("/")
        self.lock = threading.RLock()  # one step, report, heartbeat or halt at a time (a halt: main thread)
        self.halted = False  # a signal or a callback error: both locked until the process exits
        self.halt_latency: float | None = None  # s: from the signal (or error) to both locked published
        self.brakes = {leg: self.create_publisher(Bool, bi.brake_topic(leg), bi.LATCHED_QOS) for leg in Leg}
        self.heartbeats = {leg: self.create_publisher(Bool, bi.heartbeat_topic(leg), bi.HEARTBEAT_QOS)
                           for leg in Leg}
        self.phase = self.create_publisher(String, bi.PHASE_TOPIC, bi.LATCHED_QOS)
        self.ack = self.create_publisher(JointState, bi.ACK_TOPIC, bi.ACK_QOS)
        self.ack_msg = bi.ack_msg("", 0, core.SAFE_COMMANDS)  # filled in and published again (no allocation)
        self.policy = Policy.contact()
        self.plan: StepPlan | None = None  # the planner's step, given to the policy with the next step
        self.last_step = 0.0  # s: clock time of the latest step (the watchdog steps after none for a while)
        self.diagnostics = self.create_publisher(DiagnosticArray, bi.DIAGNOSTICS_TOPIC, bi.DIAGNOSTICS_QOS)
        self.config, self.base = BrakeConfig(), bi.TimeBase(0)
        self.state: BrakeState | None = None  # the core's state while active, else None
        self.sent: Commands | None = None
        self.inputs: list = []
        self.ticker = None
        self.max_tick_gap = 0.0
        self.brake_msgs = {b: bi.brake_msg(b) for b in Brake}  # published as they are (never modified)
        self.clock_handle = self.get_clock().handle  # see clock_ns
        self.clocks = ClockCheck(self)  # one WARN if the foot loads' stamps are on another clock
        self.wrench_topics = {leg: self.resolve_topic_name(bi.wrench_topic(leg)) for leg in Leg}
        # reports due (phase changes, one step's events with its clock time and state), oldest first
        self.pending: list[Phase | tuple[int, tuple[Event, ...], BrakeState]] = []
        self.pending_since = 0.0  # s (time.monotonic): when the oldest pending report was queued
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.reporter = self.create_timer(REPORT_DELAY, self.report, autostart=False, clock=steady)
        self.summary = self.create_timer(SUMMARY_PERIOD, self.publish_summary)
        self.create_timer(heartbeat.heartbeat_period, self.on_heartbeat, clock=steady)
        self.publish_commands(core.SAFE_COMMANDS)
        self.get_logger().info("started: both knees locked (unconfigured)")

    def on_parameters_set(self, params: list) -> None:
        if any(p.name in BRAKE_NAMES for p in params):
            try:
                config_from_node(self, BrakeConfig, validator=validate_config)
            except ParameterError as exc:
                self.get_logger().warning(f"the parameters as they stand cannot be configured: {exc}")

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.config = config_from_node(self, BrakeConfig, validator=validate_config)
            self.policy = config_from_node(self, PolicyConfig).build(self.config)
            self.policy.check()
        except ParameterError as exc:
            self.get_logger().error(f"configure: {exc}")
            return TransitionCallbackReturn.FAILURE
        matched = SubscriptionEventCallbacks(matched=lambda _: self.publish_summary())  # publisher came/went
        sub = partial(self.create_subscription, qos_profile=bi.CONTACT_QOS, event_callbacks=matched)
        self.inputs = [sub(WrenchStamped, bi.wrench_topic(leg), partial(self.on_wrench, leg)) for leg in Leg]
        self.inputs += [sub(Bool, bi.contact_topic(leg), partial(self.on_contact, leg)) for leg in Leg]
        if self.policy.uses_joints:
            self.inputs.append(sub(JointState, bi.ENCODER_TOPIC, self.on_encoders))
            self.inputs.append(self.create_subscription(JointTrajectory, wi.REFERENCE_TOPIC,
                                                        self.on_reference, wi.LATCHED_QOS))
        self.get_logger().info(f"configured ({self.policy.kind.value} policy): inputs subscribed, both knees "
                               "locked until activated")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.base = bi.TimeBase(self.clock_ns())
        self.state = self.policy.initial(0.0)
        self.last_tick = self.max_tick_gap = 0.0  # s: the executor's worst delay shows here
        self.ticker = self.create_timer(self.config.stale_timeout / 2, self.on_tick)
        self.apply(self.clock_ns())
        self.report()
        self.get_logger().info("activated: the logic (re)started, both knees locked until a consistent "
                               "contact pattern is seen")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop_logic("deactivated")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.drop_inputs()
        self.stop_logic("cleaned up")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.drop_inputs()
        self.stop_logic("shut down (finalized)")
        self.destroy_timer(self.summary)  # finalized: nothing runs but the heartbeat (both locked)
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.drop_inputs()
        self.stop_logic("a transition failed (unconfigured again)")
        return TransitionCallbackReturn.SUCCESS

    def on_halt(self, reason: str, since: float) -> None:
        with self.lock:  # no timer is touched here: this may run in the main thread while the executor spins
            self.halted, self.state = True, None
            self.publish_commands(core.SAFE_COMMANDS, force=True, report=False)
            self.halt_latency = time.monotonic() - since
            self.flush()
        ms = self.halt_latency * 1e3
        self.get_logger().info(f"halted ({reason}): both knees locked, {ms:.2f} ms after it")

    def on_exit(self, reason: str) -> None:
        if not self.halted:
            self.on_halt(reason, time.monotonic())
        self.publish_summary(f"stopping ({reason})")

    def clock_ns(self) -> int:
        """The node clock (ROS time: simulated with ``use_sim_time``) in ns. Read through the clock's handle:
        ``Clock.now()`` builds a ``Time`` around the same reading, which costs ~3 us warm and ~35 us more
        with cold caches (measured), on every contact message before its brake command."""
        ns: int = self.clock_handle.get_now().nanoseconds
        return ns

    def on_wrench(self, leg: Leg, msg: WrenchStamped) -> None:
        if self.state is not None:
            handled, ns = (msg.header.frame_id, bi.stamp_ns(msg.header.stamp)), self.clock_ns()
            self.clocks.stamp(self.wrench_topics[leg], handled[1], ns)
            self.apply(ns, (bi.wrench_sample(leg, msg, self.base),), handled=handled)

    def on_encoders(self, msg: JointState) -> None:
        if self.state is not None:
            handled = (msg.header.frame_id, bi.stamp_ns(msg.header.stamp))
            self.apply(self.clock_ns(), joints=(bi.joint_sample(msg, self.base),), handled=handled)

    def on_reference(self, msg: JointTrajectory) -> None:
        own = self.policy.config
        legs = getattr(own, "thigh_length", 0.0) + getattr(own, "shin_length", 0.0)
        spec = spec_from_reference(reference_of(msg), legs)
        with self.lock:
            self.plan = StepPlan(spec.step_length, spec.step_duration)

    def on_contact(self, leg: Leg, msg: Bool) -> None:
        if self.state is not None:
            ns = self.clock_ns()
            self.apply(ns, (FootSample(leg, self.base.seconds(ns), contact=msg.data),))

    def on_tick(self) -> None:
        if self.state is not None:
            ns = self.clock_ns()
            now = self.base.seconds(ns)
            self.max_tick_gap, self.last_tick = max(self.max_tick_gap, now - self.last_tick), now
            if now - self.last_step >= self.policy.watchdog_period - 1e-9:  # no input stepped it for a while
                self.apply(ns)

    def apply(self, ns: int, samples: tuple[FootSample, ...] = (), joints: tuple[JointSample, ...] = (),
              handled: tuple[str, int] | None = None) -> None:
        """One policy step at clock time ``ns``: the brake commands now, then the acknowledgement of
        ``handled`` (the input's frame_id and stamp, ns); phase and events reported later."""
        with self.lock:
            if self.state is None:  # halted by the main thread since the callback started
                return
            overdue = bool(self.pending) and time.monotonic() - self.pending_since > REPORT_LATE
            now = self.base.seconds(ns)
            inputs = Inputs(now, samples, joints, self.plan)
            self.state, commands, events = self.policy.step(self.state, inputs)
            self.plan, self.last_step = None, now
            self.publish_commands(commands, report=overdue)
            if handled is not None:
                self.ack.publish(bi.ack_msg(*handled, commands, self.ack_msg))
            if events:
                self.queue((ns, events, self.state))
            if self.pending and self.reporter.is_canceled():
                self.reporter.reset()  # one shot: report() cancels it

    def on_heartbeat(self) -> None:
        with self.lock:
            commands = self.sent or core.SAFE_COMMANDS
            for leg, pub in self.heartbeats.items():
                pub.publish(self.brake_msgs[commands.brake(leg)])

    def publish_commands(self, commands: Commands, force: bool = False, report: bool = True) -> None:
        """Publish what changed since the last call (everything when ``force``): brakes at once (latched
        and heartbeat), then the phase after the pending reports (``report``: now, else with them, later)."""
        old = None if force else self.sent
        for leg, pub in self.brakes.items():
            if old is None or commands.brake(leg) is not old.brake(leg):
                msg = self.brake_msgs[commands.brake(leg)]
                pub.publish(msg)
                self.heartbeats[leg].publish(msg)
        if old is None or commands.phase is not old.phase:
            self.queue(commands.phase)
        self.sent = commands
        if report:
            self.report()

    def queue(self, item: Phase | tuple[int, tuple[Event, ...], BrakeState]) -> None:
        if not self.pending:
            self.pending_since = time.monotonic()
        self.pending.append(item)

    def report(self) -> None:
        """Publish the pending reports now (the report timer is cancelled until more are due)."""
        with self.lock:
            self.reporter.cancel()
            self.flush()

    def flush(self) -> None:
        """Publish the pending reports, oldest first: phase changes, and each step's events array."""
        pending, self.pending = self.pending, []
        for item in pending:
            if isinstance(item, Phase):
                self.phase.publish(String(data=item.value))
            else:
                ns, events, state = item
                self.diagnostics.publish(bi.events_array(self.status_name, bi.time_msg(ns), events, state))
                for e in events:
                    level = bi.log_level(e)  # one call site per severity: rclpy refuses to change it at one
                    if level == "error":
                        self.get_logger().error(f"{e.kind.value} at {e.time:.3f} s: {e.reason}")
                    elif level == "warning":
                        self.get_logger().warning(f"{e.kind.value} at {e.time:.3f} s: {e.reason}")

    def stop_logic(self, why: str = "") -> None:
        """Both knees locked, everything republished (brakes first), the logic stopped (``why``: logged)."""
        if self.ticker is not None:
            self.destroy_timer(self.ticker)
            self.ticker = None
        self.state = None
        self.publish_commands(core.SAFE_COMMANDS, force=not self.halted)  # a halt has published them all
        if why:
            self.get_logger().info(f"{why}: both knees locked")

    def drop_inputs(self) -> None:
        for sub in self.inputs:
            self.destroy_subscription(sub)
        self.inputs = []

    def publish_summary(self, lifecycle: str | None = None) -> None:
        self.report()  # the events before the summary that follows them
        extra = {f"{bi.PUBLISHERS}{sub.topic_name}": str(sub.get_publisher_count()) for sub in self.inputs}
        extra[bi.MAX_TICK_GAP] = f"{self.max_tick_gap:.6f}"
        if self.halt_latency is not None:
            extra[bi.HALT_LATENCY] = f"{self.halt_latency:.6f}"
        self.diagnostics.publish(bi.summary_array(self.status_name, self.get_clock().now().to_msg(),
                                                  lifecycle or self.lifecycle_state, self.state,
                                                  self.sent or core.SAFE_COMMANDS, extra))


def main(args: list[str] | None = None) -> int:
    return run_node(BrakeLogic, args, executor=EXECUTOR)


if __name__ == "__main__":
    sys.exit(main())
