"""Benchmark: the recorder node (issue 16: ``exo record``) against a bare mcap writer, over DDS.

A publisher process sends four streams, the walking graph's own (``/exo/joint_states``, both foot wrenches,
``/clock``), reliable, keep-last 1000, for ``--seconds`` s:

* **graph rate**: 1 kHz each (4000 messages/s, what the plant sends);
* **stress**: back to back, as fast as one rclpy publisher can.

Each is recorded, interleaved, ``--repeat`` times by

* the recorder node (``python -m exo_nodes.nodes.recorder TOPICS -o OUT``, its own process; its small chunks
  flushed every 0.5 s, CRCs on), and by
* the baseline: a bare rclpy node with the same raw subscriptions writing each message with the mcap
  library's ``Writer`` (its defaults: 1 MiB zstd chunks, no flush), the same schemas.

Measured per run: messages published and recorded (missed = the difference), messages/s and MB/s recorded
over the publishing window, and the recorder's CPU (cores, from ``/proc``). Medians per case, and the
ratio recorder / baseline of messages/s from the same run.

Run: ``.venv/bin/python bench/bench_recorder.py [--repeat 3] [--seconds 5]`` (after ``make venv``). The
machine's load matters (2 cores here): compare within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

TOPICS = {"/exo/joint_states": "sensor_msgs/msg/JointState", "/exo/left/foot_wrench":
          "geometry_msgs/msg/WrenchStamped", "/exo/right/foot_wrench": "geometry_msgs/msg/WrenchStamped",
          "/clock": "rosgraph_msgs/msg/Clock"}


def _qos() -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _classes() -> dict[str, Any]:
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    return {"sensor_msgs/msg/JointState": JointState, "geometry_msgs/msg/WrenchStamped": WrenchStamped,
            "rosgraph_msgs/msg/Clock": Clock}


def publisher(hz: float, seconds: float, stats: str) -> None:
    """Child: publish the four streams at ``hz`` each (0: back to back) once a subscriber matches each."""
    import rclpy
    from rclpy.serialization import serialize_message

    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    cls = _classes()
    pubs = {t: node.create_publisher(cls[ty], t, _qos()) for t, ty in TOPICS.items()}
    js = cls["sensor_msgs/msg/JointState"](name=[f"joint_{i}" for i in range(7)], position=[0.1] * 7,
                                           velocity=[0.2] * 7, effort=[1.0] * 7)
    data = {"/exo/joint_states": serialize_message(js),
            "/exo/left/foot_wrench": serialize_message(cls["geometry_msgs/msg/WrenchStamped"]()),
            "/exo/right/foot_wrench": serialize_message(cls["geometry_msgs/msg/WrenchStamped"]()),
            "/clock": serialize_message(cls["rosgraph_msgs/msg/Clock"]())}
    deadline = time.monotonic() + 60
    while any(p.get_subscription_count() < 1 for p in pubs.values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    n, t0 = 0, time.monotonic()
    end, period = t0 + seconds, (1.0 / hz if hz else 0.0)
    size = 0
    while True:
        now = time.monotonic()
        if now >= end:
            break
        for t, p in pubs.items():
            p.publish(data[t])  # raw CDR bytes
            size += len(data[t])
        n += 4
        if period:
            due = t0 + (n // 4) * period
            while time.monotonic() < due:
                time.sleep(max(0.0, due - time.monotonic() - 0.0002))
    t1 = time.monotonic()
    Path(stats).write_text(json.dumps({"published": n, "bytes": size, "window": t1 - t0}))
    time.sleep(1.0)  # reliable: let the recorder take the last ones
    node.destroy_node()
    rclpy.shutdown()


def bare(out: str, stats: str) -> None:
    """Child: the baseline, a bare rclpy node writing the raw messages with the mcap library's Writer."""
    import rclpy
    from mcap.writer import Writer

    from exo_core.bag.msgdefs import message_definition

    rclpy.init()
    node = rclpy.create_node("bench_bare_recorder")
    f = open(out, "wb")  # noqa: SIM115 - closed at SIGINT below
    w = Writer(f)
    w.start(profile="ros2", library="bench bare")
    cls = _classes()
    count = {"n": 0, "bytes": 0}
    subs = []
    for topic, ty in TOPICS.items():
        d = message_definition(ty)
        cid = w.register_channel(topic, "cdr", w.register_schema(ty, "ros2msg", d.data))

        def on(data: bytes, cid: int = cid) -> None:
            t = time.time_ns()
            w.add_message(cid, t, data, t)
            count["n"] += 1
            count["bytes"] += len(data)

        subs.append(node.create_subscription(cls[ty], topic, on, _qos(), raw=True))
    stop = {"now": False}
    signal.signal(signal.SIGINT, lambda *a: stop.update(now=True))
    while not stop["now"]:
        rclpy.spin_once(node, timeout_sec=0.05)
    w.finish()
    f.close()
    Path(stats).write_text(json.dumps(count))


