"""``exo replay BAG [options]``: play a bag into the ROS graph with ``ros2 bag play``'s options.

``exo replay`` takes ``ros2 bag play``'s options (same names and meanings; see msgs_doc/replay.md) and runs
the replay node (:mod:`exo_nodes.nodes.replay`) in this process with the options as its parameters, so
``exo replay B --rate 2`` is ``exo run replay -p bag:=B -p rate:=2.0``. ROS arguments for the node go after
``--ros-args``.
The options are checked before ROS starts; every problem is one line on stderr and exit status 2.
As with ``ros2 bag play``, list options (``--topics A B``) take every word up to the next option: put BAG
first, or end the list with ``--``.
"""

from __future__ import annotations

import argparse
from typing import Any

from exo_core.bag.play_args import add_play_arguments, replay_argv

__all__ = ["add_parsers", "cmd_replay", "replay_argv"]


def add_parsers(sub: Any) -> None:
    """Register ``exo replay`` on the ``exo`` subparsers object."""
    p = sub.add_parser("replay", help="play a bag into the ROS graph (ros2 bag play's options)",
                       description="Publish a bag's messages with their recorded timing and QoS, like "
                                   "`ros2 bag play` (same options, same meanings).")
    add_play_arguments(p)
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="ROS arguments for the replay node (e.g. -r __node:=player)")
    p.set_defaults(func=cmd_replay)


def cmd_replay(args: argparse.Namespace) -> int:
    """``exo replay``: the node's exit status (0 at the end of playback or after SIGINT; 2 for bad input)."""
    from exo_nodes.runtime import registry

    argv = replay_argv(args)
    return int(registry.load_main(registry.lookup("replay"))(argv))
