"""Where the independent tasks of a sweep or a map run, and where their results are kept.

A :class:`Task` is a key, a top-level function and picklable arguments; its result must be a
deterministic function of the arguments (a chain of gait points warm-started in a fixed order is
one task), so a study gives the same numbers whichever backend ran it and whatever the number of
workers. Every task runs with single-threaded BLAS (:func:`call`, :func:`call_in_worker`): the
thread count changes the last digits of some results. Three backends, one interface (:class:`Backend`):

* :class:`InlineBackend`: in this process, one task at a time (``workers=1``);
* :class:`LocalBackend`: a pool of local worker processes (default: one per core); the workers
  ignore SIGINT, so Ctrl-C reaches only the driver, which terminates them;
* :class:`DaskBackend`: a Dask cluster given by its scheduler address (``tcp://HOST:PORT``) or
  an existing ``distributed.Client``. ``distributed`` is imported only here, when the backend is
  made. The cluster's workers must have the same ``exo`` (and NumPy/Numba) installed: the results
  are identical across backends on the same software and CPU architecture; across different CPUs,
  Numba may compile different (e.g. fused multiply-add) instructions.

:func:`run_tasks` drives a backend: it submits the tasks, hands each result to a callback in
this process as it arrives (which may submit follow-up tasks, e.g. the rows of a map once its
spine is known) and cancels what is left when interrupted. :class:`TaskStore` keeps completed
tasks on disk: an append-only JSON-lines file whose first line names what is being computed (a
fingerprint of the arguments), then one line per completed task, flushed and fsynced as it
arrives; a rerun with the same fingerprint skips those tasks, a rerun with another fingerprint is
refused (or discards the file when asked to restart).
"""

from __future__ import annotations

import fcntl
import json
import os
import queue
import re
import signal
import uuid
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from exo_core.common.errors import ExoError

#: A finished task as a backend reports it: (key, True, result) or (key, False, exception).
Outcome = tuple[str, bool, Any]


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn(*args)``; ``key`` is unique within a run; ``points`` is how many
    points it computes (for progress)."""

    key: str
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    points: int = 1


def call(fn: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    """``fn(*args)`` with the BLAS/OpenMP thread pools limited to one thread, restored after (the
    in-process backend).

    The number of BLAS threads changes the order of some floating-point sums (measured: W_ds
    differed in the last 1-12 digits between this process, with OpenBLAS on 2 threads, and a Dask
    worker, whose nanny sets ``OPENBLAS_NUM_THREADS=1``); with one thread everywhere the results do
    not depend on where a task ran or on the machine's core count (and the small matrices of a gait
    gain nothing from more threads)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return fn(*args)


_WORKER_LIMITED = False


def limit_worker_blas() -> None:
    """One BLAS thread for the rest of this (worker) process's life."""
    global _WORKER_LIMITED
    import scipy.linalg  # noqa: F401 - load every BLAS the solvers use before limiting them
    import scipy.optimize  # noqa: F401
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    _WORKER_LIMITED = True


