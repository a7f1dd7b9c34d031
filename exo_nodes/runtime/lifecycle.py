"""What every node of the suite shares: the ``main()`` loop, signals, the halt, a final message, autostart.

A node module ends with::

    def main(args: list[str] | None = None) -> int:
        return run_node(BrakeLogic, args)

    if __name__ == "__main__":
        sys.exit(main())

:func:`run_node` does what the Jazzy ``demo_nodes_py`` mains do (``rclpy.init(args=...)``, spin, catch
``KeyboardInterrupt``/``ExternalShutdownException``, ``destroy_node()``, ``rclpy.try_shutdown()``) plus what a
brake controller needs on top: Python signal handlers that keep the context valid, the node's
:meth:`ExoLifecycleNode.on_halt` at once on a signal (main thread) or a callback error (executor thread),
then ``on_exit``, the lifecycle ``shutdown`` transition and a short flush; a signal while the node is still
being constructed (solving, compiling kernels) leaves at once (``exo_nodes.runtime.startup``), and once it
spins it logs ``ready (start-up X s)``. A repeated signal within 1 s, or after the parent's death, is the
same request; a later one leaves at once, without cleanup (:meth:`_Stop.handler`). Exit status 0 after a
signal, 1 after an exception in a callback, 2 for a bad start-up parameter (one line on stderr).
:class:`ExoLifecycleNode` refuses unavailable lifecycle transitions with a reply instead of dying, and
logs failing transition callbacks. Executors: ``"single"`` (``SingleThreadedExecutor``, the default) or
``"events"`` (``rclpy.experimental.EventsExecutor``, spun in slices); ``EXO_EXECUTOR`` puts every node on
one. ``autostart`` (bool parameter, read-only): configure and activate right after start. ``kill -USR1``
prints every thread's stack (``faulthandler``), as does a cleanup still running 4 s after the stop request.

Why each of these is so (what rclpy 7.1 / Jazzy does, measured): docs/rclpy-notes.md.
"""

from __future__ import annotations

import faulthandler
import os
import select
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from types import FrameType
from typing import Any, Literal

import rclpy
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from exo_core.common.errors import ExoError
from exo_nodes.runtime import startup
from exo_nodes.runtime.parameters import undeclared_overrides
from exo_nodes.runtime.processes import REPEAT_WINDOW, parent_gone

AUTOSTART = "autostart"
FLUSH_TIMEOUT = 0.1  # s: longest wait for subscribers to acknowledge the last reliable messages (see above)
JOIN_TIMEOUT = 2.0  # s: longest wait for a running callback before on_exit runs anyway
STACKS_AFTER = 4.0  # s after the stop request: a cleanup still running prints every thread's stack (stderr)
STACKS_SIGNAL = signal.SIGUSR1  # ``kill -USR1 <pid>``: every thread's Python stack on stderr, at once
SPIN_SLICE = 0.25  # s: one EventsExecutor spin call (see above); the stop event is checked in between
ExecutorKind = Literal["single", "events"]
EXECUTORS: tuple[ExecutorKind, ...] = ("single", "events")
EXECUTOR_ENV = "EXO_EXECUTOR"  # "single" or "events": every node on that executor (bench/bench_graph.py)


def executor_kind(default: ExecutorKind) -> ExecutorKind:
    """The executor a node runs on: ``$EXO_EXECUTOR`` if set (a baseline for benchmarks, or to rule the
    executor out when diagnosing), else the node's ``default``. ValueError names the allowed values."""
    value = os.environ.get(EXECUTOR_ENV, "") or default
    for kind in EXECUTORS:
        if value == kind:
            return kind
    raise ValueError(f"{EXECUTOR_ENV} must be one of: {', '.join(EXECUTORS)}, got {value!r}.")


