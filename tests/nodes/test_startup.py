"""A node's start-up (exo_nodes.runtime.startup): signals at any moment, status lines, the launcher's wait.

* SIGINT/SIGTERM while the plant compiles its Numba kernels (an empty ``NUMBA_CACHE_DIR``), and while it
  imports its modules: exit status 0 at once, one line, no traceback, never ``ready``.
* The launcher's start-up watch (``exo launch``'s :func:`wait_started`) names the node and the reason when
  it gives up: a node that stopped making progress, one that exited (with its last log lines).
* ``exo launch --steps 2`` from an empty Numba cache while a CPU-bound process loads both cores: every node
  compiles what it needs (the plant for longer than the old fixed 30 s) and the walk completes.

No verdict here depends on the host's speed: deadlines are generous bounds for a hang, not measurements.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from _harness import NodeProcess, Processes, start_process, wait_for
from test_launch import check_energies, launch

from exo_cli.commands.launch import NodeExited, StartFailed, wait_started
from exo_core.model.biped import Case
from exo_nodes.runtime import startup
from exo_nodes.runtime.processes import Child, spawn
from exo_nodes.runtime.startup import READY, StartWatch, message_of, started_as_node

ROOT = Path(__file__).resolve().parents[2]
HANG = 60.0  # s: longer than any start-up step seen under load; only a hang reaches it
#: Two busy processes (one per core) that end with the test process, or after 15 min at most.
LOAD = """import os, sys, time
test, end = int(sys.argv[1]), time.monotonic() + 900.0
os.fork()
while time.monotonic() < end:
    try:
        os.kill(test, 0)
    except ProcessLookupError:
        break
"""


def plant(processes: Processes, tmp_path: Path, cache: Path) -> NodeProcess:
    proc = start_process([sys.executable, "-m", "exo_nodes.nodes.plant"], "plant", tmp_path / "logs",
                         env={"NUMBA_CACHE_DIR": str(cache)}, cwd=ROOT)
    return processes.add(proc)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_while_the_plant_compiles_ends_it_at_once_and_cleanly(
        sig: signal.Signals, processes: Processes, tmp_path: Path) -> None:
    proc = plant(processes, tmp_path, tmp_path / "numba")  # an empty cache: it compiles ~20-40 s
    proc.wait_for_output("compiling kernels: single-support flow", timeout=HANG)
    t0 = time.monotonic()
    proc.popen.send_signal(sig)
    rc = proc.popen.wait(HANG)
    took, err = time.monotonic() - t0, proc.stderr()
    assert rc == 0, err
    assert f"{sig.name} while starting (constructing the node): exiting" in err, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert f"]: {READY}" not in err and "]: kernels: single-support flow" not in err, err  # left mid-compile
    print(f"\n{sig.name} while compiling: exit status 0 after {took:.2f} s")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_while_the_node_imports_its_modules_ends_it_cleanly(
        sig: signal.Signals, processes: Processes, tmp_path: Path) -> None:
    proc = plant(processes, tmp_path, tmp_path / "numba")
    # exo_nodes.nodes installs the handlers (SIGTERM caught) before rclpy, NumPy and the solver load
    wait_for(lambda: proc.catches(signal.SIGTERM) or not proc.alive(), HANG, "the node's signal handlers")
    proc.popen.send_signal(sig)
    rc, err = proc.popen.wait(HANG), proc.stderr()
    assert rc == 0 and f"{sig.name} while starting" in err and "Traceback" not in err, err


WRAPPED = """import os, signal, sys, time
from exo_nodes.runtime.lifecycle import run_node
def construct():
    lost = False
    try:
        os.kill(os.getpid(), signal.SIG{sig})
        # short sleeps: the signal may reach another thread, and then a single long sleep would not be
        # interrupted (the main thread runs the handler at its next bytecode; once seen in CI: 30 s)
        for _ in range(3000):
            time.sleep(0.01)
    except BaseException as exc:
        if {lost}:  # C code's way: its own error instead (NumPy's import), the signal's exception gone
            lost = True
        else:  # Numba's way: an exception raised in a Python callback of compiled code comes out wrapped
            raise SystemError("CPUDispatcher(<function f>) returned a result with an exception set") from exc
    if lost:
        raise ImportError('PyCapsule_Import could not import module "datetime"')
