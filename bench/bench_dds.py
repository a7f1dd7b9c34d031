"""Benchmark: the floor rclpy + Fast DDS put under the exoskeleton graph's lockstep, on this machine.

Per 1 ms simulated tick the plant publishes ``/clock`` and two foot wrenches, the brake logic answers each
reading with an acknowledgement (a 2-joint ``JointState``) and the plant starts the next tick once every
acknowledgement is in: a tick costs at least a DDS round trip. Measured with nothing but rclpy (every
receiver on the ``EventsExecutor``), each case in fresh processes over real DDS (reliable, keep-last 100,
domain ``--domain``, localhost discovery):

* **publish cost**: CPU time of the publishing process (``time.process_time``: its DDS threads count) per
  ``publish()`` of a ``Clock`` and of a 12-joint ``JointState``, a 0.5 ms sleep after each (``--rounds``
  each after 200 unmeasured), with 0, 1, 2 and 3 subscriber processes matched; baseline, same process: the
  loop without the publish (subtracted). And the subscribers' CPU per message, over the window the
  measured messages arrive in (mean over the subscribers);
* **round trip**: process A publishes N_out 2-joint ``JointState`` on N_out topics, B answers each complete
  round with N_back on N_back topics, A sends the next round once all N_back are in; (N_out, N_back) =
  (1, 1), (3, 1), (3, 2) (the graph's tick: clock + 2 readings out, 2 acknowledgements back): the median
  round-trip wall time over ``--rounds`` rounds after 200 of warm-up, A's and B's CPU per round.

Each case ``--repeat`` times, interleaved: median and range over the runs. 1 ms / the (3, 2) round trip
bounds the graph's real-time factor from above (no simulation, no brake step, no recorder, no monitor).

Run: ``.venv/bin/python bench/bench_dds.py [--repeat 3] [--rounds 3000] [--domain 215] [--json]`` (after
``make venv``). The machine's load matters (2 cores here, printed): compare within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

WARMUP = 200
SLEEP = 0.0005  # s after each publish (and each iteration of the baseline loop)
MATCH_TIMEOUT = 10.0  # s
PATTERNS = ((1, 1), (3, 1), (3, 2))
SUBS = (0, 1, 2, 3)


def _ros(name: str) -> tuple[Any, Any, Any]:
    """(node, an EventsExecutor with it, the QoS) in a fresh rclpy context."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node, ex = rclpy.create_node(f"{name}_{os.getpid()}"), EventsExecutor()
    ex.add_node(node)
    return node, ex, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)  # keep-last


def _joints(n: int) -> Any:
    from sensor_msgs.msg import JointState

    if n == 2:  # the acknowledgement's shape
        return JointState(name=["left", "right"], position=[0.0, 0.0])
    return JointState(name=[f"j{i}" for i in range(n)], position=[0.1] * n, velocity=[0.2] * n,
                      effort=[1.0] * n)


def _matched(cond: Callable[[], bool]) -> bool:
    """Poll ``cond`` until true (then sleep 0.5 s) or for MATCH_TIMEOUT s; whether it came true."""
    deadline = time.monotonic() + MATCH_TIMEOUT
    while not (ok := cond()) and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)
    return ok


def _spin(ex: Any, done: Any, seconds: float, progress: Callable[[], float]) -> None:
    """Spin ``ex`` in 0.25 s slices until ``done`` completes, ``seconds`` pass, or ``progress`` stalls 5 s."""
    end, last, still = time.monotonic() + seconds, -1.0, 0
    while not done.done() and time.monotonic() < end and still < 20:
        ex.spin_until_future_complete(done, timeout_sec=0.25)
        now = progress()
        still, last = (still + 1 if now == last and now > 0 else 0), now


def child_pub(nsubs: int, rounds: int) -> dict[str, Any]:
    from rosgraph_msgs.msg import Clock

    node, _, qos = _ros("bench_dds_pub")
    pubs = [(node.create_publisher(Clock, "bench_dds/clock", qos), Clock()),
            (node.create_publisher(type(_joints(12)), "bench_dds/joints", qos), _joints(12))]
    if not _matched(lambda: all(p.get_subscription_count() >= nsubs for p, _ in pubs)):
        return {"error": f"{nsubs} subscribers not matched in {MATCH_TIMEOUT:g} s"}

    def loop(publish: Callable[[Any], None] | None, msg: Any = None) -> tuple[float, float]:
        for _ in range(WARMUP if publish else 0):
            publish(msg)  # type: ignore[misc]
            time.sleep(SLEEP)
        t0, c0 = time.monotonic(), time.process_time()
        for _ in range(rounds):
            if publish:
                publish(msg)
            time.sleep(SLEEP)
        return 1e6 * (time.process_time() - c0) / rounds, rounds / (time.monotonic() - t0)

    idle0 = loop(None)[0]
    (clock, rate), (joints, _) = (loop(p.publish, m) for p, m in pubs)
    idle = (idle0 + loop(None)[0]) / 2
    time.sleep(0.5)  # reliable: let the subscribers take the last ones
    return {"idle_us": idle, "clock_us": clock - idle, "joints_us": joints - idle, "rate_hz": rate}