class ExoLifecycleNode(LifecycleNode):
    """A lifecycle node that logs failing transitions and has an exit hook.

    Subclasses override ``on_configure`` etc. as with ``rclpy.lifecycle.Node`` (call ``super()`` in
    ``on_activate``/``on_deactivate`` if they use lifecycle publishers) and :meth:`on_exit`.
    """

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._callbacks = {state_id: self._logged(cb) for state_id, cb in self._callbacks.items()}
        service = getattr(self, "_service_change_state", None)  # absent without the communication interface
        if service is not None:
            self._rclpy_change_state = service.callback
            service.callback = self._on_change_state

    def refusal(self, transition_id: int, label: str = "") -> str | None:
        """Why the transition (by ``label`` if given, else by ``transition_id``, as ``change_state`` reads a
        request) cannot be taken from the current state, in one sentence; None if it can."""
        available = self._state_machine.available_transitions
        if any((t_label == label) if label else (t_id == transition_id) for t_id, t_label, *_ in available):
            return None
        what = f"transition {label!r}" if label else f"transition id {transition_id}"
        offered = ", ".join(f"{t_label} ({t_id})" for t_id, t_label, *_ in available) or "none"
        return f"{what} is not available in state {self.lifecycle_state} (available: {offered})."

    def _on_change_state(self, request: ChangeState.Request, response: ChangeState.Response
                         ) -> ChangeState.Response:
        """The ``change_state`` service: an unavailable transition is refused (``success`` false, the reason
        logged) instead of raising in rclpy's callback, which would end the spin without a reply."""
        reason = self.refusal(request.transition.id, request.transition.label)
        if reason is not None:
            self.get_logger().warning(f"change_state refused: {reason}")
            response.success = False
            return response
        result: ChangeState.Response = self._rclpy_change_state(request, response)
        return result

    def _logged(self, cb: Callable[[LifecycleState], TransitionCallbackReturn]) -> Callable[
            [LifecycleState], TransitionCallbackReturn]:
        def run(state: LifecycleState) -> TransitionCallbackReturn:
            try:
                return cb(state)
            except Exception:
                self.get_logger().error(f"{cb.__name__} raised (transition fails with ERROR):\n"
                                        + traceback.format_exc().rstrip())
                raise
        run.__name__ = cb.__name__
        return run

    @property
    def lifecycle_state(self) -> str:
        """The current state's label: ``unconfigured``, ``inactive``, ``active``, ``finalized``, or a
        transition state such as ``activating``."""
        label: str = self._state_machine.current_state[1]
        return label

    @property
    def is_active(self) -> bool:
        """True in the ``active`` state only (everything else is fail-safe)."""
        return bool(self._state_machine.current_state[0] == State.PRIMARY_STATE_ACTIVE)

    def on_halt(self, reason: str, since: float) -> None:
        """Called at once when the process is asked to stop (``reason``: ``SIGINT`` or ``SIGTERM``; from the
        main thread, as soon as the signal arrives, while callbacks may still run in the executor's thread)
        or when a callback raised (``error``; from the executor's thread, before any other callback runs);
        ``since``: ``time.monotonic()`` at the signal or the error. Put the outputs in their safe state here:
        quickly, and thread-safe against the node's callbacks. Default: nothing."""

    def on_exit(self, reason: str) -> None:
        """Called once when the process stops (``reason``: ``SIGINT``, ``SIGTERM``, ``error`` or
        ``shutdown``), after the executor stopped and before the lifecycle ``shutdown`` transition, with the
        context still valid: publish the final fail-safe command here. Default: nothing."""


def autostart(node: Node) -> bool:
    """Configure and activate a lifecycle node if its ``autostart`` parameter is true; True if active."""
    if not isinstance(node, LifecycleNode):
        return False
    if not node.has_parameter(AUTOSTART):
        node.declare_parameter(AUTOSTART, False, ParameterDescriptor(
            description="configure and activate right after start; allowed: true or false", read_only=True))
    if not node.get_parameter(AUTOSTART).value:
        return False
    for step in (node.trigger_configure, node.trigger_activate):
        result = step()
        if result != TransitionCallbackReturn.SUCCESS:
            node.get_logger().error(f"autostart: {step.__name__.removeprefix('trigger_')} returned "
                                    f"{result.to_label()}; staying in the state reached")
            return False
    return True


