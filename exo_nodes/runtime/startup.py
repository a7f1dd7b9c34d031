"""A node's start-up: it answers signals at once, says what it is doing, and says when it is ready.

Node side (imports the standard library only, so it can run before rclpy and NumPy are imported):

* :func:`install_early_handlers`: SIGINT/SIGTERM handlers for the import of a node module
  (``python -m exo_nodes.nodes.<name>``; ``exo_nodes.nodes`` installs them when the process was started so):
  the process leaves at once with status 0 and one line on stderr. ``run_node``
  (``exo_nodes.runtime.lifecycle``) then installs its own, which during the node's constructor raise
  :class:`Interrupted` the same way, and afterwards stop the node cleanly.
* :func:`load_kernels`: the Numba kernel groups a node needs (``exo_core.kernels``), loaded (or compiled)
  with one log line per group that had to be compiled, so a cold cache shows as ``compiling kernels: ...``.
* ``run_node`` logs :data:`READY` (``ready (start-up 2.3 s)``) once the node is constructed and spins.

Launcher side (``exo launch``): :class:`StartWatch` follows each node process from its log file (the rcutils
console format :data:`LOG_FORMAT`, which the launcher sets) and its CPU time. A node is *ready* when it has
logged :data:`READY`; it *progresses* while it logs lines or uses CPU (imports, solving, compiling); it
*stalls* after ``stall`` s without either, and gives up after ``limit`` s in all. :meth:`StartWatch.poll`
returns each node's new status lines to show and :meth:`StartWatch.problem` says which node failed and why::

    watch = StartWatch(children, stall=60.0)
    while not watch.all_ready():
        for name, status in watch.poll():
            print(f"{name}: {status}")
        if (why := watch.problem()) is not None:
            raise RuntimeError(why)       # "plant made no progress for 60 s (no log line, no CPU time) ..."
        time.sleep(0.1)
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from exo_nodes.runtime.processes import Child

READY = "ready"  # the first word of the log line run_node writes when the node spins
#: rcutils's default console format; the launcher sets it for its nodes (RCUTILS_CONSOLE_OUTPUT_FORMAT), so
#: their log lines parse whatever the user's environment says.
LOG_FORMAT = "[{severity}] [{time}] [{name}]: {message}"
LOG_LINE = re.compile(r"^\[(?P<severity>[A-Z]+)\] \[(?P<time>[0-9.]+)\] \[(?P<name>[^\]]*)\]: "
                      r"(?P<message>.*)$")
CPU_STEP = 0.1  # s of CPU time: used since the last progress, it counts as progress
STARTING = "starting (Python imports)"  # the status of a node that has logged nothing yet


class Interrupted(SystemExit):
    """Raised in the main thread by a start-up signal handler (SIGINT or SIGTERM before the node is
    constructed): the process exits with status 0 and no traceback. ``signal``: the signal's name."""

    def __init__(self, signame: str) -> None:
        super().__init__(0)
        self.signal = signame


def started_as_node(argv: list[str] | None = None) -> bool:
    """True if this interpreter was started as ``python -m exo_nodes.nodes.<name> ...`` (``argv``: the
    interpreter's own command line, default ``sys.orig_argv``)."""
    argv = sys.orig_argv if argv is None else argv
    return any(a == "-m" and b.startswith("exo_nodes.nodes.") for a, b in zip(argv, argv[1:], strict=False))


class _Pending:
    """A stop requested during start-up (``signal``) and how deep the main thread is in Numba's compiler."""

    signal: str | None = None
    depth = 0  # nesting of Numba's compiler lock in the main thread
    guarded = False


def interrupt(signame: str) -> None:
    """Leave the start-up for signal ``signame`` (called by a signal handler, in the main thread): raises
    :class:`Interrupted` at once, unless Numba is compiling (or loading from its cache) in the main thread:
    llvmlite calls back into Python through ctypes there, and ctypes swallows an exception raised in such a
    callback (the compile then fails with a traceback). Then it is raised at the compiler's next pass or
    when it lets go of its lock (:func:`guard_numba`), within a fraction of a second."""
    _Pending.signal = _Pending.signal or signame
    if _Pending.depth == 0:
        raise Interrupted(_Pending.signal)


