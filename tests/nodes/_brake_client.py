"""Test-side ends of a running brake_logic node: foot-load publishers fed by a thread, output inboxes.

Independent of the scenario runner (``exo_nodes.runtime.scenario_runner``): only the interface module's names
and profiles are shared, so a test here checks the node, not the runner.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from _harness import DISCOVERY_TIMEOUT, Inbox, NodeProcess, wait_for
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, String

from exo_core.brake.machine import Brake, Phase
from exo_core.common.types import Leg
from exo_nodes.interfaces import brake as bi

# Deep, latched readers: every command change is kept, and a late joiner gets the latest.
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
RATE_HZ = 200.0
STATUS = "brake_logic"  # the node's status name (root namespace)


class BrakeClient:
    """Publishers of both feet's loads (a feeder thread at 200 Hz) and inboxes of the node's outputs."""

    def __init__(self, ros, name: str = "brake_client") -> None:
        self.node = ros.node(name)
        self.brakes = {leg: Inbox() for leg in Leg}
        self.phase, self.diagnostics = Inbox(), Inbox()
        sub = self.node.create_subscription
        self.outputs = [sub(Bool, bi.brake_topic(leg), self.brakes[leg], OUTPUT_QOS) for leg in Leg]
        self.outputs.append(sub(String, bi.PHASE_TOPIC, self.phase, OUTPUT_QOS))
        sub(DiagnosticArray, bi.DIAGNOSTICS_TOPIC, self.diagnostics, 1000)
        self.wrench = {leg: self.node.create_publisher(WrenchStamped, bi.wrench_topic(leg), bi.CONTACT_QOS)
                       for leg in Leg}
        self.loads = {Leg.LEFT: 350.0, Leg.RIGHT: 350.0}  # what the feeder publishes (N)
        self.stamps: dict[Leg, int | None] = {Leg.LEFT: None, Leg.RIGHT: None}  # a fixed stamp (ns), else now
        self.injected: list[tuple[Leg, float]] = []  # one-off loads, published by the feeder in turn

    # --- outputs ---------------------------------------------------------------------------------------

    def commands(self) -> tuple[Brake, Brake, Phase] | None:
        """The latest (left, right, phase) received, None until all three came."""
        left, right, phase = (self.brakes[Leg.LEFT].messages, self.brakes[Leg.RIGHT].messages,
                              self.phase.messages)
        if not (left and right and phase):
            return None
        return bi.brake_of(left[-1]), bi.brake_of(right[-1]), Phase(phase[-1].data)

    def wait_commands(self, left: Brake, right: Brake, phase: Phase,
                      timeout: float = DISCOVERY_TIMEOUT) -> None:
        wait_for(lambda: self.commands() == (left, right, phase), timeout,
                 f"left {left.value}, right {right.value}, phase {phase.value} (latest: {self.commands()})")

    def statuses(self, kind: str) -> list[tuple[int, DiagnosticStatus]]:
        """(array index, status) of the node's statuses of ``kind`` (bi.EVENT or bi.SUMMARY), in order."""
        return [(i, s) for i, a in enumerate(list(self.diagnostics.messages)) for s in a.status
                if s.name == f"{STATUS}: {kind}"]

    def wait_status(self, kind: str, where: Callable[[dict[str, str]], bool], after: int = 0,
                    timeout: float = DISCOVERY_TIMEOUT, what: str = "") -> tuple[int, DiagnosticStatus]:
        """The first status of ``kind`` in an array at index >= ``after`` whose values satisfy ``where``."""
        def found() -> tuple[int, DiagnosticStatus] | None:
            return next(((i, s) for i, s in self.statuses(kind) if i >= after and where(bi.status_values(s))),
                        None)
        return wait_for(found, timeout, what or f"a {kind} status")

    # --- inputs ----------------------------------------------------------------------------------------

    def ready(self, proc: NodeProcess, inputs: bool = True) -> None:
        """Wait until the node's outputs reached us and (``inputs``) it has matched our load publishers."""
        def up() -> bool:
            if not proc.alive():
                raise RuntimeError(f"{proc.name} exited ({proc.popen.returncode}):\n{proc.stderr()}")
            return self.commands() is not None and all(s.get_publisher_count() for s in self.outputs)
        wait_for(up, DISCOVERY_TIMEOUT, "the node's latched outputs")
        if inputs:
            topics = [p.topic_name for p in self.wrench.values()]
            self.wait_status(bi.SUMMARY, lambda v: all(int(v.get(bi.PUBLISHERS + t, 0)) > 0 for t in topics),
                             what="the node's summary saying it has our publishers")

    @contextmanager
    def feeding(self) -> Iterator[None]:
        """Publish ``self.loads`` (and ``self.injected``, once each) on both feet at 200 Hz, stamped now."""
        stop = threading.Event()

        def feed() -> None:
            period = 1.0 / RATE_HZ
            next_t = time.monotonic()
            while not stop.is_set():
                stamp = time.time_ns()
                for leg in Leg:
                    fixed = self.stamps[leg]
                    self.wrench[leg].publish(bi.wrench_msg(self.loads[leg], stamp if fixed is None else fixed,
                                                           f"{leg.value}_foot"))
                if self.injected:
                    leg, load = self.injected.pop(0)
                    self.wrench[leg].publish(bi.wrench_msg(load, time.time_ns(), f"{leg.value}_foot"))
                next_t += period
                stop.wait(max(0.0, next_t - time.monotonic()))

        thread = threading.Thread(target=feed, name="feeder", daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join(5.0)
