"""replay: a bag's messages with their recorded timing and QoS, as ``ros2 bag play`` (msgs_doc/replay.md).

The schedule, the clock and the timing loop are :mod:`exo_core.bag.playback`'s. This node opens the bag,
makes one
publisher per played topic (the recorded type, imported from its name; the CDR bytes published as they are),
runs the :class:`~exo_core.bag.playback.Player` in a thread of its own and serves rosbag2's player controls as
std_srvs/Trigger services and the ``rate`` parameter. ``clock`` > 0 publishes bag time on ``/clock`` (steady
timer). At the end of playback the process exits (0) and the lateness of the timed publishes is logged (and
written to ``stats_file``). Bad input is one line on stderr and exit status 2; without a ``bag`` it idles.
Like ``ros2 bag play``, it takes the bag and the player's options on its command line
(``ros2 run exo_nodes replay BAG --rate 2 --clock``, :mod:`exo_core.bag.play_args`; ``--help`` lists them),
as the parameters they stand for, before any ``--ros-args``.
"""

from __future__ import annotations

import importlib
import json
import sys
import threading
import traceback
from functools import partial
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from std_srvs.srv import Trigger

from exo_core.bag import playback as pb
from exo_core.bag.msgdefs import message_definition, split_type_name, wheel_for_package
from exo_core.bag.names import parse_remaps
from exo_core.bag.qos import load_qos_overrides
from exo_core.bag.reader import open_bag
from exo_core.common.errors import ExoError
from exo_nodes.interfaces.qos import to_rclpy
from exo_nodes.runtime.lifecycle import run_node
from exo_nodes.runtime.parameters import config_from_node, declare_config, options_as_parameters, string_array

RUNTIME = ("rate",)  # the one parameter that changes a playback under way; the others are read at start-up

CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # rclcpp::ClockQoS, rclpy's /clock
ARRAYS = {"topics": "play only these topics (recorded names; with topics_regex: either admits a topic)",
          "exclude_topics": "never play these topics", "remap": "publish recorded topics as others: old:=new"}
PROGRESS_PERIOD, PLAY_NEXT_TIMEOUT, JOIN_TIMEOUT, SWITCH_INTERVAL = 0.25, 5.0, 2.0, 0.0005  # s


def message_class(type_name: str, topic: str, recorded_hash: str) -> tuple[Any, str]:
    """The Python class of ``pkg/msg/Type``, and a warning when the installed definition is another."""
    pkg, ns, name = split_type_name(type_name)
    try:
        cls = getattr(importlib.import_module(f"{pkg}.{ns}"), name)
    except ModuleNotFoundError:
        raise ExoError(f"{topic}: message package {pkg!r} (type {type_name}) is not installed; install it "
                       f"with `pip install {wheel_for_package(pkg)}`, or skip such topics with "
                       "--skip-unknown-types (-p skip_unknown_types:=true)") from None
    except AttributeError:
        raise ExoError(f"{topic}: the installed package {pkg!r} has no type {type_name}") from None
    try:
        installed = message_definition(type_name).type_hash
    except ExoError:
        installed = ""
    if recorded_hash and installed and recorded_hash != installed:
        return cls, (f"{topic}: recorded as another {type_name} than the installed one ({recorded_hash} vs "
                     f"{installed}); subscribers may misread it")
    return cls, ""