def interrupted_by(exc: BaseException) -> Interrupted | None:
    """The :class:`Interrupted` that ``exc`` is or was raised from (its ``__cause__``/``__context__`` chain),
    or the one of a stop signal the start-up has received (the exception came out of the code it
    interrupted); else None.

    Both happen: Numba turns an exception raised in a Python callback of compiled code (a signal handler
    running inside ``_numba_unpickle``) into a ``SystemError`` raised from it, and C code may drop it for
    an error of its own (NumPy's import: ``PyCapsule_Import could not import module "datetime"``)."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, Interrupted):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None if _Pending.signal is None else Interrupted(_Pending.signal)


def done() -> None:
    """The start-up is over (the node is constructed, or it was left): a signal not raised yet is the
    running node's to handle (``run_node`` has recorded it), later compiles are left alone."""
    _Pending.signal = None


def check() -> None:
    """Raise :class:`Interrupted` if a signal asked the start-up to stop (see :func:`interrupt`)."""
    if _Pending.signal is not None and _Pending.depth == 0:
        raise Interrupted(_Pending.signal)


def guard_numba() -> None:
    """Follow Numba's compiler in the main thread (its ``numba:compiler_lock`` and ``numba:run_pass``
    events) so that :func:`interrupt` can stop a compile between two of its passes (idempotent)."""
    if _Pending.guarded:
        return
    import threading

    from numba.core import event

    main = threading.main_thread()

    class Lock(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            if threading.current_thread() is main:
                _Pending.depth += 1

        def on_end(self, ev: event.Event) -> None:
            if threading.current_thread() is main:
                _Pending.depth -= 1
                check()  # the lock is released: the outermost one is a safe place to leave

    class Pass(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            if threading.current_thread() is main and _Pending.signal is not None:
                raise Interrupted(_Pending.signal)  # a Python frame of the compiler: propagates

        def on_end(self, ev: event.Event) -> None:
            pass

    event.register("numba:compiler_lock", Lock())
    event.register("numba:run_pass", Pass())
    _Pending.guarded = True


def _early(signum: int, frame: FrameType | None) -> None:
    name = signal.Signals(signum).name
    if _Pending.signal is None:
        os.write(2, f"{name} while starting (importing the node's modules): exiting\n".encode())
    interrupt(name)


def install_early_handlers() -> None:
    """SIGINT and SIGTERM leave the process at once, with status 0 and one line on stderr (for the import of
    a node module; ``run_node`` replaces them); a dependency that is not installed ends it with one line
    (:func:`missing_dependency`, status 1) instead of a traceback, and so does a signal whose
    :class:`Interrupted` came out wrapped in another exception (:func:`interrupted_by`)."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _early)
    sys.excepthook = _missing_dependency


def node_name(argv: list[str] | None = None) -> str:
    """The node a ``python -m exo_nodes.nodes.<name>`` process runs (``argv``: default ``sys.orig_argv``)."""
    argv = sys.orig_argv if argv is None else argv
    for a, b in zip(argv, argv[1:], strict=False):
        if a == "-m" and b.startswith("exo_nodes.nodes."):
            return b.rsplit(".", 1)[1]
    return Path(sys.argv[0]).stem


def missing_dependency(exc: ModuleNotFoundError) -> str:
    """The one line for a node whose module could not be imported (``planner: error: ...``)."""
    return (f"{node_name()}: error: the Python module {exc.name!r} is not installed; exo_nodes needs it "
            "(install the project with its dependencies: `pip install .` in its source tree, or "
            "`rosdep install --from-paths <src> -y` for package.xml's keys).")


def _missing_dependency(kind: type[BaseException], exc: BaseException, tb: Any) -> None:
    if isinstance(exc, ModuleNotFoundError) and exc.name:
        print(missing_dependency(exc), file=sys.stderr)
    elif interrupted_by(exc) is not None:  # a signal while importing, wrapped or dropped on its way
        sys.stderr.flush()
        os._exit(0)  # _early has written its line; an excepthook cannot set the exit status otherwise
    else:
        sys.__excepthook__(kind, exc, tb)


def load_kernels(log: Callable[[str], None], *names: str) -> None:
    """Load the Numba kernel groups ``names`` (``exo_core.kernels.NAMES``) from the cache, compiling what is
    not there; ``log`` gets a line before each group that will be compiled and after each that was, and one
    line in all when everything came from the cache."""
    from exo_core.kernels import KernelGroup, warm

    guard_numba()

    def report(group: KernelGroup, cached: bool | None) -> None:
        if not cached:
            log(f"compiling kernels: {group.title} (not in the Numba cache; `exo warmup` builds it ahead)")

    t0, compiled = time.monotonic(), False
    for done in warm(names, report=report):
        if done.compiled:
            compiled = True
            log(f"kernels: {done}")
    if not compiled:
        log(f"kernels loaded from the Numba cache ({', '.join(names)}) in {time.monotonic() - t0:.2f} s")


def message_of(line: str) -> str | None:
    """The message of an rcutils console line in :data:`LOG_FORMAT` (None for any other line)."""
    m = LOG_LINE.match(line.rstrip("\n"))
    return m.group("message") if m else None


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of process ``pid`` so far, s (None if it is gone)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            fields = f.read().rpartition(")")[2].split()
    except (OSError, ValueError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime (fields 14, 15)


@dataclass
class Progress:
    """What :class:`StartWatch` knows of one node: its latest ``status``, whether it is ``ready`` (and
    ``ready_after`` s from the start), when it last progressed, its CPU time then, and how far its log
    has been read."""

    status: str = STARTING
    ready: bool = False
    ready_after: float | None = None
    since: float = 0.0
    cpu: float = 0.0
    offset: int = 0
    partial: str = field(default="", repr=False)


class StartWatch:
    """Follows starting node processes (``children``: name -> :class:`~exo_nodes.runtime.processes.Child`,
    each with its log in one file) until each has logged :data:`READY` (see the module docstring)."""

    def __init__(self, children: Mapping[str, Child], stall: float, limit: float = 600.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.children = dict(children)
        self.stall, self.limit, self.clock = stall, limit, clock
        self.t0 = clock()
        self.nodes = {name: Progress(since=self.t0) for name in self.children}

    def _lines(self, name: str) -> list[str]:
        p, path = self.nodes[name], self.children[name].log
        try:
            with open(path, "rb") as f:
                f.seek(p.offset)
                data = f.read()
        except OSError:
            return []
        p.offset += len(data)
        text = p.partial + data.decode(errors="replace")
        *lines, p.partial = text.split("\n")
        return lines

    def poll(self) -> list[tuple[str, str]]:
        """Read what each node not yet ready has done since the last poll; returns (name, status) for each
        new status line, in order (a node's :data:`READY` line included)."""
        now, shown = self.clock(), []
        for name, p in self.nodes.items():
            if p.ready:
                continue
            lines = self._lines(name)
            if lines:
                p.since = now
            for line in lines:
                message = message_of(line)
                if message is None:
                    continue
                p.status = message
                shown.append((name, message))
                if message.split(" ", 1)[0] == READY:
                    p.ready, p.ready_after = True, now - self.t0
                    break
            cpu = cpu_seconds(self.children[name].pid)
            if cpu is not None and cpu >= p.cpu + CPU_STEP:
                p.cpu, p.since = cpu, now
        return shown

    def all_ready(self) -> bool:
        """Every node has logged :data:`READY`."""
        return all(p.ready for p in self.nodes.values())

    def waiting(self) -> list[str]:
        """The nodes not ready yet."""
        return [name for name, p in self.nodes.items() if not p.ready]

    def problem(self) -> str | None:
        """Why the start-up failed, naming the node (one sentence, then an exited node's last log lines),
        or None while every node is ready or progressing."""
        now = self.clock()
        for name, p in self.nodes.items():
            child = self.children[name]
            code = child.popen.poll()
            if code is not None:
                tail = child.tail()
                return (f"{name} exited with status {code} while starting (last status: {p.status})"
                        + (f":\n{tail}" if tail else ""))
        for name, p in self.nodes.items():
            if p.ready:
                continue
            if now - p.since > self.stall:
                return (f"{name} made no progress for {self.stall:g} s (no log line, no CPU time) while "
                        f"starting; last status: {p.status}")
            if now - self.t0 > self.limit:
                return f"{name} was not ready after {self.limit:g} s; last status: {p.status}"
        return None

    def ready_after(self) -> dict[str, float]:
        """Seconds from the start to each ready node's :data:`READY` line."""
        return {name: round(p.ready_after, 3) for name, p in self.nodes.items() if p.ready_after is not None}


def node_environment(env: Mapping[str, str], package_root: str | None,
                     site_dirs: Iterable[str] = ()) -> dict[str, str]:
    """The environment for node processes started by a launcher: the rcutils console format
    :data:`LOG_FORMAT` (so :class:`StartWatch` can read the logs), ``PYTHONSAFEPATH`` (the working directory
    is not put on ``sys.path``) and, unless ``package_root`` (the directory holding the launcher's
    ``exo_nodes``) is one of ``site_dirs``, ``package_root`` first on ``PYTHONPATH``: the nodes import the
    same copy of the package as the launcher (and so use the Numba cache ``exo warmup`` built for it),
    whatever the directory the launcher was started in."""
    out = dict(env)
    out["RCUTILS_CONSOLE_OUTPUT_FORMAT"] = LOG_FORMAT
    out["PYTHONSAFEPATH"] = "1"
    if package_root is not None and package_root not in set(site_dirs):
        out["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH", "")) if p)
    return out