sys.exit(run_node(construct, ["plant"]))
"""
#: The same while the node's modules are imported (the early handlers, sys.excepthook at the top level).
LOST_IN_IMPORT = """import os, signal, sys, time
from exo_nodes.runtime import startup
startup.install_early_handlers()
lost = False
try:
    os.kill(os.getpid(), signal.SIG{sig})
    for _ in range(3000):
        time.sleep(0.01)
except BaseException:
    lost = True
if lost:
    raise ImportError('PyCapsule_Import could not import module "datetime"')
"""


@pytest.mark.parametrize("lost", [False, True], ids=["wrapped", "dropped"])
@pytest.mark.parametrize("sig", ["INT", "TERM"])
def test_a_signal_wrapped_in_another_exception_while_constructing_still_ends_it_cleanly(
        sig: str, lost: bool) -> None:
    # seen in CI: SIGINT during the plant's gait solve landed in numba's _numba_unpickle callback
    p = subprocess.run([sys.executable, "-c", WRAPPED.format(sig=sig, lost=lost)], capture_output=True,
                       text=True, timeout=HANG, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stderr.strip() == f"plant: SIG{sig} while starting (constructing the node): exiting", p.stderr


@pytest.mark.parametrize("sig", ["INT", "TERM"])
def test_a_signal_whose_exception_c_code_dropped_while_importing_still_ends_it_cleanly(sig: str) -> None:
    # seen: SIGTERM while NumPy imported its C extension gave "PyCapsule_Import could not import module
    # 'datetime'", with no trace of the signal's exception, and a traceback with status 1
    p = subprocess.run([sys.executable, "-c", LOST_IN_IMPORT.format(sig=sig)], capture_output=True, text=True,
                       timeout=HANG, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stderr.strip() == f"SIG{sig} while starting (importing the node's modules): exiting", p.stderr


def test_an_interrupt_is_found_through_the_exceptions_raised_from_it() -> None:
    try:
        try:
            raise startup.Interrupted("SIGINT")
        except BaseException as inner:
            raise SystemError("wrapped") from inner
    except SystemError as outer:
        found = startup.interrupted_by(outer)
    assert found is not None and found.signal == "SIGINT"
    assert startup.interrupted_by(RuntimeError("no signal")) is None


def test_only_a_node_process_installs_the_early_handlers() -> None:
    assert started_as_node(["python", "-m", "exo_nodes.nodes.plant", "--ros-args"])
    assert not started_as_node(["python", "-m", "pytest", "tests"])
    assert not started_as_node(["exo", "launch"])
    assert signal.getsignal(signal.SIGTERM) is not startup._early  # this process imported exo_nodes.nodes


def test_log_lines_are_read_in_the_rcutils_format() -> None:
    assert message_of("[INFO] [1798067093.179184286] [plant]: ready (start-up 0.3 s)") == \
        "ready (start-up 0.3 s)"
    assert message_of("[WARN] [1.5] [ns.brake_logic]: a: b") == "a: b"
    assert message_of("Traceback (most recent call last):") is None


def fake_node(tmp_path: Path, name: str, body: str) -> Child:
    """A child process standing in for a starting node: ``body`` is its Python code."""
    code = "import sys, time\ndef log(m): print(f'[INFO] [{time.time():.6f}] [" + name + "]: {m}', " \
           "file=sys.stderr, flush=True)\n" + textwrap.dedent(body)
    return spawn([sys.executable, "-c", code], name, tmp_path / "logs")


def test_the_watch_follows_status_lines_to_ready(tmp_path: Path) -> None:
    children = {"planner": fake_node(tmp_path, "planner", "log('compiling kernels: x')\nlog('ready (1 s)')\n"
                                                         "time.sleep(30)")}
    try:
        shown: list[str] = []
        ready = wait_started(children, stall=HANG, say=shown.append)
        assert shown == ["exo launch: planner: compiling kernels: x", "exo launch: planner: ready (1 s)"]
        assert set(ready) == {"planner"}
    finally:
        children["planner"].popen.kill()
        children["planner"].popen.wait()


def test_the_launcher_gives_up_on_a_node_without_progress_and_says_which_and_why(tmp_path: Path) -> None:
    """No log line and no CPU time for ``stall`` s (a node stuck waiting on something): the message names
    the node, the reason and what it was doing last; the other node, progressing, is not blamed."""
    children = {"energy_monitor": fake_node(tmp_path, "energy_monitor", "log('ready')\ntime.sleep(60)"),
                "plant": fake_node(tmp_path, "plant", "log('compiling kernels: simulated plant')\n"
                                                      "time.sleep(60)")}
    try:
        t0 = time.monotonic()
        with pytest.raises(StartFailed) as info:
            wait_started(children, stall=2.0, say=lambda *a: None)
        message = str(info.value)
        assert message == ("plant made no progress for 2 s (no log line, no CPU time) while starting; last "
                           "status: compiling kernels: simulated plant"), message
        assert time.monotonic() - t0 >= 2.0
    finally:
        for c in children.values():
            c.popen.kill()
            c.popen.wait()


def test_the_launcher_names_a_node_that_exits_while_starting_with_its_last_lines(tmp_path: Path) -> None:
    children = {"plant": fake_node(tmp_path, "plant", "log('solving the gait')\n"
                                                      "print('ValueError: no gait', file=sys.stderr)\n"
                                                      "sys.exit(3)")}
    with pytest.raises(NodeExited) as info:
        wait_started(children, stall=HANG, say=lambda *a: None)
    assert str(info.value) == "plant exited with status 3 while starting (last status: solving the gait)"
    assert "ValueError: no gait" in info.value.proc.tail()
    watch = StartWatch(children, stall=HANG)
    watch.poll()
    assert watch.problem() == ("plant exited with status 3 while starting (last status: solving the gait):\n"
                               + info.value.proc.tail())


def test_launch_says_which_node_exited_while_starting_and_why(ros_domain: int, tmp_path: Path) -> None:
    """A parameter only the plant checks (its standing time): the launch names the plant, its status and
    its own one-line error, exit 2 (bad input), and stops the other nodes cleanly."""
    params = tmp_path / "params.yaml"
    params.write_text("plant:\n  ros__parameters:\n    stand_time: -1.0\n")
    argv = [sys.executable, "-m", "exo_cli.main", "launch", "--steps", "1", "--params", str(params)]
    p = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300, env=os.environ.copy())
    assert p.returncode == 2, p.stderr
    assert "exo launch: plant exited with status 2 while starting (last status: " in p.stderr, p.stderr
    assert "error: stand_time must be in [0, 600] s" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert "ignored SIG" not in p.stderr and "exited with status" not in p.stderr.split("while starting")[1]


@pytest.mark.slow
def test_launch_from_an_empty_numba_cache_on_a_loaded_host(ros_domain: int, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """``exo launch --steps 2`` with nothing compiled (``NUMBA_CACHE_DIR`` an empty directory: what a fresh
    install that skipped ``exo warmup`` has) while a CPU-bound process keeps both cores busy. The planner
    and the plant compile at the same time (measured here: 55 and 70 s, the old launcher gave up at 30 s);
    the launcher waits for each node's ``ready``, and the walk completes. The walk runs at a real-time
    factor of 0.5: the load is there to slow the start-up, and at 1 it would also starve the brake logic
    (stale contacts: a run disturbed by the host, see test_launch.launch), which is not what this checks."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    load = subprocess.Popen([sys.executable, "-c", LOAD, str(os.getpid())], start_new_session=True)
    try:
        rc, doc, err, took = launch("--steps", "2", "--real-time-factor", "0.5", timeout=900.0)
    finally:
        os.killpg(load.pid, signal.SIGKILL)
        load.wait()
    assert rc == 0 and doc["outcome"] == "ok", err
    assert set(doc["startup"]) == {"energy_monitor", "planner", "brake_logic", "plant"}, doc["startup"]
    check_energies(doc, Case.EXO, 2)
    print(f"\nexo launch --steps 2 from an empty Numba cache, both cores loaded: {took:.1f} s; ready after "
          + ", ".join(f"{n} {s:.1f} s" for n, s in sorted(doc["startup"].items())))
