"""Killing ``exo launch`` mid-walk (issue 16): every node exits, and the energy monitor's bag is complete and
indexed (``metadata.yaml``, read strictly by exo_core.bag) after SIGKILL, SIGTERM, SIGINT and SIGINT twice.

After ``kill -9`` of the launcher the nodes get their parent-death SIGTERM (``PR_SET_PDEATHSIG``), and from
the multithreaded launcher more than once, within milliseconds: the kernel sends it each time the dying
launcher hands its children on to another of its threads. The node runtime takes a repeat within 1 s, or
one after its parent's death, as the same request and finishes its cleanup; a later repeat while the parent
lives (a second Ctrl-C to a hung cleanup) still leaves at once: the last tests show both on a node whose
cleanup takes seconds.

No verdict depends on the host's speed: every wait is a generous bound for a hang; where the launcher or a
node measures a delay (a second SIGINT more than 1 s after the first on a starved host), every outcome the
rule allows is accepted and printed.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _harness import NodeProcess, start_process, wait_for

from exo_core.bag.reader import open_bag

ROOT = Path(__file__).resolve().parents[2]
SLOW_EXIT = Path(__file__).with_name("_slow_exit_node.py")
NODES = ("energy_monitor", "planner", "brake_logic", "plant")
START_TIMEOUT = 300.0  # s: the nodes' start-up (a cold Numba cache compiles for minutes on a loaded host)
GROWTH = 512 * 1024  # bytes the bag grows after the plant's "walking": ~0.5 s of the walk's 1 kHz streams
STOPPED_TIMEOUT = 120.0  # s: the launcher's own stop sequence takes up to 30 s per group of nodes
CASES = {"SIGKILL": [signal.SIGKILL], "SIGTERM": [signal.SIGTERM], "SIGINT": [signal.SIGINT],
         "SIGINT twice": [signal.SIGINT, signal.SIGINT]}


def start_time(pid: int) -> str | None:
    """The start time of process ``pid`` (``/proc/<pid>/stat``), None once it has exited (or is a zombie)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    except OSError:
        return None
    return None if fields[0] in ("Z", "X") else fields[19]


