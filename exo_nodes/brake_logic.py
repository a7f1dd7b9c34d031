"""brake_logic: the knee-brake lifecycle node over ``exo_core.brake`` (contract: msgs_doc/brake_logic.md).

Every contact message is one core ``step``; a timer at ``stale_timeout / 2`` ticks the staleness check.
Commands go out latched on change, every core event on ``/diagnostics``, and a summary once a second.
Outside ``active`` the commanded state is both knees locked (phase ``safe``), published as such on every
transition out of ``active`` and on the way down (SIGINT/SIGTERM: ``on_exit``; plain publishers, which
work in every lifecycle state). Activation starts the logic afresh (``initial_state``: a restart fault).
Parameters are read on ``configure``; changes take effect at the next configure.
"""

from __future__ import annotations

import sys
from functools import partial

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Bool, String

from exo_core import brake as core
from exo_core.brake import BrakeConfig, Commands, FootSample, Inputs, Leg, validate_config
from exo_core.errors import ParameterError
from exo_nodes import brake_interface as bi
from exo_nodes._lifecycle import ExecutorKind, ExoLifecycleNode, run_node
from exo_nodes.parameters import config_from_node, declare_config

SUMMARY_PERIOD = 1.0  # s: the /diagnostics summary
# EventsExecutor: contact -> brake command p99 within the bare relay's (bench/bench_brake.py); the default
# SingleThreadedExecutor rebuilds a wait set over all ~25 entities of the node at every message.
EXECUTOR: ExecutorKind = "events"


class BrakeLogic(ExoLifecycleNode):
    def __init__(self) -> None:
        super().__init__("brake_logic")
        declare_config(self, BrakeConfig, validator=validate_config)
        self.status_name = self.get_fully_qualified_name().lstrip("/")
        self.brakes = {leg: self.create_publisher(Bool, bi.brake_topic(leg), bi.LATCHED_QOS) for leg in Leg}
        self.phase = self.create_publisher(String, bi.PHASE_TOPIC, bi.LATCHED_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, bi.DIAGNOSTICS_TOPIC, bi.DIAGNOSTICS_QOS)
        self.config, self.base = BrakeConfig(), bi.TimeBase(0)
        self.state: core.BrakeState | None = None  # the core's state while active, else None
        self.sent: Commands | None = None
        self.inputs: list = []
        self.ticker = None
        self.max_tick_gap = 0.0
        self.create_timer(SUMMARY_PERIOD, self.publish_summary)
        self.publish_commands(core.SAFE_COMMANDS)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.config = config_from_node(self, BrakeConfig, validator=validate_config)
            core.check_config(self.config)
        except ParameterError as exc:
            self.get_logger().error(f"configure: {exc}")
            return TransitionCallbackReturn.FAILURE
        matched = SubscriptionEventCallbacks(matched=lambda _: self.publish_summary())  # publisher came/went
        sub = partial(self.create_subscription, qos_profile=bi.CONTACT_QOS, event_callbacks=matched)
        self.inputs = [sub(WrenchStamped, bi.wrench_topic(leg), partial(self.on_wrench, leg)) for leg in Leg]
        self.inputs += [sub(Bool, bi.contact_topic(leg), partial(self.on_contact, leg)) for leg in Leg]
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.base = bi.TimeBase(self.get_clock().now().nanoseconds)
        self.state = core.initial_state(0.0)
        self.last_tick = self.max_tick_gap = 0.0  # s: the executor's worst delay shows here
        self.ticker = self.create_timer(self.config.stale_timeout / 2, self.on_tick)
        self.apply(Inputs(self.now()))
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop_logic()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.drop_inputs()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop_logic()
        self.drop_inputs()
        return TransitionCallbackReturn.SUCCESS

    def on_exit(self, reason: str) -> None:
        self.stop_logic(force=True)
        self.publish_summary(f"stopping ({reason})")

    def now(self) -> float:
        return self.base.seconds(self.get_clock().now().nanoseconds)

    def on_wrench(self, leg: Leg, msg: WrenchStamped) -> None:
        if self.state is not None:
            self.apply(Inputs(self.now(), (bi.wrench_sample(leg, msg, self.base),)))

    def on_contact(self, leg: Leg, msg: Bool) -> None:
        if self.state is not None:
            now = self.now()
            self.apply(Inputs(now, (FootSample(leg, now, contact=msg.data),)))

    def on_tick(self) -> None:
        if self.state is not None:
            now = self.now()
            self.max_tick_gap, self.last_tick = max(self.max_tick_gap, now - self.last_tick), now
            self.apply(Inputs(now))

    def apply(self, inputs: Inputs) -> None:
        assert self.state is not None
        self.state, commands, events = core.step(self.state, inputs, self.config)
        self.publish_commands(commands)
        if events:
            stamp = self.get_clock().now().to_msg()
            self.diagnostics.publish(bi.events_array(self.status_name, stamp, events, self.state))

    def publish_commands(self, commands: Commands, force: bool = False) -> None:
        """Publish what changed since the last call (everything when ``force``): brakes first, then phase."""
        old = None if force else self.sent
        for leg, pub in self.brakes.items():
            if old is None or commands.brake(leg) is not old.brake(leg):
                pub.publish(bi.brake_msg(commands.brake(leg)))
        if old is None or commands.phase is not old.phase:
            self.phase.publish(String(data=commands.phase.value))
        self.sent = commands

    def stop_logic(self, force: bool = False) -> None:
        if self.ticker is not None:
            self.destroy_timer(self.ticker)
            self.ticker = None
        self.state = None
        self.publish_commands(core.SAFE_COMMANDS, force)

    def drop_inputs(self) -> None:
        for sub in self.inputs:
            self.destroy_subscription(sub)
        self.inputs = []

    def publish_summary(self, lifecycle: str | None = None) -> None:
        extra = {f"{bi.PUBLISHERS}{sub.topic_name}": str(sub.get_publisher_count()) for sub in self.inputs}
        extra[bi.MAX_TICK_GAP] = f"{self.max_tick_gap:.6f}"
        self.diagnostics.publish(bi.summary_array(self.status_name, self.get_clock().now().to_msg(),
                                                  lifecycle or self.lifecycle_state, self.state,
                                                  self.sent or core.SAFE_COMMANDS, extra))


def main(args: list[str] | None = None) -> int:
    return run_node(BrakeLogic, args, executor=EXECUTOR)


if __name__ == "__main__":
    sys.exit(main())