def child_sub(rounds: int) -> dict[str, Any]:
    from rclpy.task import Future
    from rosgraph_msgs.msg import Clock

    node, ex, qos = _ros("bench_dds_sub")
    count, marks, done = {"clock": 0, "joints": 0}, {}, Future()

    def on(kind: str) -> Callable[[Any], None]:
        def cb(_msg: Any) -> None:
            count[kind] += 1
            if count[kind] in (WARMUP, WARMUP + rounds):  # the window: the measured messages
                marks[kind, count[kind]] = time.process_time()
                if all(c >= WARMUP + rounds for c in count.values()):
                    done.set_result(True)
        return cb

    _subs = [node.create_subscription(Clock, "bench_dds/clock", on("clock"), qos),
            node.create_subscription(type(_joints(12)), "bench_dds/joints", on("joints"), qos)]
    _spin(ex, done, 60.0 + 0.01 * (WARMUP + rounds), lambda: sum(count.values()))
    per = {f"sub_{k}_us": 1e6 * (marks[k, WARMUP + rounds] - marks[k, WARMUP]) / rounds
           if (k, WARMUP + rounds) in marks else None for k in count}
    return {**per, "received": count}


def child_rt(side: str, n_out: int, n_back: int, rounds: int) -> dict[str, Any]:
    """Side "a" sends each round (N_out) and times it; side "b" answers each complete round (N_back)."""
    from rclpy.task import Future

    node, ex, qos = _ros(f"bench_dds_{side}")
    msg, (mine, theirs, n_mine, n_theirs) = _joints(2), (
        ("out", "back", n_out, n_back) if side == "a" else ("back", "out", n_back, n_out))
    pubs = [node.create_publisher(type(msg), f"bench_dds/{mine}{i}", qos) for i in range(n_mine)]
    state, cpu, trips, done = {"got": 0, "round": 0, "t": 0.0}, {}, [], Future()

    def send() -> None:
        state["t"] = time.perf_counter()
        for p in pubs:
            p.publish(msg)

    def cb(_msg: Any) -> None:
        state["got"] += 1
        if state["got"] % n_theirs:
            return
        if side == "a" and state["round"] >= WARMUP:
            trips.append(time.perf_counter() - state["t"])
        state["round"] += 1
        if state["round"] in (WARMUP, WARMUP + rounds):  # the window: `rounds` received, `rounds` sent
            cpu[state["round"]] = time.process_time()
        if side == "b" or state["round"] < WARMUP + rounds:
            send()
        if state["round"] == WARMUP + rounds:
            done.set_result(True)

    subs = [node.create_subscription(type(msg), f"bench_dds/{theirs}{i}", cb, qos) for i in range(n_theirs)]
    if side == "a":
        if not _matched(lambda: all(p.get_subscription_count() >= 1 for p in pubs)
                        and all(s.get_publisher_count() >= 1 for s in subs)):
            return {"error": f"B not matched in {MATCH_TIMEOUT:g} s"}
        send()
    _spin(ex, done, 60.0 + 0.02 * (WARMUP + rounds), lambda: state["got"])
    if not done.done():
        return {"error": f"{side}: stalled after {state['round']} rounds"}
    per = 1e6 * (cpu[WARMUP + rounds] - cpu[WARMUP]) / rounds
    if side == "b":
        time.sleep(0.5)  # let A take the last answers
        return {"b_cpu_us": per}
    return {"rtt_us": 1e6 * statistics.median(trips), "a_cpu_us": per}


def _result(p: subprocess.Popen[str], timeout: float) -> dict[str, Any]:
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        p.communicate()
        return {"error": f"timed out after {timeout:.0f} s"}
    lines = out.strip().splitlines()
    if p.returncode or not lines:
        return {"error": f"exit {p.returncode}: {err.strip().splitlines()[-1:]}"}
    return json.loads(lines[-1])


