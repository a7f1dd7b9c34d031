"""``ros2 bag play``'s command line for the replay node: the options, checked, as node parameters.

One definition for ``exo replay BAG [options]`` (:mod:`exo_cli.commands.replay`) and
``ros2 run exo_nodes replay BAG [options]`` (:func:`exo_nodes.nodes.replay.main`)::

    p = argparse.ArgumentParser(prog="replay")
    add_play_arguments(p)
    argv = replay_argv(p.parse_args(["out/walk", "--rate", "2"]))  # ["replay", "--ros-args", "-p", ...]

Every problem is one :class:`~exo_core.bag.errors.PlaybackError` sentence (argparse's own for a malformed
option).
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from exo_core.bag.errors import PlaybackError
from exo_core.bag.names import parse_remaps
from exo_core.bag.playback import Progress, ReplayConfig, TopicFilter, validate_replay_config
from exo_core.bag.qos import load_qos_overrides
from exo_core.common.config import check


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number >= 0")
    return value


def _positive(text: str) -> float:
    value = _non_negative(text)
    if value == 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not > 0")
    return value


def add_play_arguments(p: argparse.ArgumentParser) -> None:
    """``ros2 bag play``'s positional BAG and options on ``p`` (same names and meanings)."""
    p.add_argument("bag", metavar="BAG", help="bag directory (metadata.yaml + .mcap files) or a bare .mcap")
    p.add_argument("-r", "--rate", type=_positive, default=1.0, help="playback rate (> 0, default 1)")
    p.add_argument("-l", "--loop", action="store_true", help="play again from the start at the end, forever")
    p.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="play only these topics")
    p.add_argument("--exclude-topics", nargs="+", default=[], metavar="TOPIC", help="never play these topics")
    p.add_argument("-e", "--regex", "--topics-regex", dest="regex", default="", metavar="REGEX",
                   help="also play topics fully matching REGEX (with --topics: either admits a topic)")
    p.add_argument("-x", "--exclude-regex", default="", metavar="REGEX",
                   help="never play topics fully matching REGEX")
    p.add_argument("-m", "--remap", nargs="+", default=[], metavar="OLD:=NEW",
                   help="publish recorded topic OLD as NEW")
    p.add_argument("--start-offset", type=_non_negative, default=0.0, metavar="SEC",
                   help="start this many seconds into the bag")
    p.add_argument("--playback-duration", type=_non_negative, default=None, metavar="SEC",
                   help="play this much bag time from the start (with --playback-until: the later end wins)")
    until = p.add_mutually_exclusive_group()
    until.add_argument("--playback-until", "--playback-until-sec", dest="until_sec", type=float, default=None,
                       metavar="SEC", help="play up to this bag time, seconds since the epoch")
    until.add_argument("--playback-until-nsec", dest="until_nsec", type=int, default=None, metavar="NSEC",
                       help="play up to this bag time, nanoseconds since the epoch")
    p.add_argument("-d", "--delay", type=_non_negative, default=0.0, metavar="SEC",
                   help="wait this long (wall time) before each pass")
    p.add_argument("-p", "--start-paused", action="store_true",
                   help="start paused (resume with the ~/resume or ~/toggle_paused service)")
    p.add_argument("--clock", type=_positive, nargs="?", const=40.0, default=0.0, metavar="HZ",
                   help="publish bag time on /clock at HZ (default 40 when given without a value)")
    p.add_argument("--qos-profile-overrides-path", default="", metavar="FILE",
                   help="YAML file of QoS profiles by topic (ros2 bag play's format)")
    p.add_argument("--progress", action="store_true",
                   help="show the progress line even when stderr is not a terminal")
    p.add_argument("--skip-unknown-types", action="store_true",
                   help="skip topics whose message package is not installed (a warning) instead of failing")
    p.add_argument("--allow-truncated", action="store_true",
                   help="play the intact part of a truncated bag instead of refusing it")
    p.add_argument("--realtime-priority", type=int, default=0, metavar="PRIO",
                   help="run the timing loop with SCHED_FIFO at PRIO (1-99; needs the permission)")


def replay_config(args: argparse.Namespace) -> ReplayConfig:
    """The node's scalar parameters from ``exo replay``'s options (checked: ExoError with one sentence)."""
    duration = -1.0 if args.playback_duration is None else args.playback_duration
    if args.until_nsec is not None:
        until = args.until_nsec
    elif args.until_sec is not None:
        until = round(args.until_sec * 1e9) if math.isfinite(args.until_sec) else -1
    else:
        until = -1
    cfg = ReplayConfig(bag=args.bag, rate=args.rate, loop=args.loop, topics_regex=args.regex,
                       exclude_regex=args.exclude_regex, start_offset=args.start_offset,
                       playback_duration=duration, playback_until_nsec=until, delay=args.delay,
                       start_paused=args.start_paused, clock=args.clock,
                       qos_profile_overrides_path=args.qos_profile_overrides_path,
                       skip_unknown_types=args.skip_unknown_types, allow_truncated=args.allow_truncated,
                       progress=Progress.ALWAYS if args.progress else Progress.AUTO,
                       realtime_priority=args.realtime_priority)
    check(cfg)
    problems = validate_replay_config(cfg)
    if not cfg.bag.strip():
        problems.insert(0, "BAG is empty: name a bag directory or an .mcap file.")
    if problems:
        raise PlaybackError(problems[0])
    TopicFilter(tuple(args.topics), tuple(args.exclude_topics), args.regex, args.exclude_regex)
    parse_remaps(args.remap)
    if cfg.qos_profile_overrides_path:
        load_qos_overrides(cfg.qos_profile_overrides_path)
    return cfg


def _yaml(value: Any) -> str:
    """A parameter value as ``-p name:=value`` wants it (YAML; strings quoted so nothing is reinterpreted)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_yaml(v) for v in value) + "]"
    return json.dumps(str(value))


def replay_argv(args: argparse.Namespace, prog: str = "exo replay") -> list[str]:
    """The replay node's command line (``prog --ros-args -p name:=value ...``) for the options; the
    ROS arguments in ``args.ros_args`` (if any) last."""
    cfg = replay_config(args)
    params: dict[str, Any] = {}
    defaults = ReplayConfig()
    for name in ReplayConfig.__dataclass_fields__:
        value = getattr(cfg, name)
        if value != getattr(defaults, name) or name == "bag":
            params[name] = value.value if isinstance(value, Progress) else value
    arrays = {"topics": args.topics, "exclude_topics": args.exclude_topics, "remap": args.remap}
    params.update({name: list(value) for name, value in arrays.items() if value})
    argv = [prog, "--ros-args"]
    for name, value in params.items():
        argv += ["-p", f"{name}:={_yaml(value)}"]
    extra = list(getattr(args, "ros_args", []))
    return argv + (extra[1:] if extra[:1] == ["--ros-args"] else extra)
