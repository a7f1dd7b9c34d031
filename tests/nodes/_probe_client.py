"""Test-side helpers for the probe node (``_probe_node.py``) running as a separate process."""

from __future__ import annotations

import time
from pathlib import Path

from _harness import Inbox, Processes, start_process, wait_for
from _probe_node import QOS
from std_msgs.msg import String

PROBE = Path(__file__).with_name("_probe_node.py")
__all__ = ["PROBE", "QOS", "Probe", "ping_until"]


def ping_until(pub, inbox: Inbox, data: str, until: str = "", timeout: float = 10.0) -> str:
    """Publish ``data`` on ``pub`` until a reply containing ``data`` (and ``until``) arrives; return it."""
    def answered() -> str:
        pub.publish(String(data=data))
        time.sleep(0.05)
        return next((m.data for m in inbox.messages if m.data.startswith(data + " ") and until in m.data), "")
    return wait_for(answered, timeout, f"a pong to {data!r}")


class Probe:
    """Test-side ends of a running probe node: ping publisher, pong and exit inboxes."""

    def __init__(self, ros, processes: Processes, *ros_args: str, name: str = "probe",
                 argv: list[str] | None = None, env: dict[str, str] | None = None) -> None:
        """Start the probe script (or ``argv`` + ROS args, e.g. a launcher) with ``ros_args``."""
        self.node = ros.node(f"test_{name}")
        self.pongs, self.exits = Inbox(), Inbox()
        self.node.create_subscription(String, "probe/pong", self.pongs, QOS)
        self.node.create_subscription(String, "probe/exit", self.exits, QOS)
        self.ping = self.node.create_publisher(String, "probe/ping", QOS)
        if argv is None:
            self.proc = processes.script(PROBE, *ros_args, name=name)
        else:
            self.proc = processes.add(start_process([*argv, "--ros-args", *ros_args], name,
                                                    processes.log_dir, env=env))

    def ready(self, data: str = "hello") -> str:
        """Round trip a ping, and wait until the probe's exit publisher sees our subscription."""
        return ping_until(self.ping, self.pongs, data, until="exit_subscribers=1")

    def call(self, srv_type, service: str, request, timeout: float = 10.0):
        client = self.node.create_client(srv_type, service)
        assert client.wait_for_service(timeout_sec=timeout), f"no service {service}"
        future = client.call_async(request)
        wait_for(future.done, timeout, f"a reply from {service}")
        return future.result()
