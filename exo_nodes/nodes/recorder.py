"""The recorder node: ``ros2 bag record`` for this suite (rosbag2 MCAP bags, the same options).

``ros2 run exo_nodes recorder -a -o walk`` or ``exo record -a -o walk``: every topic with a publisher
(or the topics named, or those matching ``-e``), recorded raw by :class:`exo_nodes.runtime.recorder.Recorder`
(QoS adapted to the publishers, small chunks flushed every ``flush_period`` so a SIGKILL loses little,
``exo bag recover`` for the rest), split by size or duration, zstd chunks with a ``zstd_*`` preset. The
parameters are :class:`exo_core.bag.record_args.RecordConfig` (read-only: set at start-up) and the string
arrays ``topics`` and ``exclude_topics``; ``use_sim_time:=true`` stamps messages with ``/clock``.
SIGINT/SIGTERM close the bag (last chunk, summary, ``metadata.yaml``). Contract: msgs_doc/recorder.md.
"""

from __future__ import annotations

import sys

from rclpy.node import Node

from exo_core.bag.qos import load_qos_overrides
from exo_core.bag.record_args import ARRAYS, ZSTD_LEVEL, RecordConfig, Selection, default_output
from exo_core.common.errors import ExoError
from exo_nodes.runtime.lifecycle import run_node
from exo_nodes.runtime.parameters import config_from_node, declare_config, options_as_parameters, string_array
from exo_nodes.runtime.recorder import Recorder


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        declare_config(self, RecordConfig, read_only=True)  # read at start-up
        cfg = self.cfg = config_from_node(self, RecordConfig)
        arrays = {name: string_array(self, name, doc) for name, doc in ARRAYS.items()}
        selection = Selection(tuple(arrays["topics"]), tuple(arrays["exclude_topics"]), cfg.topics_regex,
                              cfg.exclude_regex, cfg.all_topics, cfg.include_hidden_topics, cfg.all_services)
        self.recorder: Recorder | None = None
        if selection.empty:
            self.get_logger().warning("nothing to record (-p all_topics:=true, -p topics:=\"['/a']\" or "
                                      "-p topics_regex:=...): idle")
            return
        path = cfg.qos_profile_overrides_path
        overrides = load_qos_overrides(path) if path else {}
        self.recorder = Recorder(
            self, cfg.output or default_output(), chunk_size=cfg.chunk_size, flush_period=cfg.flush_period,
            discovery_period=cfg.polling_interval, allows=selection.allows,
            overrides={self.resolve_topic_name(k): v for k, v in overrides.items()},
            sim_time=bool(self.get_parameter("use_sim_time").value), max_file_size=cfg.max_bag_size,
            max_duration=round(cfg.max_bag_duration * 1e9),
            zstd_level=ZSTD_LEVEL.get(cfg.storage_preset_profile))
        self.get_logger().info(f"recording into {self.recorder.path}")

    def on_exit(self, reason: str) -> None:
        rec = self.recorder
        if rec is None:
            return
        rec.close()
        skipped = "".join(f"; not recorded: {t} ({why})" for t, why in rec.skipped.items())
        self.get_logger().info(f"{rec.writer.messages_written} messages recorded on {len(rec.counts)} topics "
                               f"into {rec.path} ({reason}){skipped}")


def command_line(argv: list[str]) -> list[str]:
    """``argv`` with ``ros2 bag record``'s topics and options turned into the node's parameters
    (:func:`~exo_nodes.runtime.parameters.options_as_parameters`)."""
    from exo_core.bag.record_args import add_record_arguments, record_argv

    return options_as_parameters(argv, "Record topics like `ros2 bag record` (same options); ROS "
                                       "arguments go after --ros-args.", add_record_arguments, record_argv)


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    try:
        argv = command_line(argv)
    except ExoError as exc:
        print(f"{argv[0]}: error: {exc}", file=sys.stderr)
        return 2
    return run_node(RecorderNode, argv)


if __name__ == "__main__":
    sys.exit(main())
