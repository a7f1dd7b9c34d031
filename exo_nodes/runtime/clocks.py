"""A node on the wrong clock, said once: its own time and the stamps it receives are far apart.

In the walking graph every node runs on the plant's ``/clock`` (``use_sim_time:=true``). A node started
without it reads the wall clock (~1.8e9 s since 1970) while the plant stamps its messages in simulated time
(seconds since the start), so timeouts and debounces measured against the node's clock mean nothing. Call
:meth:`ClockCheck.stamp` with each stamped input; the first one more than :data:`GAP` from the node's clock
gets one WARN line naming the node, the topic and the fix::

    check = ClockCheck(node)
    check.stamp(topic_name, stamp_ns, now_ns)   # in a subscription callback; free after it has warned

The plant *is* the clock (``ClockCheck(node, is_clock=True)``, ``now_ns`` its simulated time): an input
far from it comes from a publisher on another clock, which the line names (the planner started without
``use_sim_time`` stamps its reference with the wall clock). A latched message can arrive before discovery
has named its publisher: the warning then waits for the name (:meth:`ClockCheck.retry`, from a timer).
"""

from __future__ import annotations

import time

from rclpy.node import Node

GAP = 3600.0  # s: further apart than any latency, closer than simulated time to the wall clock's epoch
NAMING = 5.0  # s: the longest wait for discovery to name a publisher before the warning says "unknown"


class ClockCheck:
    """Warns once when a stamped input and the node's clock are on different time bases."""

    def __init__(self, node: Node, is_clock: bool = False) -> None:
        self.node = node
        self.is_clock = is_clock
        self.warned = False
        self.pending: tuple[str, float, float] | None = None  # (topic, gap, deadline): naming its publisher

    def publishers(self, topic: str) -> str | None:
        """The nodes publishing ``topic`` (resolved): fully qualified, comma separated; None while
        discovery has not named them yet (no publisher seen, or a node name still unknown)."""
        infos = self.node.get_publishers_info_by_topic(topic)
        names = sorted({f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos})
        return ", ".join(names) if names and not any("_UNKNOWN_" in n for n in names) else None

    def retry(self, wall: float | None = None) -> None:
        """Name the publisher of a pending warning (:meth:`stamp` with ``is_clock``) once discovery knows
        it, or say "unknown" after :data:`NAMING` s; call it from a timer (cheap when nothing pends)."""
        if self.pending is None:
            return
        topic, gap, deadline = self.pending
        who = self.publishers(topic)
        if who is None and (time.monotonic() if wall is None else wall) < deadline:
            return
        self.pending = None
        self.node.get_logger().warning(
            f"{topic} is stamped {-gap:.3g} s from the simulated time {self.node.get_fully_qualified_name()} "
            f"publishes on /clock: its publisher ({who or 'unknown'}) runs on another clock; start it with "
            "-p use_sim_time:=true, as every node of the graph")

    def stamp(self, topic: str, stamp_ns: int, now_ns: int) -> None:
        """One input on ``topic`` (relative or resolved) stamped ``stamp_ns`` arriving at clock time
        ``now_ns`` (a zero stamp says nothing)."""
        if self.warned or stamp_ns == 0:
            return
        gap = (now_ns - stamp_ns) * 1e-9
        if abs(gap) < GAP:
            return
        self.warned = True
        topic = self.node.resolve_topic_name(topic)
        sim = bool(self.node.get_parameter("use_sim_time").value)
        name = self.node.get_fully_qualified_name()
        if self.is_clock:  # named when discovery knows the publisher (a latched message can come first)
            self.pending = (topic, gap, time.monotonic() + NAMING)
            self.retry()
            return
        if gap > 0 and not sim:
            why = (f"{name} runs on the wall clock, but {topic} is stamped in simulated time ({gap:.3g} s "
                   "apart): start it with -p use_sim_time:=true, as every node of the graph")
        elif gap < 0 and sim:
            why = (f"{name} runs on simulated time (use_sim_time), but {topic} is stamped with the wall "
                   f"clock ({-gap:.3g} s ahead): its publisher should run on /clock too")
        else:
            why = (f"{name}: {topic} is stamped {gap:.3g} s from this node's clock (a publisher on another "
                   "clock?)")
        self.node.get_logger().warning(why)
