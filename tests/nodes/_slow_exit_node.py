"""A node whose cleanup takes a while, for testing exo_nodes.runtime.lifecycle's repeated signals (not part of
the suite).

Run as a process: ``python tests/nodes/_slow_exit_node.py [SECONDS]``. Its ``on_exit`` prints
``cleanup <reason>``, sleeps SECONDS (default 3) and prints ``cleanup done``, both on stdout.
"""

from __future__ import annotations

import sys
import time

from rclpy.node import Node

from exo_nodes.runtime.lifecycle import run_node

GIVEN = len(sys.argv) > 1 and not sys.argv[1].startswith("-")
SLEEP = float(sys.argv[1]) if GIVEN else 3.0


class SlowExit(Node):
    def __init__(self) -> None:
        super().__init__("slow_exit")

    def on_exit(self, reason: str) -> None:
        print(f"cleanup {reason}", flush=True)
        time.sleep(SLEEP)
        print("cleanup done", flush=True)


def main() -> int:
    return run_node(SlowExit, sys.argv[:1] + sys.argv[1 + GIVEN:])


if __name__ == "__main__":
    sys.exit(main())
