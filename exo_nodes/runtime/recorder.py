"""Record every topic of the graph into a rosbag2 bag (``exo_core.bag.writer.BagWriter``), from inside a node.

The energy monitor owns one (parameter ``bag``). What it does:

* **discovery**: every ``discovery_period`` s of wall time (a steady-clock timer: with ``use_sim_time`` a
  ROS timer would not run before ``/clock``) it lists the graph's topics (``get_topic_names_and_types``)
  and subscribes to each new one that has a publisher, *raw* (CDR bytes, nothing is deserialized).
* **QoS**: adapted to the publishers' offered profiles (``get_publishers_info_by_topic``) as rosbag2
  does (``exo_core.bag.qos.recording_qos``): reliable if every publisher is reliable (else best effort,
  which matches both), transient-local if every publisher is (so latched messages sent before the
  recorder joined arrive), else volatile; keep-last :data:`DEPTH`. A publisher that joins later with a
  weaker profile (best effort on a reliable subscription, volatile on a transient-local one) would not
  match: the subscription is then made again with the weaker profile (``exo_core.bag.qos.weaker``).
  The bag's ``offered_qos_profiles`` of a topic are the publishers'
  profiles when the topic is added to the bag, at subscription (``exo_core.bag.qos.qos_yaml``), so a topic
  without messages is in the bag too, as with rosbag2.
* **taps**: topics the node also reads (the monitor's joint states and double supports) are subscribed
  at once with the node's own QoS (made :data:`DEPTH` deep), and each message is handed, deserialized,
  to the node's callback: one subscription per topic, one copy on the wire.
* **times**: log time = the middleware's receive time, publish time = the source timestamp (both wall
  clock ns, as ``ros2 bag record`` without ``--use-sim-time``; with ``sim_time`` the log time is the
  node's clock, ``/clock``, when the message is taken); the sequence is the publication's sequence
  number. Simulated time is in the messages' headers and on ``/clock``, which is recorded like any topic.
  With ``message_info=False`` (for a node on the EventsExecutor, whose subscriptions cannot take the
  message info in rclpy 7.1.6: see ``exo_nodes.runtime.lifecycle``) log time and publish time are the wall
  clock
  when the callback runs (the EventsExecutor runs it as the message arrives) and the sequence is 0.
* **crash safety**: the writer's small chunks (``chunk_size``) and flushes (``flush_period`` of wall time,
  also from its background thread) bound what a SIGKILL loses; :meth:`close` (SIGINT/SIGTERM, via the
  node's ``on_exit``) writes the last chunk, the summary and ``metadata.yaml``.

* **selection** (the recorder node, ``exo record``): ``allows(topic)`` says which topics are recorded (all
  when None), ``overrides`` gives a topic's subscription QoS instead of the adapted one, and the writer's
  options (``max_file_size``, ``max_duration``, ``zstd_level``) pass through to ``BagWriter``.

A topic whose type is not installed here, or that has several types, is not recorded; it is reported in
:attr:`Recorder.skipped` (and on the node's ``/diagnostics``).
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription

from exo_core.bag.errors import BagError
from exo_core.bag.qos import PublisherQos, QosProfile, qos_yaml, recording_qos, weaker
from exo_core.bag.writer import BagWriter
from exo_nodes.interfaces.qos import deeper, recorded, to_rclpy

DEPTH = 1000  # keep-last depth of every recording subscription (~1 s of a 1 kHz stream; measured: with
# depth 100, a 1 kHz stream lost samples while the recorder subscribed to the graph's 16 topics)


@dataclass(frozen=True)
class Tap:
    """A topic the node reads too: its message class, QoS and callback (called with the message)."""

    msg_type: Any
    qos: QoSProfile
    callback: Callable[[Any], None]


def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type``, or of a service event ``pkg/srv/Name_Event`` (the ``Event`` of
    the service class); ImportError/AttributeError if it is not installed."""
    pkg, ns, name = type_name.split("/")
    if ns == "srv" and name.endswith("_Event"):
        return getattr(importlib.import_module(f"{pkg}.srv"), name[:-len("_Event")]).Event
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


@dataclass
class _Topic:
    name: str
    type: str
    msg_type: Any
    qos: QoSProfile
    subscription: Subscription
    tap: Tap | None = None
    offer: PublisherQos | None = None  # the adapted profile of a recording subscription (None: a tap's)
    declared: bool = False  # the bag's channel exists (add_topic: once a publisher is known)
    received: int = 0


