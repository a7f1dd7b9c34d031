"""Test harness for tests that talk DDS: an isolated ROS environment, node processes, an in-process session.

* :func:`configure_ros_environment` gives the test run its own ``ROS_DOMAIN_ID`` (one of 100-200, held by
  a lock file so concurrent runs on this machine never share one; ``EXO_TEST_ROS_DOMAIN_ID`` overrides),
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``HOME`` if unset, in ``os.environ`` so that the test
  process and every child see them.
* :func:`start_process` / :func:`start_node` / :func:`start_script` start a node as a separate process with
  stdout/stderr in files; :func:`stop` sends SIGINT, waits, escalates to SIGTERM then SIGKILL, and
  returns a :class:`StopReport` saying what happened.
* :class:`RosSession`: an rclpy context of its own with an executor spinning in a background thread, closed
  in the clean order (executor.shutdown, join, destroy nodes, shutdown the context).
* :func:`wait_for` and :func:`wait_for_match`: poll with a deadline; discovery takes 0.3-2.7 s, so tests
  wait for matching instead of sleeping.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from exo_nodes.runtime.domains import TESTS, free_domain
from exo_nodes.runtime.processes import Child, StopReport, spawn
from exo_nodes.runtime.processes import stop as stop_children

T = TypeVar("T")

DOMAIN_RANGE = TESTS
DOMAIN_OVERRIDE = "EXO_TEST_ROS_DOMAIN_ID"
DISCOVERY_TIMEOUT = 10.0  # s: generous against the 2.7 s slow mode of discovery

_domain: int | None = None


def configure_ros_environment() -> int:
    """Set the ROS environment of this test run in ``os.environ`` (idempotent); returns the domain id.

    An inherited ``ROS_DOMAIN_ID`` is replaced on purpose: tests must not join a real robot's domain.
    """
    global _domain
    if _domain is not None:
        return _domain
    if os.environ.get(DOMAIN_OVERRIDE):
        domain = int(os.environ[DOMAIN_OVERRIDE])
    else:
        domain = free_domain(DOMAIN_RANGE)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_STATIC_PEERS", None)
    if not os.environ.get("HOME"):
        os.environ["HOME"] = tempfile.mkdtemp(prefix="exo-test-home-")
    os.environ["PYTHONUNBUFFERED"] = "1"
    _domain = domain
    return domain


def wait_for(predicate: Callable[[], T], timeout: float, what: str = "", interval: float = 0.01) -> T:
    """Poll ``predicate`` until it returns something truthy, and return that; TimeoutError at the deadline."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:g} s waiting for {what or repr(predicate)}")
        time.sleep(interval)


def wait_for_match(entity: Any, timeout: float = DISCOVERY_TIMEOUT, count: int = 1) -> int:
    """Wait until a publisher has ``count`` subscriptions, or a subscription ``count`` publishers."""
    if hasattr(entity, "get_subscription_count"):
        get, kind = entity.get_subscription_count, "subscription"
    else:
        get, kind = entity.get_publisher_count, "publisher"
    what = f"{count} {kind}(s) matching {entity.topic_name}"
    return wait_for(lambda: get() >= count and get(), timeout, what)


class NodeProcess(Child):
    """A node (or a test script) running as a child process; output in ``<log_dir>/<name>.out`` / ``.err``."""

    report: StopReport | None = None

    def wait_for_output(self, text: str, timeout: float = DISCOVERY_TIMEOUT) -> None:
        """Wait until ``text`` appears on stdout or stderr (TimeoutError, or RuntimeError if it exits)."""
        def seen() -> bool:
            if text in self.stdout() or text in self.stderr():
                return True
            if not self.alive():
                raise RuntimeError(f"{self.name} exited ({self.popen.returncode}) before printing {text!r}:\n"
                                   f"{self.stderr()}")
            return False
        wait_for(seen, timeout, f"{text!r} from {self.name}")


def start_process(argv: Sequence[str], name: str, log_dir: Path, env: dict[str, str] | None = None,
                  cwd: Path | None = None) -> NodeProcess:
    """Start ``argv`` with output captured in ``log_dir``; the ROS environment is inherited, plus ``env``."""
    c = spawn(argv, name, log_dir, env=None if env is None else {**os.environ, **env}, cwd=cwd,
              stderr_apart=True)
    return NodeProcess(c.name, c.argv, c.popen, c.log, c.err_log)