class _Stop:
    """Why the main loop ends: a signal, or the end of the spin thread (a callback error, a shutdown).

    A signal handler runs in the main thread between two bytecodes, possibly while the main thread holds a
    ``threading`` lock (inside ``Event.wait``), so :meth:`handler` takes no lock: it records the signal
    and writes one byte to a pipe that :meth:`wait` selects on. ``event`` is set by the main thread once
    it has seen the request (the events executor's spin loop polls it)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.starting = True  # until the node is constructed: a signal raises startup.Interrupted
        self.requested = False
        self.reason = "shutdown"
        self.error: BaseException | None = None
        self.since = 0.0  # time.monotonic() at the signal or the error
        self.signalled = 0.0  # time.monotonic() at the first signal (0: none)
        self.parent = os.getppid()
        self._read, self._write = os.pipe()
        os.set_blocking(self._read, False)
        os.set_blocking(self._write, False)

    def handler(self, signum: int, frame: FrameType | None) -> None:
        """SIGINT/SIGTERM. The first asks the node to stop. A repeated one while it stops is the same request,
        and the cleanup goes on, when it comes within :data:`~exo_nodes.runtime.processes.REPEAT_WINDOW` s
        (1 s) of the first, or once the parent process has died or is dying
        (:func:`~exo_nodes.runtime.processes.parent_gone`): a launcher's parent-death signal, which a
        dying multithreaded parent sends once per thread, or a forwarded signal followed by that. Any
        other repeat (a second Ctrl-C once the cleanup has run a while and hangs, a launcher's escalation
        to SIGTERM after 5 s) leaves at once, status 128 + the signal's number, without cleanup."""
        name, now = signal.Signals(signum).name, time.monotonic()
        if self.requested:
            if self.starting:  # the start-up is already being left (a repeated signal: the same request)
                return
            first = self.signalled
            after = f"{name} again {now - first:.2f} s after {self.reason}" if first else \
                f"{name} after {self.reason}"
            if (first and now - first < REPEAT_WINDOW) or parent_gone(self.parent):
                os.write(2, f"{after}: the same request, the cleanup goes on\n".encode())
                return
            os.write(2, f"{after}: exiting without cleanup\n".encode())  # the cleanup hangs: leave now
            os._exit(128 + signum)
        self.since = self.signalled = now
        self.reason = name
        self.requested = True
        if self.starting:  # in the node's constructor (solving, compiling): leave it (startup.interrupt)
            startup.interrupt(self.reason)
        self._wake()

    def ended(self, error: BaseException | None) -> bool:
        """The spin thread has ended (``error``: what ended it); True if that is the stop's reason."""
        first = not self.requested
        if first and error is not None:
            self.reason, self.error, self.since = "error", error, time.monotonic()
        self.requested = True
        self._wake()
        return first

    def wait(self) -> None:
        """Block the main thread until a stop is requested, then set ``event``."""
        while not self.requested:
            select.select([self._read], [], [], 0.5)  # a signal interrupts it; its handler wrote the pipe
            try:
                os.read(self._read, 64)
            except BlockingIOError:
                pass
        self.event.set()

    def close(self) -> None:
        os.close(self._read)
        os.close(self._write)

    def _wake(self) -> None:
        try:
            os.write(self._write, b"\0")
        except BlockingIOError:  # the pipe is full: the main thread has enough to wake on
            pass


def make_executor(kind: ExecutorKind) -> Executor:
    """A new executor: ``"single"``: ``SingleThreadedExecutor``, ``"events"``: ``EventsExecutor``."""
    return EventsExecutor() if kind == "events" else SingleThreadedExecutor()


def spin(executor: Executor, kind: ExecutorKind, stop: threading.Event) -> None:
    """Spin ``executor`` (made by :func:`make_executor` for ``kind``) until the context shuts down, or until
    ``stop`` is set and ``executor.shutdown()`` called (both: an EventsExecutor is spun in bounded slices
    that only the stop event ends, a SingleThreadedExecutor until its shutdown; see the module docstring).
    Exceptions from callbacks propagate."""
    if kind != "events":
        executor.spin()
        return
    while not stop.is_set() and executor.context.ok():
        executor.spin_until_future_complete(Future(), timeout_sec=SPIN_SLICE)


def spin_in_background(executor: Executor, name: str,
                       on_error: Callable[[BaseException], None] | None = None) -> threading.Thread:
    """Start a daemon thread ``name`` spinning ``executor`` until it, or its context, is shut down (for a
    process that talks ROS on the side: the launcher's observer, the scenario runner, the test harness).
    Another exception ends the thread: given to ``on_error``, else raised there."""
    def run() -> None:
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        except BaseException as exc:  # noqa: B036 - handed over, or raised in this thread
            if on_error is None:
                raise
            on_error(exc)

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    return thread


def _halt(node: Node, reason: str, since: float) -> None:
    """The node's :meth:`ExoLifecycleNode.on_halt`, if it has one; a failure is logged, never raised."""
    on_halt = getattr(node, "on_halt", None)
    if callable(on_halt):
        try:
            on_halt(reason, since)
        except Exception as exc:
            node.get_logger().error(f"on_halt failed ({reason}): {exc!r}")


def _spin(executor: Executor, node: Node, stop: _Stop, kind: ExecutorKind) -> None:
    error: BaseException | None = None
    try:
        spin(executor, kind, stop.event)
    except ExternalShutdownException:
        pass
    except BaseException as exc:  # noqa: B036 - reported by the main thread after on_exit
        error = exc
    if stop.ended(error) and error is not None:
        _halt(node, "error", stop.since)  # in this thread, before any other callback could run