def _run(env: dict[str, str], waiters: list[tuple[Any, ...]], main: tuple[Any, ...]) -> dict[str, Any]:
    """Start the child roles ``waiters``, then ``main``: main's result, the waiters' under "others"."""
    procs: list[subprocess.Popen[str]] = []
    try:
        for args in (*waiters, main):
            procs.append(subprocess.Popen([sys.executable, __file__, "--child", *map(str, args)], env=env,
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        res = _result(procs[-1], 120.0 + 0.01 * main[-1])
        res["others"] = [_result(p, 30.0 if "error" not in res else 0.1) for p in procs[:-1]]
        return res
    finally:
        for p in (p for p in procs if p.poll() is None):
            p.terminate()
            try:
                p.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _line(r: dict[str, Any]) -> str:
    """One run's numbers (us, Hz), and any child's error."""
    errors = [x["error"] for x in (r, *r.get("others", [])) if "error" in x]
    return ", ".join([*(f"{k} {v:.1f}" for k, v in r.items() if isinstance(v, float)), *errors])


def _table(head: list[str], rows: dict[str, list[dict[str, Any]]], keys: tuple[str, ...]) -> None:
    """Per row, per key: median [min-max] over the runs."""
    print(f"{head[0]:>11s}" + "".join(f"{h:>22s}" for h in head[1:]))
    for label, runs in rows.items():
        cells = [[v for r in runs if (v := r.get(k)) is not None] for k in keys]
        print(f"{label:>11s}" + "".join(
            f"{statistics.median(v):.1f} [{min(v):.1f}-{max(v):.1f}]".rjust(22) if v else f"{'n/a':>22s}"
            for v in cells))


def main() -> int:
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        role, *n = sys.argv[2], *map(int, sys.argv[3:])
        print(json.dumps(child_pub(*n) if role == "pub" else child_sub(*n) if role == "sub" else
                         child_rt(role, *n)), flush=True)
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--rounds", type=int, default=3000, help="measured publishes / round trips per run")
    p.add_argument("--domain", type=int, default=215)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    args = p.parse_args()
    env = {**os.environ, "ROS_DOMAIN_ID": str(args.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    load0, t0, n = os.getloadavg()[0], time.monotonic(), args.rounds
    cases = [(str(k), [("sub", n)] * k, ("pub", k, n)) for k in SUBS] + [
        (f"({a}, {b})", [("b", a, b, n)], ("a", a, b, n)) for a, b in PATTERNS]
    runs: dict[str, list[dict[str, Any]]] = {label: [] for label, _, _ in cases}
    for rep in range(args.repeat):
        for label, waiters, last in cases:
            r = _run(env, waiters, last)
            for k in {k for o in r["others"] for k in o if k.endswith("_us")}:  # the waiters' mean
                got = [o.get(k) for o in r["others"]]
                r[k] = statistics.mean(got) if None not in got else None
            runs[label].append(r)
            if not args.json:
                what = f"publish, {label} subscribers" if last[0] == "pub" else f"round trip {label}"
                print(f"run {rep + 1}: {what}: {_line(r)}", flush=True)
    wall, load1 = time.monotonic() - t0, os.getloadavg()[0]
    if args.json:
        print(json.dumps({"repeat": args.repeat, "rounds": args.rounds, "domain": args.domain,
                          "load": [load0, load1], "wall_s": wall, "runs": runs}))
        return 0
    pub, pp = ({k: v for k, v in runs.items() if k.startswith("(") == rt} for rt in (False, True))
    rate = statistics.median([r["rate_hz"] for v in pub.values() for r in v if "rate_hz" in r] or [0.0])
    print(f"\nload {load0:.2f} -> {load1:.2f}, {wall:.0f} s; median [min-max] of {args.repeat} runs, us\n"
          f"publish cost: CPU per publish() in the publisher's process, {args.rounds} each, ~{rate:.0f} Hz")
    _table(["subscribers", "Clock", "JointState(12)", "sub: Clock/msg", "sub: JointState/msg", "loop alone"],
           pub, ("clock_us", "joints_us", "sub_clock_us", "sub_joints_us", "idle_us"))
    print(f"\nround trip (a 2-joint JointState on each topic), {args.rounds} rounds after {WARMUP}")
    _table(["(out, back)", "median round trip", "A CPU/round", "B CPU/round"], pp,
           ("rtt_us", "a_cpu_us", "b_cpu_us"))
    trips = [r["rtt_us"] for r in runs["(3, 2)"] if "rtt_us" in r]
    if trips:
        print(f"\nthe graph's tick (3, 2): real-time factor <= 1000 us / {statistics.median(trips):.0f} us = "
              f"{1000 / statistics.median(trips):.2f} from DDS and rclpy alone")
    return 0


if __name__ == "__main__":
    sys.exit(main())