def call_in_worker(fn: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    """``fn(*args)`` in a worker process (local pool or Dask): one BLAS thread, set once for the
    whole process and never restored. A Dask worker runs several tasks at once in threads; a limit
    restored when one task ends would give the others their threads back mid-task."""
    if not _WORKER_LIMITED:
        limit_worker_blas()
    return fn(*args)


class TaskFailed(ExoError):
    """A task raised in its worker (a defect: the solvers report failures in their results)."""


class Backend(ABC):
    """Runs submitted tasks somewhere and reports them as they finish."""

    #: Short description for messages ("2 local processes", "Dask at tcp://...").
    description: str = ""

    @abstractmethod
    def submit(self, task: Task) -> None:
        """Start ``task`` (or queue it)."""

    @abstractmethod
    def next_done(self, timeout: float) -> Outcome | None:
        """The next finished task, or None if none finished within ``timeout`` seconds."""

    @abstractmethod
    def cancel(self) -> None:
        """Drop every task not yet finished (interrupt)."""

    def close(self) -> None:  # noqa: B027 - most backends hold nothing to release
        """Release the backend's resources."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is not None:
            self.cancel()
        self.close()


class InlineBackend(Backend):
    """Runs the tasks in this process, one per :meth:`next_done` call, in submission order."""

    description = "1 worker (this process)"

    def __init__(self) -> None:
        self._todo: deque[Task] = deque()

    def submit(self, task: Task) -> None:
        self._todo.append(task)

    def next_done(self, timeout: float) -> Outcome | None:
        if not self._todo:
            return None
        task = self._todo.popleft()
        return task.key, True, call(task.fn, task.args)  # an exception propagates as is (same process)

    def cancel(self) -> None:
        self._todo.clear()


class _QueuedBackend(Backend):
    """A backend whose futures report to a queue as they finish (``_q``; ``_futures`` by task key)."""

    _q: queue.Queue[Outcome]
    _futures: dict[str, Any]

    def next_done(self, timeout: float) -> Outcome | None:
        try:
            out = self._q.get(timeout=timeout)
        except queue.Empty:
            return None
        self._futures.pop(out[0], None)
        return out


def _init_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the driver only
    limit_worker_blas()  # also when forked from a process whose limit was lifted


class LocalBackend(_QueuedBackend):
    """A pool of ``workers`` local processes (``concurrent.futures.ProcessPoolExecutor``)."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ExoError(f"workers must be >= 1, got {workers}.")
        self.workers = workers
        self.description = f"{workers} local worker processes"
        self._pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker)
        self._q: queue.Queue[Outcome] = queue.Queue()
        self._futures = {}

    def submit(self, task: Task) -> None:
        fut = self._pool.submit(call_in_worker, task.fn, task.args)
        self._futures[task.key] = fut

        def done(f: Future[Any], key: str = task.key) -> None:
            if f.cancelled():
                return
            exc = f.exception()
            self._q.put((key, False, exc) if exc is not None else (key, True, f.result()))

        fut.add_done_callback(done)

    def cancel(self) -> None:
        for f in self._futures.values():
            f.cancel()
        # running tasks cannot be cancelled: end their processes (their results are lost anyway)
        procs = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)
        self._futures.clear()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc|ws|wss)://[^\s/]+(:\d+)?(/\S*)?$")


def check_address(address: str) -> None:
    """:class:`ExoError` unless ``address`` looks like a Dask scheduler address (``tcp://HOST:PORT``)."""
    if not isinstance(address, str) or not _ADDRESS.match(address):
        raise ExoError(f"dask scheduler address must look like tcp://HOST:PORT, got {address!r}.")