def find_executable(package: str, executable: str) -> Path:
    """What ``ros2 run PACKAGE EXECUTABLE`` runs: ``<prefix>/lib/<package>/<executable>``, with the prefix
    from the ament index (``AMENT_PREFIX_PATH``)."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise FileNotFoundError(f"no executable {executable!r} in package {package!r} ({path})")
    return path


def start_node(node: str, ros_args: Sequence[str], log_dir: Path, via: str = "module",
               name: str | None = None) -> NodeProcess:
    """Start a node of the registry; ``via``: ``module`` (``python -m exo_nodes.<module>``, what the launcher
    runs), ``launcher`` (the installed launcher found through the ament index, as ``ros2 run``) or ``cli``
    (``python -m exo_cli.main run NODE``)."""
    from exo_nodes.runtime import registry

    entry = registry.lookup(node)
    args = ["--ros-args", *ros_args] if ros_args else []
    if via == "module":
        argv = [sys.executable, "-m", entry.qualified_module, *args]
    elif via == "launcher":
        argv = [str(find_executable(registry.PACKAGE, entry.name)), *args]
    elif via == "cli":
        argv = [sys.executable, "-m", "exo_cli.main", "run", entry.name, *args]
    else:
        raise ValueError(f"via must be module, launcher or cli, got {via!r}")
    return start_process(argv, name or entry.name, log_dir)


def start_script(path: Path, ros_args: Sequence[str], log_dir: Path, name: str | None = None) -> NodeProcess:
    """Start a Python script (e.g. a test-only node) with ROS arguments."""
    args = ["--ros-args", *ros_args] if ros_args else []
    return start_process([sys.executable, str(path), *args], name or path.stem, log_dir)


def stop(proc: NodeProcess, sig: signal.Signals = signal.SIGINT, timeout: float = 5.0,
         escalate_after: float = 3.0) -> StopReport:
    """Send ``sig``; if the process is still there after ``timeout`` s send SIGTERM, then SIGUSR1 (a node's
    every thread's stack on stderr, for the report), then SIGKILL (each waited for ``escalate_after`` s, the
    stacks 1 s). Never raises for a misbehaving child: the report says what happened."""
    steps = [(sig, timeout)]
    if sig != signal.SIGTERM:
        steps.append((signal.SIGTERM, escalate_after))
    steps += [(signal.SIGUSR1, 1.0), (signal.SIGKILL, escalate_after)]
    [proc.report] = stop_children([proc], steps)
    return proc.report


class Processes:
    """Starts node processes with logs under the test's tmp_path; stops whatever is left at teardown."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.started: list[NodeProcess] = []

    def node(self, node: str, *ros_args: str, via: str = "module", name: str | None = None) -> NodeProcess:
        """:func:`start_node`."""
        proc = start_node(node, ros_args, self.log_dir, via=via, name=name)
        self.started.append(proc)
        return proc

    def script(self, path: Path, *ros_args: str, name: str | None = None) -> NodeProcess:
        """:func:`start_script`."""
        proc = start_script(path, ros_args, self.log_dir, name=name)
        self.started.append(proc)
        return proc

    def add(self, proc: NodeProcess) -> NodeProcess:
        """Track a process started otherwise (e.g. :func:`start_process`)."""
        self.started.append(proc)
        return proc


class RosSession:
    """An rclpy context of its own, spinning in a background thread; :meth:`close` shuts it down cleanly."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from exo_nodes.runtime.lifecycle import spin_in_background  # imports rclpy: not at collection

        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Any] = []
        self._error: BaseException | None = None  # re-raised by close()
        self._thread = spin_in_background(self.executor, "ros-session", self._failed)

    def _failed(self, exc: BaseException) -> None:
        self._error = exc

    def node(self, name: str, node_class: Any = None, **kwargs: Any) -> Any:
        """A node in this context, spun by the session's executor."""
        from rclpy.node import Node

        node = (node_class or Node)(name, context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        """executor.shutdown(), join the spin thread, destroy the nodes, shut the context down."""
        import rclpy

        self.executor.shutdown()
        self._thread.join(5.0)
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        if self._thread.is_alive():
            raise RuntimeError("the session's spin thread did not stop")
        if self._error is not None:
            raise self._error


class Inbox:
    """Collects the messages of one subscription (thread-safe); ``wait(n)`` waits for ``n`` of them."""

    def __init__(self) -> None:
        self.messages: list[Any] = []
        self._lock = threading.Lock()

    def __call__(self, msg: Any) -> None:
        with self._lock:
            self.messages.append(msg)

    def wait(self, n: int = 1, timeout: float = 5.0, what: str = "messages") -> list[Any]:
        wait_for(lambda: len(self.messages) >= n, timeout, f"{n} {what}")
        with self._lock:
            return list(self.messages)
