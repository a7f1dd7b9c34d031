"""``ros2 bag record``'s options for the recorder node: its parameter table, the topic selection, the
command line turned into parameters.

One definition for ``exo record [TOPIC ...] [options]`` (:mod:`exo_cli.commands.record`) and
``ros2 run exo_nodes recorder [TOPIC ...] [options]`` (:mod:`exo_nodes.nodes.recorder`)::

    p = argparse.ArgumentParser(prog="recorder")
    add_record_arguments(p)
    argv = record_argv(p.parse_args(["-a", "-o", "out/walk"]))  # ["recorder", "--ros-args", "-p", ...]

The names and meanings are ``ros2 bag record``'s (Jazzy): positional topics, ``-a/--all`` (every topic and
service; hidden topics only with ``--include-hidden-topics``), ``--all-topics``, ``--all-services``,
``-e/--regex``, ``--exclude-regex``, ``--exclude-topics``, ``-o/--output``, ``-b/--max-bag-size`` (bytes),
``-d/--max-bag-duration`` (s),
``--storage-preset-profile`` (``zstd_fast``/``zstd_small``: zstd chunks, as rosbag2's MCAP plugin writes
them), ``--qos-profile-overrides-path``, ``--use-sim-time``, ``-p/--polling-interval`` (ms). Every problem
is one :class:`~exo_core.bag.errors.BagWriteError` sentence naming the option (argparse's own for a
malformed one).
"""

from __future__ import annotations

import argparse
import re
import time
from dataclasses import dataclass
from enum import Enum
from typing import Any

from exo_core.bag.errors import BagWriteError
from exo_core.bag.names import expand_topic
from exo_core.bag.services import SUFFIX
from exo_core.common.config import check, param
from exo_core.common.errors import ExoError


class Preset(Enum):
    """``--storage-preset-profile``: how chunks are written (rosbag2's MCAP presets that this writer has)."""

    NONE = "none"  # uncompressed chunks (the default)
    ZSTD_FAST = "zstd_fast"  # zstd, fastest level
    ZSTD_SMALL = "zstd_small"  # zstd, smallest output (slow)


#: zstd level of each compressed preset (libmcap's "Fastest" and "Slowest" zstd levels).
ZSTD_LEVEL = {Preset.ZSTD_FAST: 1, Preset.ZSTD_SMALL: 19}


@dataclass(frozen=True)
class RecordConfig:
    """The recorder node's scalar parameters (``topics``, ``exclude_topics``: string arrays)."""

    output: str = param("", "bag directory to write (it must not exist); empty: "
                            "rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory")
    all_topics: bool = param(False, "record every topic with a publisher (hidden ones only with "
                                    "include_hidden_topics)")
    all_services: bool = param(False, "record every service's events (its <service>/_service_event topic, "
                                      "published when the service has introspection on)")
    topics_regex: str = param("", "also record topics fully matching this regular expression; empty: none")
    exclude_regex: str = param("", "never record topics fully matching this regular expression; empty: none")
    include_hidden_topics: bool = param(False, "with all_topics or topics_regex: also hidden topics (a name "
                                               "part starting with _)")
    max_bag_size: int = param(0, "start a new file once a file has grown past this size; 0: never", "B", lo=0)
    max_bag_duration: float = param(0.0, "start a new file before a message this long (log time) after the "
                                         "file's first; 0: never", "s", lo=0.0)
    storage_preset_profile: Preset = param(Preset.NONE, "chunk compression: none, zstd_fast or zstd_small")
    qos_profile_overrides_path: str = param("", "YAML file of QoS profiles by topic name for the recording "
                                                "subscriptions (ros2 bag record's format); empty: none")
    polling_interval: float = param(0.1, "how often the graph is searched for new topics (wall time)", "s",
                                    lo=0.01, hi=60.0)
    chunk_size: int = param(4096, "a chunk is written once it holds this much (what a SIGKILL can lose)", "B",
                            lo=64, hi=1 << 30)
    flush_period: float = param(0.5, "a chunk is written once its first message is this old (wall time)", "s",
                                lo=0.001, hi=3600.0)


ARRAYS = {"topics": "record these topics (with topics_regex: either admits a topic)",
          "exclude_topics": "never record these topics"}


def _hidden(name: str) -> bool:
    return any(part.startswith("_") for part in name.split("/"))


@dataclass(frozen=True)
class Selection:
    """Which topics are recorded (rosbag2's record rules): the ``topics`` named, those fully matching
    ``regex``, or every one with ``all_topics``; never an excluded one; a hidden topic only when named or
    with ``include_hidden``; the services' event topics (``<service>/_service_event``) with
    ``all_services``."""

    topics: tuple[str, ...] = ()
    exclude_topics: tuple[str, ...] = ()
    regex: str = ""
    exclude_regex: str = ""
    all_topics: bool = False
    include_hidden: bool = False
    all_services: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "topics", tuple(expand_topic(t) for t in self.topics))
        object.__setattr__(self, "exclude_topics", tuple(expand_topic(t, "excluded topic")
                                                         for t in self.exclude_topics))
        for name, text in (("topics_regex (-e/--regex)", self.regex),
                           ("exclude_regex (--exclude-regex)", self.exclude_regex)):
            try:
                re.compile(text)
            except re.error as exc:
                raise BagWriteError(f"{name} {text!r} is not a regular expression: {exc}.") from None

    @property
    def empty(self) -> bool:
        """True when nothing is selected (no topics, no regex, not all)."""
        return not (self.topics or self.regex or self.all_topics or self.all_services)

    def allows(self, topic: str) -> bool:
        """True if ``topic`` is recorded."""
        if topic in self.exclude_topics or (self.exclude_regex and re.fullmatch(self.exclude_regex, topic)):
            return False
        if topic in self.topics:
            return True
        if topic.endswith(SUFFIX):  # a service's events: a hidden topic, recorded as a service
            return self.all_services
        if _hidden(topic) and not self.include_hidden:
            return False
        return self.all_topics or (bool(self.regex) and re.fullmatch(self.regex, topic) is not None)