def children(pid: int) -> dict[str, tuple[int, str]]:
    """The node processes ``pid`` has started, by node name: (pid, start time)."""
    out: dict[str, tuple[int, str]] = {}
    tasks = Path(f"/proc/{pid}/task")
    for task in tasks.iterdir() if tasks.exists() else ():
        try:
            kids = [int(c) for c in (task / "children").read_text().split()]
        except OSError:  # a thread of the launcher ended between the listing and the read
            continue
        for kid in kids:
            try:
                argv = Path(f"/proc/{kid}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            for name in NODES:
                if f"exo_nodes.nodes.{name}".encode() in argv and (started := start_time(kid)):
                    out[name] = (kid, started)
    return out


def running(nodes: dict[str, tuple[int, str]]) -> list[str]:
    """The nodes of ``nodes`` still running (the same processes: pid and start time)."""
    return [name for name, (pid, started) in nodes.items() if start_time(pid) == started]


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # even if this test run was started with SIGINT ignored


@pytest.mark.parametrize("case", list(CASES))
def test_a_killed_launch_leaves_a_complete_bag(case: str, ros_domain: int, tmp_path: Path) -> None:
    bag, out, err = tmp_path / "walk", tmp_path / "launch.out", tmp_path / "launch.err"
    t0 = time.monotonic()
    with open(out, "wb") as fo, open(err, "wb") as fe:
        argv = [sys.executable, "-m", "exo_cli.main", "launch", "--steps", "40", "--bag", str(bag)]
        p = subprocess.Popen(argv, cwd=ROOT, stdout=fo, stderr=fe, stdin=subprocess.DEVNULL,
                             env=os.environ.copy(), preexec_fn=_default_sigint)
    nodes: dict[str, tuple[int, str]] = {}
    try:
        def exited() -> str:
            return "" if p.poll() is None else f"exo launch exited ({p.returncode}):\n{err.read_text()}"

        def logs() -> Path | None:
            if (why := exited()):
                raise AssertionError(why)
            found = re.search(r"node logs in (\S+)", out.read_text())
            return Path(found.group(1)) if found else None
        log_dir = wait_for(logs, START_TIMEOUT, "exo launch's first line")

        def walking() -> bool:
            if (why := exited()):
                raise AssertionError(why)
            plant = log_dir / "plant.log"
            return plant.exists() and "] [exo.plant]: walking (" in plant.read_text()
        wait_for(walking, START_TIMEOUT, "the plant walking", interval=0.05)
        nodes = children(p.pid)
        assert set(nodes) == set(NODES), nodes
        mcap = bag / "walk_0.mcap"
        size = mcap.stat().st_size

        def grown() -> bool:
            if (why := exited()):
                raise AssertionError(why)
            return mcap.stat().st_size >= size + GROWTH
        wait_for(grown, 60.0, "the bag growing", interval=0.05)
        walked = time.monotonic() - t0

        for k, sig in enumerate(CASES[case]):
            if k:
                time.sleep(0.1)
            p.send_signal(sig)
        p.wait(STOPPED_TIMEOUT)
        wait_for(lambda: not running(nodes), STOPPED_TIMEOUT, "every node to exit", interval=0.05)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        for name in running(nodes):  # a failed test leaves no node behind
            os.kill(nodes[name][0], signal.SIGKILL)
    stderr = err.read_text()
    if case == "SIGKILL":
        assert p.returncode == -signal.SIGKILL
    else:
        # the nodes stopped in order; with a second SIGINT more than 1 s after the first (a starved host)
        # the launcher leaves at once and the nodes end on their own
        assert p.returncode == 130, stderr
        assert "interrupted; the nodes were stopped" in stderr or (
            case == "SIGINT twice" and "SIGINT again" in stderr and "leaving now" in stderr), stderr
    monitor = (log_dir / "energy_monitor.log").read_text()
    assert "at exit (" in monitor and "exiting without cleanup" not in monitor, monitor[-3000:]
    assert "Traceback" not in monitor, monitor[-3000:]

    assert (bag / "metadata.yaml").is_file(), sorted(os.listdir(bag))
    b = open_bag(bag)  # strict: the monitor closed it (summary, index, metadata.yaml)
    counts = {t.name: t.message_count for t in b.info.topics}
    assert not b.info.truncated and all(f.complete for f in b.info.files)
    assert b.info.message_count > 0, counts
    assert counts.get("/clock", 0) > 0 and counts.get("/exo/joint_states", 0) > 0, counts
    repeats = [line for line in monitor.splitlines() if " again " in line]
    print(f"\nexo launch, {case} {walked:.1f} s after its start: {b.info.message_count} messages "
          f"({counts['/exo/joint_states']} joint states) in a complete bag; the monitor's repeated signals: "
          f"{repeats or 'none'}; launcher: {' '.join(stderr.strip().splitlines()[-1:]) or 'no output'}")


def slow_node(tmp_path: Path, seconds: float) -> NodeProcess:
    """The test node whose cleanup takes ``seconds``, started and spinning."""
    proc = start_process([sys.executable, str(SLOW_EXIT), str(seconds)], "slow_exit", tmp_path / "logs")
    proc.wait_for_output("ready (start-up", timeout=START_TIMEOUT)
    return proc


def test_a_repeat_soon_after_the_first_signal_is_the_same_request(ros_domain: int, tmp_path: Path) -> None:
    proc = slow_node(tmp_path, 2.0)
    try:
        proc.popen.send_signal(signal.SIGTERM)
        proc.wait_for_output("cleanup SIGTERM", timeout=60.0)
        proc.popen.send_signal(signal.SIGINT)
        rc = proc.popen.wait(60.0)
    finally:
        if proc.alive():
            proc.popen.kill()
    note = re.search(r"SIGINT again ([0-9.]+) s after SIGTERM: (.*)", proc.stderr())
    assert note, proc.stderr()
    if float(note.group(1)) < 1.0:  # the rule's window, as the node measured it (a starved host: later)
        assert note.group(2) == "the same request, the cleanup goes on"
        assert rc == 0 and "cleanup done" in proc.stdout(), proc.stderr()
    else:
        assert note.group(2) == "exiting without cleanup" and rc == 128 + signal.SIGINT
    print(f"\n{note.group(0)}; exit status {rc}")


def test_a_later_repeat_leaves_a_hung_cleanup_at_once(ros_domain: int, tmp_path: Path) -> None:
    proc = slow_node(tmp_path, 600.0)
    try:
        proc.popen.send_signal(signal.SIGINT)
        proc.wait_for_output("cleanup SIGINT", timeout=60.0)
        time.sleep(1.5)  # > the 1 s window after the node's first signal, which came before its output
        proc.popen.send_signal(signal.SIGINT)
        rc = proc.popen.wait(60.0)
    finally:
        if proc.alive():
            proc.popen.kill()
    assert rc == 128 + signal.SIGINT and "cleanup done" not in proc.stdout()
    assert re.search(r"SIGINT again [0-9.]+ s after SIGINT: exiting without cleanup", proc.stderr()), \
        proc.stderr()


def test_the_parent_death_signal_after_a_forwarded_signal_lets_the_cleanup_finish(ros_domain: int,
                                                                                 tmp_path: Path) -> None:
    """A launcher that has sent SIGINT (its stop sequence) and is then killed: its parent-death SIGTERM comes
    more than 1 s after the SIGINT, and is the same request: the node finishes its cleanup."""
    log_dir = tmp_path / "logs"
    launcher = start_process([sys.executable, "-c", (
        "import sys, time\nfrom pathlib import Path\nfrom exo_nodes.runtime.processes import spawn\n"
        f"c = spawn([sys.executable, {str(SLOW_EXIT)!r}, '2.5'], 'slow_exit', Path({str(log_dir)!r}), "
        "die_with_parent=True)\nprint(c.pid, flush=True)\ntime.sleep(600)\n")], "launcher", log_dir)
    node_log = log_dir / "slow_exit.log"
    node: tuple[int, str] | None = None
    try:
        pid = int(wait_for(lambda: launcher.stdout().strip(), 60.0, "the node's pid"))
        node = (pid, start_time(pid) or "")
        wait_for(lambda: "ready (start-up" in node_log.read_text(), START_TIMEOUT, "the node ready")
        os.kill(pid, signal.SIGINT)
        wait_for(lambda: "cleanup SIGINT" in node_log.read_text(), 60.0, "the node's cleanup")
        time.sleep(1.2)  # > the 1 s window
        launcher.popen.kill()
        launcher.popen.wait(30.0)
        wait_for(lambda: not running({"slow_exit": node}), 60.0, "the node to exit")
    finally:
        if launcher.alive():
            launcher.popen.kill()
        if node and running({"slow_exit": node}):
            os.kill(node[0], signal.SIGKILL)
    text = node_log.read_text()
    same = r"SIGTERM again [0-9.]+ s after SIGINT: the same request, the cleanup goes on"
    assert re.search(same, text), text
    assert "cleanup done" in text and "exiting without cleanup" not in text, text
