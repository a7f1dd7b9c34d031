"""Benchmark: CPU use of the node graph during ``exo launch`` (cores per node), and what it misses.

Issue 4's graph runs at a real-time factor of 1 on this 2-core machine, where a starved energy monitor
misses samples (msgs_doc/energy_monitor.md, "Missed messages"). This measures what each node costs
while the walker walks: ``exo launch --steps N --json`` in a fresh domain, the CPU time (user + system,
``/proc/PID/stat``) of every node process sampled every ``--period`` s; the window is the longest
stretch in which the plant integrates and the monitor hears it (both at least ``--busy`` of a core),
less its first and last second (start-up, planning and shutdown are not the steady state). Per node
the cores busy over that window (CPU seconds per wall second), and the graph's total.

Baseline in the same run: every node on rclpy's ``SingleThreadedExecutor`` (``EXO_EXECUTOR=single``),
against the shipped choice (the planner, brake logic and energy monitor on the ``EventsExecutor``),
interleaved ``--repeat`` times with a walk of the biped alone (shipped executors, no brake node: no
lockstep) and with the shipped exoskeleton graph asked for ``--fast`` real-time factors (default 2 and
4: the highest factor the graph sustains); medians and the ratio. Each run also prints the monitor's
missed joint states, the mean W (every exoskeleton walk must walk the same energies: neither the
executor nor the pace changes a number), the real-time factor the plant reached (it runs in lockstep
with the brake logic, so a slow graph walks slower than real time), and its lockstep: ticks that
waited for the brake logic's acknowledgement, the wall time they waited, the slowest, and whether the
lockstep was released (the brake logic taken as gone: never, in a good run).

Run: ``.venv/bin/python bench/bench_graph.py [--steps N] [--repeat N] [--launch '--policy predictive']``
(the installed package is what the launcher's node processes run; reinstall after changing exo_nodes).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from exo_core.bag.reader import open_bag
from exo_nodes.runtime.startup import cpu_seconds as cpu_of

ROOT = Path(__file__).resolve().parents[1]
NODES = ("plant", "brake_logic", "planner", "energy_monitor")
CASES = ("shipped", "single", "alone")  # at real-time factor 1; then "shipped" at each --fast factor
PATTERN = re.compile(r"exo_nodes[./](?:nodes\.)?(\w+)")


@dataclass
class Run:
    executor: str  # "shipped", "single" (the baseline) or "alone" (shipped, the biped alone: no brake node)
    cores: dict[str, float]  # node -> CPU s per wall s over the window
    window: float  # s
    missed: int
    received: int
    w_mean: float
    rtf: float  # the walk's real-time factor, as the plant reports it (nan: not found)
    waiting: float  # s of wall time the plant waited for the brake logic's acknowledgements (lockstep)
    waits: int  # ticks that waited for their acknowledgement
    slowest: float  # s: the slowest acknowledgement
    released: bool  # the lockstep was released (the brake logic taken as gone)
    asked: float = 1.0  # the real-time factor asked for


def cpu_seconds() -> dict[str, float]:
    """CPU time (s) of each running exo node process, by node name."""
    out: dict[str, float] = {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        m = PATTERN.search(cmd)
        cpu = cpu_of(int(pid)) if m and m.group(1) in NODES and "--ros-args" in cmd else None
        if m and cpu is not None:
            out[m.group(1)] = out.get(m.group(1), 0.0) + cpu
    return out


def one(executor: str, steps: int, period: float, busy: float, domain: int, asked: float = 1.0,
        extra: tuple[str, ...] = ()) -> Run:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.pop("EXO_EXECUTOR", None)
    if executor == "single":
        env["EXO_EXECUTOR"] = "single"
    with tempfile.TemporaryDirectory(prefix="bench-graph-") as tmp:
        cmd = [sys.executable, "-m", "exo_cli.main", "launch", "--json", "--steps", str(steps),
               "--bag", str(Path(tmp) / "bag"), "--real-time-factor", f"{asked:g}",
               *(["--no-exo"] if executor == "alone" else extra)]
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                text=True)
        history: list[tuple[float, dict[str, float]]] = []
        while proc.poll() is None:
            history.append((time.monotonic(), cpu_seconds()))
            time.sleep(period)
        doc = json.loads(proc.stdout.read() if proc.stdout else "{}")
        if doc.get("outcome") != "ok":
            raise SystemExit(f"bench_graph: exo launch did not walk ({executor}): {doc.get('reason')}")
        summary = plant_summary(Path(tmp) / "bag")

    def rate(i: int, node: str) -> float:
        return (history[i][1].get(node, 0.0) - history[i - 1][1].get(node, 0.0)) / (
            history[i][0] - history[i - 1][0])

    runs, start = [], None  # contiguous stretches where the plant and the monitor are both busy
    for i in range(1, len(history) + 1):
        on = i < len(history) and rate(i, "plant") >= busy and rate(i, "energy_monitor") >= busy
        if on and start is None:
            start = i
        elif not on and start is not None:
            runs.append((start, i - 1))
            start = None
    if not runs:
        raise SystemExit("bench_graph: the graph was never busy: raise --steps or lower --busy")
    first, last = max(runs, key=lambda r: history[r[1]][0] - history[r[0]][0])
    t0, t1 = history[first - 1][0] + 1.0, history[last][0] - 1.0
    a = next(i for i, (t, _) in enumerate(history) if t >= t0)
    b = max(i for i, (t, _) in enumerate(history) if t <= t1)
    if b <= a:
        raise SystemExit("bench_graph: the walk was too short for a window: raise --steps")
    (ta, ca), (tb, cb) = history[a], history[b]
    cores = {n: (cb[n] - ca[n]) / (tb - ta) for n in NODES if n in ca and n in cb}
    mon = doc.get("monitor", {})
    return Run(executor, cores, tb - ta, int(mon.get("missed_joint_states", -1)),
               int(mon.get("joint_states", -1)), float(doc["W_mean"]),
               summary.get("real_time_factor", math.nan), summary.get("wall_waiting", math.nan),
               int(summary.get("lockstep.waits", 0)), summary.get("lockstep.slowest", 0.0),
               summary.get("lockstep.released", 0.0) == 1.0, asked)


def plant_summary(bag: Path) -> dict[str, float]:
    """The numbers of the plant's last /diagnostics summary in the recorded bag."""
    out: dict[str, float] = {}
    with open_bag(bag) as b:
        for m in b.messages(["/diagnostics"]):
            for st in b.decode(m).status:
                if st.name.endswith("plant: summary"):
                    for kv in st.values:
                        try:
                            out[kv.key] = float({"True": 1.0, "False": 0.0}.get(kv.value, kv.value))
                        except ValueError:
                            pass
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=16, help="steps per walk (default 16: ~7 s of walking)")
    ap.add_argument("--repeat", type=int, default=3, help="walks per executor, interleaved (default 3)")
    ap.add_argument("--period", type=float, default=0.25, help="sampling period, s (default 0.25)")
    ap.add_argument("--fast", type=float, nargs="*", default=[2.0, 4.0],
                    help="real-time factors asked of the exoskeleton graph besides 1 (default 2 4)")
    ap.add_argument("--launch", default="", metavar="ARGS",
                    help="more `exo launch` options for the exoskeleton walks (e.g. '--policy predictive')")
    ap.add_argument("--busy", type=float, default=0.2,
                    help="plant and monitor CPU rate that marks the walk, cores (default 0.2)")
    args = ap.parse_args()
    runs: list[Run] = []
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    plan = [(ex, 1.0) for ex in CASES] + [("shipped", f) for f in args.fast]
    for k in range(args.repeat):
        for j, (ex, asked) in enumerate(plan):
            r = one(ex, args.steps, args.period, args.busy, 150 + len(plan) * k + j, asked,
                    tuple(args.launch.split()))
            runs.append(r)
            per_node = "  ".join(f"{n} {c:.2f}" for n, c in r.cores.items())
            print(f"  {ex:8s} x{asked:<3g} window {r.window:4.1f} s  {per_node}  total "
                  f"{sum(r.cores.values()):.2f}  missed {r.missed}/{r.received}  W {r.w_mean:.4f} J  "
                  f"real-time factor {r.rtf:.2f} (lockstep: {r.waits} ticks waited {r.waiting:.2f} s, "
                  f"slowest {r.slowest * 1e3:.1f} ms{', RELEASED' if r.released else ''})", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print(f"\nmedian cores busy over the walk, {args.repeat} walks each ({args.steps} steps):")
    print(f"{'node':16s} {'shipped':>8s} {'single':>8s} {'ratio':>6s} {'alone':>8s}")

    def med(ex: str, value: Callable[[Run], float], asked: float = 1.0) -> float:
        vals = [value(r) for r in runs if r.executor == ex and r.asked == asked]
        return statistics.median(vals) if vals else math.nan

    for n in (*NODES, "total", "real-time factor"):
        def value(r: Run, n: str = n) -> float:
            return (sum(r.cores.values()) if n == "total" else r.rtf if n == "real-time factor"
                    else r.cores.get(n, math.nan))
        m = {ex: med(ex, value) for ex in CASES}
        print(f"{n:16s} {m['shipped']:8.2f} {m['single']:8.2f} {m['shipped'] / m['single']:6.2f} "
              f"{m['alone']:8.2f}")
    print("(real-time factor: the plant's over the whole walk, waits included; with the exoskeleton every "
          "tick waits for the brake logic's acknowledgement)")
    for f in args.fast:
        rtf = med("shipped", lambda r: r.rtf, f)
        missed = max((r.missed for r in runs if r.asked == f), default=-1)
        print(f"asked {f:g}: reached {rtf:.2f} (median), missed at most {missed} joint states")
    ws = {round(r.w_mean, 6) for r in runs if r.executor != "alone"}
    print(f"mean W per step in every exoskeleton walk: {', '.join(f'{w:.6f}' for w in sorted(ws))} J"
          + (" (identical)" if len(ws) == 1 else " (differ: see the missed messages)"))


if __name__ == "__main__":
    main()