class Replay(Node):
    def __init__(self) -> None:
        super().__init__("replay")
        declare_config(self, pb.ReplayConfig, validator=pb.validate_replay_config, runtime=RUNTIME)
        cfg = self.cfg = config_from_node(self, pb.ReplayConfig, validator=pb.validate_replay_config)
        arrays = {name: string_array(self, name, doc) for name, doc in ARRAYS.items()}
        self.player: pb.Player | None = None
        self.failure, self.status = "", 2  # what ended playback early, and the exit status for it
        if not cfg.bag:
            self.get_logger().warning("no bag to play (-p bag:=PATH): idle")
            return
        selection = pb.TopicFilter(tuple(arrays["topics"]), tuple(arrays["exclude_topics"]), cfg.topics_regex,
                                   cfg.exclude_regex)
        path = cfg.qos_profile_overrides_path
        overrides = load_qos_overrides(path) if path else {}
        self.bag = open_bag(cfg.bag, allow_truncated=cfg.allow_truncated)
        plans, warnings = pb.plan_topics(self.bag.info.topics, selection, parse_remaps(arrays["remap"]),
                                         overrides)
        self.pubs, played = {}, []
        for p in plans:
            try:
                cls, warning = message_class(p.type, p.topic, self.bag.topics[p.topic].type_hash)
            except ExoError as exc:
                if not cfg.skip_unknown_types:
                    raise
                warnings.append(f"skipped {exc}")
                continue
            warnings += [warning] if warning else []
            self.pubs[p.topic] = self.create_publisher(cls, p.output, to_rclpy(p.qos))
            played.append(p)
            note = f" ({p.qos_note})" if p.qos_note else ""
            self.get_logger().info(f"{p.topic} -> {p.output} [{p.type}] {p.count} messages, QoS "
                                   f"{p.qos.describe()}{note}")
        for w in warnings:
            self.get_logger().warning(w)
        self.window = w = pb.playback_window(self.bag.info.start_ns, cfg)
        self.end_ns = w.until_ns if w.until_ns >= 0 else self.bag.info.end_ns
        self.player = player = pb.Player(pb.schedule(self.bag, played, w, loop=cfg.loop, delay=cfg.delay),
                                         self.publish, start_ns=w.start_ns, rate=cfg.rate,
                                         start_paused=cfg.start_paused, spin_margin=cfg.spin_margin)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if cfg.clock > 0:
            self.clock_pub = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS)
            self.create_timer(1.0 / cfg.clock, self.publish_clock, clock=steady)
        self.progress = cfg.progress is pb.Progress.ALWAYS or (cfg.progress is pb.Progress.AUTO
                                                               and sys.stderr.isatty())
        if self.progress:
            self.create_timer(PROGRESS_PERIOD, self.show_progress, clock=steady)
        for name, action in (("pause", player.pause), ("resume", player.resume),
                             ("toggle_paused", player.toggle_paused), ("is_paused", lambda: None),
                             ("play_next", lambda: player.play_next(PLAY_NEXT_TIMEOUT))):
            self.create_service(Trigger, f"~/{name}", partial(self.on_control, name, action))
        self.add_post_set_parameters_callback(self.on_parameters)
        self.finished = self.create_guard_condition(self.on_finished)
        self.thread = threading.Thread(target=self.play, name="replay", daemon=True)
        self.thread.start()

    def publish(self, item: pb.Item) -> None:
        self.pubs[item.topic].publish(item.data)

    def play(self) -> None:
        assert self.player is not None
        # Another thread holding the GIL (a timer callback, a service) keeps it up to the switch interval
        # (5 ms by default) before the timing loop gets it back: 0.5 ms bounds that wait.
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL))
        try:
            for w in pb.prepare_timing_thread(self.cfg.realtime_priority):
                self.get_logger().warning(w)
            self.player.run()
        except ExoError as exc:  # e.g. a damaged chunk met while reading
            self.failure = str(exc)
        except Exception as exc:  # noqa: BLE001 - reported, and the process exits 1
            self.failure, self.status = f"playback failed: {exc!r}", 1
            self.get_logger().error(f"playback failed:\n{traceback.format_exc().rstrip()}")
        finally:
            self.finished.trigger()

    def on_finished(self) -> None:  # playback ended: leave spin; run_node then stops the node (on_exit)
        if self.player is not None and self.player.done and self.executor is not None:
            self.executor.shutdown(timeout_sec=0)

    def on_control(self, name: str, action: Any, request: Trigger.Request, response: Trigger.Response) -> Any:
        assert self.player is not None
        result, paused = action(), self.player.paused
        state = "done" if self.player.done else "paused" if paused else "playing"
        if name == "play_next":
            response.success = result is not None
            response.message = f"{result.output} at {result.time_ns}" if result else f"none ({state})"
        else:  # pause/resume: success if the state changed; is_paused: success = paused
            response.success = paused if name == "is_paused" else bool(result) or name == "toggle_paused"
            response.message = state
        return response

    def on_parameters(self, params: list[Parameter]) -> None:
        for p in params:
            if p.name == "rate" and self.player is not None:
                self.player.set_rate(float(p.value))

    def publish_clock(self) -> None:
        assert self.player is not None
        self.clock_pub.publish(ClockMsg(clock=Time(nanoseconds=self.player.bag_time()).to_msg()))

    def show_progress(self, end: str = "") -> None:
        assert self.player is not None
        sys.stderr.write("\r\x1b[K" + pb.progress_line(self.player, self.window.start_ns, self.end_ns) + end)
        sys.stderr.flush()

    def on_exit(self, reason: str) -> None:
        p = self.player
        if p is None:
            return
        p.stop()
        self.thread.join(JOIN_TIMEOUT)
        if self.progress:
            self.show_progress("\n")
        stats = p.stats()
        self.get_logger().info(f"{p.published} messages published; {stats.format()}")
        if self.cfg.stats_file:
            with open(self.cfg.stats_file, "w", encoding="utf-8") as f:
                json.dump({**vars(stats), "published": p.published, "passes": p.loop + 1, "reason": reason,
                           "elapsed_s": (p.last_publish_ns - p.first_publish_ns) / 1e9}, f)


def command_line(argv: list[str]) -> list[str]:
    """``argv`` with ``ros2 bag play``'s positional BAG and options turned into the node's parameters
    (:func:`~exo_nodes.runtime.parameters.options_as_parameters`)."""
    from exo_core.bag.play_args import add_play_arguments, replay_argv

    return options_as_parameters(argv, "Play a bag like `ros2 bag play` (same options); ROS arguments go "
                                       "after --ros-args.", add_play_arguments, replay_argv)


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    try:
        argv = command_line(argv)
    except ExoError as exc:
        print(f"{argv[0]}: error: {exc}", file=sys.stderr)
        return 2
    args = argv
    nodes: list[Replay] = []

    def make() -> Replay:
        nodes.append(Replay())
        return nodes[-1]

    status = run_node(make, args)
    if status == 0 and nodes and nodes[0].failure:
        print(f"{sys.argv[0] if args is None else args[0]}: error: {nodes[0].failure}", file=sys.stderr)
        return nodes[0].status
    return status


if __name__ == "__main__":
    sys.exit(main())