def default_output(now: float | None = None) -> str:
    """rosbag2's default bag name: ``rosbag2_YYYY_MM_DD-HH_MM_SS`` (local time)."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S", time.localtime(now))


def add_record_arguments(p: argparse.ArgumentParser) -> None:
    """``ros2 bag record``'s options on ``p`` (the subset this recorder has; same names and meanings)."""
    p.add_argument("topics", nargs="*", default=[], metavar="TOPIC", help="topics to record")
    p.add_argument("-a", "--all", dest="all", action="store_true",
                   help="record every topic and every service (hidden topics only with "
                        "--include-hidden-topics)")
    p.add_argument("--all-topics", action="store_true", help="record every topic")
    p.add_argument("--all-services", action="store_true",
                   help="record every service's events (services with introspection on)")
    p.add_argument("-e", "--regex", default="", metavar="REGEX",
                   help="also record topics fully matching REGEX")
    p.add_argument("--exclude-regex", "-x", "--exclude", dest="exclude_regex", default="", metavar="REGEX",
                   help="never record topics fully matching REGEX")
    p.add_argument("--exclude-topics", nargs="+", default=[], metavar="TOPIC",
                   help="never record these topics")
    p.add_argument("--include-hidden-topics", action="store_true",
                   help="with -a or -e: also hidden topics (a name part starting with _)")
    p.add_argument("-o", "--output", default="", metavar="URI",
                   help="bag directory to write (default rosbag2_YYYY_MM_DD-HH_MM_SS)")
    p.add_argument("-s", "--storage", default="mcap", choices=["mcap"], help="storage plugin (mcap only)")
    p.add_argument("-b", "--max-bag-size", type=int, default=0, metavar="BYTES",
                   help="split: a new file once a file has grown past BYTES (0: never)")
    p.add_argument("-d", "--max-bag-duration", type=float, default=0.0, metavar="SECONDS",
                   help="split: a new file every SECONDS of log time (0: never)")
    p.add_argument("--storage-preset-profile", default="none", choices=[x.value for x in Preset],
                   help="chunk compression: zstd_fast or zstd_small (zstd chunks), none (default)")
    p.add_argument("--qos-profile-overrides-path", default="", metavar="FILE",
                   help="YAML file of QoS profiles by topic (ros2 bag record's format)")
    p.add_argument("--use-sim-time", action="store_true",
                   help="stamp messages with the /clock time they arrive at (the node's use_sim_time)")
    p.add_argument("-p", "--polling-interval", type=float, default=100.0, metavar="MS",
                   help="search the graph for new topics every MS milliseconds (default 100)")


def record_config(args: argparse.Namespace) -> RecordConfig:
    """The node's scalar parameters from the options (checked: ExoError with one sentence)."""
    ms = args.polling_interval
    if not 10.0 <= ms <= 60000.0:
        raise BagWriteError(f"-p/--polling-interval must be in [10, 60000] ms, got {ms:g}.")
    cfg = RecordConfig(output=args.output, all_topics=args.all_topics or args.all,
                       all_services=args.all_services or args.all, topics_regex=args.regex,
                       exclude_regex=args.exclude_regex, include_hidden_topics=args.include_hidden_topics,
                       max_bag_size=args.max_bag_size, max_bag_duration=args.max_bag_duration,
                       storage_preset_profile=Preset(args.storage_preset_profile),
                       qos_profile_overrides_path=args.qos_profile_overrides_path,
                       polling_interval=args.polling_interval / 1000.0)
    try:
        check(cfg)
    except ExoError as exc:
        flag = {"max_bag_size": "-b/--max-bag-size", "max_bag_duration": "-d/--max-bag-duration"}
        text = str(exc)
        for name, option in flag.items():
            text = text.replace(name, option) if text.startswith(name) else text
        raise BagWriteError(text) from None
    if Selection(tuple(args.topics), tuple(args.exclude_topics), cfg.topics_regex, cfg.exclude_regex,
                 cfg.all_topics, cfg.include_hidden_topics, cfg.all_services).empty:
        raise BagWriteError("nothing to record: name topics, or give -e/--regex, -a/--all, --all-topics or "
                            "--all-services.")
    if cfg.qos_profile_overrides_path:
        from exo_core.bag.qos import load_qos_overrides

        load_qos_overrides(cfg.qos_profile_overrides_path)
    return cfg


def record_argv(args: argparse.Namespace, prog: str = "exo record") -> list[str]:
    """The recorder node's command line (``prog --ros-args -p name:=value ...``) for the options; the ROS
    arguments in ``args.ros_args`` (if any) last."""
    cfg = record_config(args)
    defaults = RecordConfig()
    params: dict[str, Any] = {}
    for name in RecordConfig.__dataclass_fields__:
        value = getattr(cfg, name)
        if value != getattr(defaults, name):
            params[name] = value.value if isinstance(value, Enum) else value
    params.update({name: list(getattr(args, name)) for name in ARRAYS if getattr(args, name)})
    if args.use_sim_time:
        params["use_sim_time"] = True
    from exo_core.bag.play_args import _yaml  # the one spelling of a -p value

    argv = [prog, "--ros-args"]
    for name, value in params.items():
        argv += ["-p", f"{name}:={_yaml(value)}"]
    extra = list(getattr(args, "ros_args", []))
    return argv + (extra[1:] if extra[:1] == ["--ros-args"] else extra)