def _finish(node: Node, stop: _Stop) -> None:
    """on_exit, lifecycle shutdown, flush: each step logged and never allowed to skip the next."""
    log = node.get_logger()
    on_exit = getattr(node, "on_exit", None)
    steps: list[tuple[str, Callable[[], Any]]] = []
    if callable(on_exit):
        steps.append(("on_exit", lambda: on_exit(stop.reason)))
    finalized = isinstance(node, LifecycleNode) and \
        node._state_machine.current_state[0] == State.PRIMARY_STATE_FINALIZED
    if isinstance(node, LifecycleNode) and not finalized:  # finalized: rclpy's trigger_shutdown would raise
        steps.append(("shutdown transition", node.trigger_shutdown))
    timeout = Duration(seconds=FLUSH_TIMEOUT)
    steps.append(("flush", lambda: [p.wait_for_all_acked(timeout) for p in node.publishers]))
    for what, step in steps:
        try:
            step()
        except Exception as exc:
            log.error(f"{what} failed while stopping ({stop.reason}): {exc!r}")


def _left_start(args: list[str] | None, why: startup.Interrupted) -> int:
    """The node was left while constructed, for signal ``why.signal``: one line, status 0."""
    prog = startup.node_name() if args is None else args[0]
    print(f"{prog}: {why.signal} while starting (constructing the node): exiting", file=sys.stderr)
    return 0


def run_node(node_factory: Callable[[], Node], args: list[str] | None = None,
             executor: ExecutorKind = "single") -> int:
    """Run one node until SIGINT/SIGTERM (or an error); returns the process exit status.

    ``args``: the command line (``None``: ``sys.argv``), ROS arguments after ``--ros-args``.
    ``executor``: ``"single"`` (``SingleThreadedExecutor``) or ``"events"`` (``EventsExecutor``, see the
    module docstring). Status 0 after a signal (one during the node's constructor leaves it at once), 1
    after an exception in a callback, 2 for a bad start-up parameter.
    """
    if executor not in EXECUTORS:  # a programming error: raise before anything starts
        raise ValueError(f"executor must be one of: {', '.join(EXECUTORS)}, got {executor!r}.")
    try:
        kind = executor_kind(executor)
    except ValueError as exc:
        print(f"{startup.node_name() if args is None else args[0]}: error: {exc}", file=sys.stderr)
        return 2
    t0, stop = time.monotonic(), _Stop()
    # Handlers first: a signal while the node is constructed leaves at once (startup.Interrupted), one
    # after it stops the node as soon as it runs.
    previous = {s: signal.signal(s, stop.handler) for s in (signal.SIGINT, signal.SIGTERM)}
    faulthandler.register(STACKS_SIGNAL, all_threads=True)  # no GIL needed: works in any hang
    node: Node | None = None
    try:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            node = node_factory()
            stop.starting = False
            startup.done()
        except ExoError as exc:
            print(f"{startup.node_name() if args is None else args[0]}: error: {exc}", file=sys.stderr)
            return 2
        except Exception as exc:  # a signal's Interrupted (a SystemExit), or wrapped in another exception
            if (why := startup.interrupted_by(exc)) is None:
                raise
            return _left_start(args, why)
        except startup.Interrupted as exc:
            return _left_start(args, exc)
        if kind != executor:
            node.get_logger().info(f"{EXECUTOR_ENV}={kind}: on the {kind} executor instead of {executor}")
        autostart(node)
        unknown = undeclared_overrides(node)
        if unknown:
            node.get_logger().warning(f"start-up parameters not declared by this node (typos?): "
                                      f"{', '.join(unknown)}")
        spinner = make_executor(kind)
        spinner.add_node(node)
        thread = threading.Thread(target=_spin, args=(spinner, node, stop, kind), name="spin", daemon=True)
        thread.start()
        node.get_logger().info(f"{startup.READY} (start-up {time.monotonic() - t0:.1f} s)")  # for launchers
        stop.wait()
        # a cleanup stuck in rclpy or the middleware (seen once: the energy monitor after its on_exit, not
        # answering SIGTERM) says where: faulthandler's own thread needs no GIL
        faulthandler.dump_traceback_later(STACKS_AFTER, exit=False)
        if stop.error is None:
            _halt(node, stop.reason, stop.since)  # at the signal, before the executor is stopped (~0.1 s)
        spinner.shutdown(timeout_sec=JOIN_TIMEOUT)
        thread.join(JOIN_TIMEOUT)
        if thread.is_alive():
            node.get_logger().warning(f"a callback still runs {JOIN_TIMEOUT:g} s after {stop.reason}")
        node.get_logger().info(f"stopping: {stop.reason}")
        _finish(node, stop)
        if stop.error is not None:
            raise stop.error
        return 0
    finally:
        stop.starting = False
        startup.done()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
        faulthandler.unregister(STACKS_SIGNAL)
        for s, h in previous.items():
            signal.signal(s, h)
        stop.close()