class Recorder:
    """Records the graph of ``node`` into the bag directory ``path`` (module docstring)."""

    def __init__(self, node: Node, path: str | Path, *, chunk_size: int = 4096, flush_period: float = 0.5,
                 discovery_period: float = 0.25, taps: dict[str, Tap] | None = None,
                 message_info: bool = True, allows: Callable[[str], bool] | None = None,
                 overrides: Mapping[str, PublisherQos] | None = None, sim_time: bool = False,
                 **writer: Any) -> None:
        self.node = node
        self.message_info = message_info
        self.allows = allows
        self.overrides = dict(overrides or {})
        self.sim_time = sim_time
        self.writer = BagWriter(path, chunk_size=chunk_size, flush_period=flush_period,
                                library="exo_nodes.runtime.recorder (exo_core.bag)", **writer)
        self.topics: dict[str, _Topic] = {}
        self.skipped: dict[str, str] = {}  # topic -> why it is not recorded
        self.errors = 0  # messages the writer refused (logged once)
        self.closed = False
        for name, tap in (taps or {}).items():
            self._subscribe(node.resolve_topic_name(name), _type_name(tap.msg_type), tap.msg_type,
                            deeper(tap.qos, DEPTH), tap)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = node.create_timer(discovery_period, self.discover, clock=steady)
        self.discover()

    @property
    def path(self) -> Path:
        return self.writer.path

    def discover(self) -> None:
        """Subscribe to new topics; re-subscribe where a new publisher needs a weaker profile."""
        if self.closed:
            return
        for name, types in self.node.get_topic_names_and_types():
            if name in self.skipped or (self.allows is not None and not self.allows(name)):
                continue
            offered = [recorded(i.qos_profile) for i in self.node.get_publishers_info_by_topic(name)]
            if not offered:
                continue  # no publisher yet: nothing to match
            required = self.overrides.get(name) or recording_qos(offered, DEPTH)
            topic = self.topics.get(name)
            if topic is not None:
                if not topic.declared:
                    self._declare(topic, offered)
                if topic.offer is not None and name not in self.overrides and weaker(required, topic.offer):
                    self.node.destroy_subscription(topic.subscription)
                    topic.offer, topic.qos = required, to_rclpy(required)
                    topic.subscription = self._raw_subscription(name, topic.msg_type, topic.qos)
                continue
            if len(types) != 1:
                self._skip(name, f"several types: {', '.join(types)}")
                continue
            try:
                msg_type = message_class(types[0])
            except (ImportError, AttributeError, ValueError) as exc:
                self._skip(name, f"type {types[0]} is not installed here ({exc})")
                continue
            self._subscribe(name, types[0], msg_type, to_rclpy(required), None)
            self.topics[name].offer = required
            self._declare(self.topics[name], offered)

    def _declare(self, topic: _Topic, offered: list[QosProfile]) -> None:
        """The bag's channel of ``topic``, with the publishers' offered profiles."""
        try:
            self.writer.add_topic(topic.name, topic.type, qos_yaml(offered))
            topic.declared = True
        except BagError as exc:
            self._error(topic.name, exc)

    def _error(self, name: str, exc: BagError) -> None:
        self.errors += 1
        if self.errors == 1:
            self.node.get_logger().error(f"recording {name}: {exc}")

    def _skip(self, name: str, why: str) -> None:
        self.skipped[name] = why
        self.node.get_logger().warning(f"not recording {name}: {why}")

    def _subscribe(self, name: str, type_name: str, msg_type: Any, qos: QoSProfile, tap: Tap | None) -> None:
        sub = self._raw_subscription(name, msg_type, qos)
        self.topics[name] = _Topic(name, type_name, msg_type, qos, sub, tap)

    def _raw_subscription(self, name: str, msg_type: Any, qos: QoSProfile) -> Subscription:
        def on_message(data: bytes, info: dict[str, Any]) -> None:
            self._on_message(name, data, info)

        def on_data(data: bytes) -> None:
            self._on_message(name, data, {})
        # no QoS event handlers (rclpy adds two per subscription by default, for its incompatible-QoS and
        # -type warnings): each is an entity of the wait set SingleThreadedExecutor rebuilds at every wake-up,
        # the monitor's main cost at 4 kHz of messages; an incompatible publisher is handled above instead
        quiet = SubscriptionEventCallbacks(use_default_callbacks=False)
        return self.node.create_subscription(msg_type, name, on_message if self.message_info else on_data,
                                             qos, raw=True, event_callbacks=quiet)  # type: ignore[arg-type]

    def _on_message(self, name: str, data: bytes, info: dict[str, Any]) -> None:
        topic = self.topics[name]
        topic.received += 1
        if not self.closed:
            if not topic.declared:
                infos = self.node.get_publishers_info_by_topic(name)
                self._declare(topic, [recorded(i.qos_profile) for i in infos])
            recv = (self.node.get_clock().now().nanoseconds if self.sim_time else
                    int(info.get("received_timestamp") or time.time_ns()))
            src = int(info.get("source_timestamp") or recv)
            seq = int(info.get("publication_sequence_number") or 0) % 2**32
            try:
                self.writer.write(name, data, recv, src, sequence=seq)
            except BagError as exc:
                self._error(name, exc)
        if topic.tap is not None:
            topic.tap.callback(deserialize_message(data, topic.tap.msg_type))

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return self.writer.topic_counts

    def close(self) -> None:
        """Stop recording and finish the bag (last chunk, summary, metadata.yaml). Idempotent."""
        if self.closed:
            return
        self.closed = True
        self.node.destroy_timer(self.timer)
        self.writer.close()


def _type_name(msg_type: Any) -> str:
    """``pkg/msg/Type`` of a message class."""
    module = msg_type.__module__.split(".")
    return f"{module[0]}/msg/{msg_type.__name__}"