def check_choice(workers: int | None, dask: Any) -> None:
    """:class:`ExoError` for a bad worker count, a malformed address, or both given."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ExoError(f"workers must be an integer >= 1, got {workers!r}.")
    if workers is not None and dask is not None:
        raise ExoError("workers and dask are exclusive: the Dask cluster decides the worker count.")
    if isinstance(dask, str):
        check_address(dask)


class DaskBackend(_QueuedBackend):
    """Tasks on a Dask cluster: ``address`` is the scheduler's (``tcp://HOST:PORT``) or a
    ``distributed.Client`` (then it is not closed by :meth:`close`)."""

    def __init__(self, address: Any, timeout: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError:  # the optional extra `dask` (pyproject.toml)
            raise ExoError("--dask needs the optional extra 'dask': pip install 'exo[dask]' (or "
                           "'dask[distributed]').") from None
        self._own = isinstance(address, str)
        if isinstance(address, str):
            check_address(address)
            try:
                self.client = Client(address, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise ExoError(f"cannot connect to the Dask scheduler at {address}: {exc}.") from None
            self.description = f"Dask cluster at {address}"
        else:
            self.client = address
            self.description = "Dask cluster (given client)"
        self._q: queue.Queue[Outcome] = queue.Queue()
        self._futures = {}
        self._run = uuid.uuid4().hex[:12]  # keys unique to this run on a shared scheduler

    def submit(self, task: Task) -> None:
        fut = self.client.submit(call_in_worker, task.fn, task.args, key=f"exo-{self._run}-{task.key}",
                                 pure=False)
        self._futures[task.key] = fut

        def done(f: Any, key: str = task.key) -> None:
            if f.status == "finished":
                try:
                    self._q.put((key, True, f.result()))
                except Exception as exc:  # reported to the driver
                    self._q.put((key, False, exc))
            elif f.status == "error":
                self._q.put((key, False, f.exception()))
            # cancelled: nothing to report

        fut.add_done_callback(done)

    def cancel(self) -> None:
        if self._futures:
            try:
                self.client.cancel(list(self._futures.values()))
            except Exception:  # best effort on the way out
                pass
        self._futures.clear()

    def close(self) -> None:
        if self._own:
            self.client.close()


def make_backend(workers: int | None = None, dask: Any = None, max_tasks: int | None = None) -> Backend:
    """The backend of a run: ``dask`` (an address or a Client) if given, else ``workers`` local
    processes (default: one per core, at most ``max_tasks`` (a pool larger than the work is of no
    use); one runs in this process)."""
    check_choice(workers, dask)
    if dask is not None:
        return DaskBackend(dask)
    n = (os.cpu_count() or 1) if workers is None else workers
    if max_tasks is not None:
        n = max(1, min(n, max_tasks))
    return InlineBackend() if n == 1 else LocalBackend(n)


def run_tasks(backend: Backend, tasks: Iterable[Task],
              on_result: Callable[[Task, Any], Iterable[Task]], poll: float = 0.2) -> None:
    """Run ``tasks`` on ``backend`` until no task is left.

    ``on_result(task, result)`` is called in this process for each task as it finishes, in
    completion order, and returns follow-up tasks to submit (possibly none). A task that raised
    stops the run with :class:`TaskFailed`; an interrupt (KeyboardInterrupt) or any other
    exception cancels the remaining tasks and propagates.
    """
    pending: dict[str, Task] = {}

    def submit(t: Task) -> None:
        if t.key in pending:
            raise ValueError(f"duplicate task key {t.key!r}")
        pending[t.key] = t
        backend.submit(t)

    try:
        for t in tasks:
            submit(t)
        while pending:
            out = backend.next_done(poll)
            if out is None:
                continue
            key, ok, value = out
            task = pending.pop(key)
            if not ok:
                first = (str(value).strip().splitlines() or [""])[0].rstrip(".")
                raise TaskFailed(f"task {key} failed in its worker: {type(value).__name__}: {first}.")
            for nt in on_result(task, value):
                submit(nt)
    except BaseException:
        backend.cancel()
        raise


def run_on(tasks: list[Task], on_result: Callable[[Task, Any], Iterable[Task]], *,
           backend: Backend | None = None, workers: int | None = None, dask: Any = None) -> None:
    """:func:`run_tasks` on ``backend``, or on one made for the run (:func:`make_backend`: Dask, else
    ``workers`` local processes, at most one per task) and closed after it."""
    if not tasks:
        return
    be = backend or make_backend(workers, dask, max_tasks=len(tasks))
    try:
        run_tasks(be, tasks, on_result)
    finally:
        if backend is None:
            be.close()


# -- completed tasks on disk ---------------------------------------------------------------------
class StoreMismatch(ExoError):
    """The store holds results of a run with other arguments."""


def _diff_keys(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


class TaskStore:
    """Completed tasks of one run, kept in an append-only JSON-lines file.

    Line 1: ``{"header": fingerprint}``; then ``{"key": KEY, "result": RESULT}`` per task (JSON;
    floats round-trip exactly, NaN and infinities as ``NaN``/``Infinity``). The file is locked
    while open (a second run into the same directory is refused). A torn last line (a killed
    writer) is dropped. ``fingerprint`` must be JSON-serialisable; a file whose fingerprint
    differs raises :class:`StoreMismatch` naming the differing entries, unless ``restart``.
    """

    def __init__(self, path: str | Path, fingerprint: Mapping[str, Any], restart: bool = False) -> None:
        self.path = Path(path)
        self.fingerprint = json.loads(json.dumps(dict(fingerprint)))  # normalised (tuples -> lists)
        self.done: dict[str, Any] = {}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fh = self.path.open("a+b")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise ExoError(f"{self.path} is being written by another run (locked); wait for it or use "
                           "another output directory.") from None
        self._fh = fh
        try:
            self._load(restart)
        except BaseException:
            self.close()
            raise

    def _load(self, restart: bool) -> None:
        fh = self._fh
        fh.seek(0)
        data = fh.read()
        keep = data[: data.rfind(b"\n") + 1]  # drop a torn last line
        lines = keep.splitlines()
        header: Any = None
        if lines:
            try:
                header = json.loads(lines[0]).get("header")
            except (json.JSONDecodeError, AttributeError):
                header = None
            if not isinstance(header, dict):
                raise ExoError(f"{self.path} is not a results file of this program (its first line is not a "
                               "header); remove it or use another output directory.")
        if header is not None and header != self.fingerprint and not restart:
            diff = ", ".join(_diff_keys(header, self.fingerprint))
            raise StoreMismatch(f"{self.path} holds results computed with other arguments ({diff} differ); "
                                "rerun with the same arguments to resume, use another output directory, or "
                                "restart to discard them (exo: --restart).")
        if header is None or restart:
            fh.seek(0)
            fh.truncate()
            self._write({"header": self.fingerprint})
            return
        if len(keep) != len(data):
            fh.truncate(len(keep))
        for i, line in enumerate(lines[1:], start=2):
            try:
                rec = json.loads(line)
                self.done[str(rec["key"])] = rec["result"]
            except (json.JSONDecodeError, KeyError, TypeError):
                raise ExoError(f"{self.path} line {i} is not a task record; remove the file or "
                               "restart.") from None

    def _write(self, rec: Mapping[str, Any]) -> None:
        self._fh.seek(0, os.SEEK_END)
        self._fh.write((json.dumps(rec, separators=(",", ":")) + "\n").encode("utf-8"))
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def add(self, key: str, result: Any) -> None:
        """Record a completed task (flushed to disk before returning)."""
        self._write({"key": key, "result": result})
        self.done[key] = result

    def close(self) -> None:
        """Unlock and close the file."""
        if not self._fh.closed:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            self._fh.close()

    def __enter__(self) -> TaskStore:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def run_rows(tasks: list[Task], *, store_path: str | Path | None = None,
             fingerprint: Mapping[str, Any] | None = None, restart: bool = False,
             progress: Callable[[int, int], None] | None = None, backend: Backend | None = None,
             workers: int | None = None, dask: Any = None) -> list[Any]:
    """The results of ``tasks`` (plain JSON data, e.g. a study's rows), in their order: run on
    :func:`run_on`'s backend in that order, each kept in the :class:`TaskStore` at ``store_path`` (with
    ``fingerprint``) as it finishes, so a rerun with the same fingerprint runs only the missing ones.
    ``progress(done, total)``, in points (:attr:`Task.points`): once for the results read back, if any,
    then after each task."""
    results: dict[str, Any] = {}
    store = None
    if store_path is not None:
        store = TaskStore(store_path, fingerprint or {}, restart)
        keys = {t.key for t in tasks}
        results.update({k: v for k, v in store.done.items() if k in keys})
    total = sum(t.points for t in tasks)
    done_points = sum(t.points for t in tasks if t.key in results)
    if progress is not None and done_points:
        progress(done_points, total)

    def done(task: Task, result: Any) -> list[Task]:
        nonlocal done_points
        result = json.loads(json.dumps(result))  # the same plain data as read back from the file
        if store is not None:
            store.add(task.key, result)
        results[task.key] = result
        done_points += task.points
        if progress is not None:
            progress(done_points, total)
        return []

    try:
        run_on([t for t in tasks if t.key not in results], done, backend=backend, workers=workers, dask=dask)
    finally:
        if store is not None:
            store.close()
    return [results[t.key] for t in tasks]