def cpu(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_once(kind: str, hz: float, seconds: float, tmp: Path, env: dict[str, str]) -> dict[str, Any]:
    out = tmp / f"{kind}-{hz:g}-{time.monotonic_ns()}"
    if kind == "recorder":
        cmd = [sys.executable, "-m", "exo_nodes.nodes.recorder", *TOPICS, "-o", str(out)]
    else:
        cmd = [sys.executable, __file__, "--child", "bare", str(out) + ".mcap", str(out) + ".json"]
    rec = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)  # imports, discovery
    stats = tmp / f"pub-{time.monotonic_ns()}.json"
    c0 = cpu(rec.pid)
    pub = subprocess.run([sys.executable, __file__, "--child", "publisher", str(hz), str(seconds),
                          str(stats)], env=env, capture_output=True, text=True, timeout=seconds + 120)
    c1 = cpu(rec.pid)
    rec.send_signal(signal.SIGINT)
    err = rec.communicate(timeout=60)[1]
    sent = json.loads(stats.read_text())
    if kind == "recorder":
        from exo_core.bag.reader import open_bag

        recorded = open_bag(out).info.message_count
    else:
        recorded = json.loads((Path(str(out) + ".json")).read_text())["n"]
    window = sent["window"]
    per = sent["bytes"] / sent["published"]
    return {"kind": kind, "hz": hz, "published": sent["published"], "recorded": recorded,
            "missed": sent["published"] - recorded, "msg_s": recorded / window,
            "mb_s": recorded * per / window / 1e6,
            "cores": (c1 - c0) / (window + 1.0), "rc": rec.returncode, "pub_rc": pub.returncode,
            "err": err.strip().splitlines()[-1:] if rec.returncode else []}


def main() -> int:
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        if sys.argv[2] == "publisher":
            publisher(float(sys.argv[3]), float(sys.argv[4]), sys.argv[5])
        else:
            bare(sys.argv[3], sys.argv[4])
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--seconds", type=float, default=5.0)
    args = p.parse_args()
    from exo_nodes.runtime.domains import free_domain

    env = {**os.environ, "ROS_DOMAIN_ID": str(free_domain()), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as d:
        for rep in range(args.repeat):
            for hz in (1000.0, 0.0):
                for kind in ("recorder", "bare") if rep % 2 == 0 else ("bare", "recorder"):
                    r = run_once(kind, hz, args.seconds, Path(d), env)
                    rows.append(r)
                    print(f"{kind:8s} {'1 kHz x4' if hz else 'stress  '}: published {r['published']:7d}, "
                          f"recorded {r['recorded']:7d}, missed {r['missed']:5d}, {r['msg_s']:8.0f} msg/s, "
                          f"{r['mb_s']:6.2f} MB/s, {r['cores']:.2f} cores"
                          f"{' ' + str(r['err']) if r['err'] else ''}", flush=True)
    print("\nmedians:")
    for hz in (1000.0, 0.0):
        med = {}
        for kind in ("recorder", "bare"):
            sel = [r for r in rows if r["kind"] == kind and r["hz"] == hz]
            med[kind] = {k: statistics.median(r[k] for r in sel)
                         for k in ("msg_s", "mb_s", "missed", "cores")}
            print(f"  {kind:8s} {'1 kHz x4' if hz else 'stress  '}: {med[kind]['msg_s']:8.0f} msg/s, "
                  f"{med[kind]['mb_s']:6.2f} MB/s, missed {med[kind]['missed']:.0f} (max "
                  f"{max(r['missed'] for r in sel)}), {med[kind]['cores']:.2f} cores")
        print(f"  ratio recorder/bare msg/s: {med['recorder']['msg_s'] / med['bare']['msg_s']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
