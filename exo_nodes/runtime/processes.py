"""Node processes, started and stopped one way: ``exo launch``, the scenario runner and the test harness.

:func:`spawn` starts a command with its output in files under a log directory (one combined log, or
stdout and stderr apart); :func:`stop` sends a sequence of signals to the processes still running, each
followed by a wait, all processes at once, and reports per process what was sent and how it ended::

    child = spawn([sys.executable, "-m", "exo_nodes.nodes.plant"], "plant", log_dir)
    [report] = stop([child], [(signal.SIGINT, 5.0), (signal.SIGKILL, 3.0)])
    report.clean  # exit status 0 after the first signal, no traceback in the output

A node prints every thread's stack on SIGUSR1 (``exo_nodes.runtime.lifecycle``), so a stop sequence that
sends it before SIGKILL reports where a hung process was. A node answers SIGINT/SIGTERM from the moment its
package is imported (``exo_nodes.runtime.startup``), ~0.1 s after it was started: :func:`stop` sends a
child younger than :data:`SETTLE` s its first signal once it catches SIGTERM (or at that age).

A child started with ``die_with_parent`` gets SIGTERM when this process dies, and from a multithreaded
parent more than once: the kernel sends the parent-death signal each time the dying parent hands its
children on, from its main thread to another of its threads and so on (seen after ``kill -9`` of ``exo
launch``: three SIGTERMs within 50 ms). A node takes a repeated stop signal within :data:`REPEAT_WINDOW`
s, or one once :func:`parent_gone`, as the same request (``exo_nodes.runtime.lifecycle``).
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

_PR_SET_PDEATHSIG = 1
SETTLE = 1.0  # s: the age below which a child not yet catching SIGTERM gets its first signal later
REPEAT_WINDOW = 1.0  # s: a stop signal this soon after the first one is the same request (not a user's)


@dataclass
class Child:
    """A started process: ``log`` holds its stdout (and its stderr, unless ``err_log`` is set)."""

    name: str
    argv: list[str]
    popen: subprocess.Popen[bytes]
    log: Path
    err_log: Path | None = None
    started: float = field(default_factory=time.monotonic)  # time.monotonic() at the start

    @property
    def pid(self) -> int:
        return self.popen.pid

    def catches(self, sig: signal.Signals) -> bool:
        """True if the process has a handler for ``sig`` (``SigCgt`` in /proc; False if it is gone)."""
        try:
            status = Path(f"/proc/{self.pid}/status").read_text()
        except OSError:
            return False
        caught = [line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")]
        mask = int(caught[0], 16) if caught else 0
        return bool(mask >> (sig - 1) & 1)

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stdout(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def stderr(self) -> str:
        """Its stderr (the combined log when stderr is not apart)."""
        path = self.err_log or self.log
        return path.read_text(errors="replace") if path.exists() else ""

    def tail(self, lines: int = 12) -> str:
        """The last ``lines`` lines of its stderr."""
        return "\n".join(self.stderr().strip().splitlines()[-lines:])


@dataclass
class StopReport:
    """What :func:`stop` did to one process: the signals sent, the exit status, how long it took."""

    name: str
    returncode: int | None
    signals: list[str] = field(default_factory=list)
    elapsed: float = 0.0
    stdout: str = ""
    stderr: str = ""

    @property
    def clean(self) -> bool:
        """Exited 0 after the first signal, without a traceback."""
        return self.returncode == 0 and len(self.signals) <= 1 and "Traceback" not in self.stderr

    def __str__(self) -> str:
        sent = " then ".join(self.signals) or "no signal (had exited)"
        tail = "\n".join(self.stderr.strip().splitlines()[-60:])
        return (f"{self.name}: {sent}; exit status {self.returncode} after {self.elapsed:.2f} s"
                + (f"\n--- stderr (last lines) ---\n{tail}" if tail else ""))


def parent_gone(pid: int) -> bool:
    """True if process ``pid`` (this process's parent when it started) has died or is dying: this process
    has another parent now, or ``pid`` is gone, or it is a zombie (its main thread has exited, the state a
    killed multithreaded process is in while its other threads die). Reads ``/proc``."""
    if os.getppid() != pid:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            state = f.read().rpartition(b")")[2].split()[:1]
    except OSError:
        return True
    return state in ([b"Z"], [b"X"], [])


def _die_with_parent() -> None:
    # between fork and exec: SIGTERM when the parent dies (Linux PR_SET_PDEATHSIG)
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def spawn(argv: Sequence[str], name: str, log_dir: Path, *, env: Mapping[str, str] | None = None,
          cwd: Path | None = None, stderr_apart: bool = False, own_session: bool = False,
          die_with_parent: bool = False) -> Child:
    """Start ``argv`` (stdin from /dev/null) with its output in ``log_dir/<name>.log`` or, with
    ``stderr_apart``, ``<name>.out`` and ``<name>.err``. ``env``: the whole environment (None: this
    process's). ``own_session``: a session of its own, so a Ctrl-C on the terminal reaches only this
    process. ``die_with_parent``: SIGTERM when this process dies (start such children before this process
    has threads). OSError if it cannot be started."""
    log_dir.mkdir(parents=True, exist_ok=True)
    out = log_dir / (f"{name}.out" if stderr_apart else f"{name}.log")
    err = log_dir / f"{name}.err" if stderr_apart else None
    with open(out, "wb") as fo, open(err or os.devnull, "wb") as fe:
        popen = subprocess.Popen(list(argv), stdout=fo, stderr=fe if err else subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, env=None if env is None else dict(env), cwd=cwd,
                                 start_new_session=own_session,
                                 preexec_fn=_die_with_parent if die_with_parent else None)
    return Child(name, list(argv), popen, out, err)


def stop(children: Sequence[Child], steps: Sequence[tuple[signal.Signals, float]]) -> list[StopReport]:
    """For each ``(signal, wait)`` of ``steps`` in turn: send the signal to every child still running, then
    wait up to ``wait`` s for them to exit. Never raises for a misbehaving child; one report per child."""
    t0 = time.monotonic()
    sent: dict[int, list[str]] = {id(c): [] for c in children}
    for c in children:  # a child still in the interpreter's own start-up would die of the first signal
        while c.alive() and time.monotonic() - c.started < SETTLE and not c.catches(signal.SIGTERM):
            time.sleep(0.01)
    for sig, wait in steps:
        alive = [c for c in children if c.alive()]
        if not alive:
            break
        for c in alive:
            try:
                c.popen.send_signal(sig)
                sent[id(c)].append(sig.name)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        for c in alive:
            try:
                c.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    elapsed = time.monotonic() - t0
    return [StopReport(c.name, c.popen.poll(), sent[id(c)], elapsed, c.stdout(), c.stderr())
            for c in children]
