"""``exo record [TOPIC ...] [options]``: record topics of the ROS graph with ``ros2 bag record``'s options.

``exo record`` takes ``ros2 bag record``'s options (same names and meanings; see msgs_doc/recorder.md) and
runs the recorder node (:mod:`exo_nodes.nodes.recorder`) in this process with the options as its
parameters, so ``exo record -a -o walk`` is ``exo run recorder -p all_topics:=true -p output:=walk``. ROS
arguments for the node go after ``--ros-args``. The options are checked before ROS starts; every problem
is one line on stderr and exit status 2. SIGINT ends the recording and closes the bag.
"""

from __future__ import annotations

import argparse
from typing import Any

from exo_core.bag.record_args import add_record_arguments, record_argv


def add_parsers(sub: Any) -> None:
    """Register ``exo record`` on the ``exo`` subparsers object."""
    p = sub.add_parser("record", help="record topics of the ROS graph into a bag (ros2 bag record's options)",
                       description="Record topics into a rosbag2 MCAP bag, like `ros2 bag record` (same "
                                   "options, same meanings).")
    add_record_arguments(p)
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="ROS arguments for the recorder node (e.g. -r __node:=rec)")
    p.set_defaults(func=cmd_record)


def cmd_record(args: argparse.Namespace) -> int:
    """``exo record``: the node's exit status (0 after SIGINT/SIGTERM; 2 for bad input)."""
    from exo_nodes.runtime import registry

    return int(registry.load_main(registry.lookup("recorder"))(record_argv(args)))
