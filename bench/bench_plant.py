"""Benchmark: the plant's real-time factor headless (simulated seconds per wall second), and the recorder.

Target (issue 4): >= 50 headless; >= 1 in the node graph with joint states at 1 kHz sim time. Prints,
for each walker, the median over ``--repeat`` runs of a ``--steps``-step walk of
:class:`exo_core.plant.Plant` driven as :func:`exo_core.closed_loop.simulate` drives it (1 kHz
contacts, the brake state machine in the loop for the exoskeleton), and the same walk of the plant
alone (no brake logic, the paper's brake timing) as the baseline of what the loop adds. Then the
recorder's throughput: :class:`exo_core.bag.BagWriter` (4 KiB flushed chunks, the recorder's setting)
against a bare ``mcap`` writer with its default 1 MiB chunks, writing the same serialized JointState
messages in the same run.

Run: ``.venv/bin/python bench/bench_plant.py [--steps N] [--repeat N] [--messages N]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from _timing import timed

from exo_core import brake as bk
from exo_core import fastds, fastflow
from exo_core.bag import BagWriter, serialize
from exo_core.closed_loop import LoopConfig, simulate
from exo_core.gait import GaitSolver, GaitSpec
from exo_core.model import Case
from exo_core.params import ModelParams
from exo_core.plant import Plant, PlantConfig, PlantEventKind, other

PLANT = PlantConfig()


def paper_timing_walk(solver: GaitSolver, plan, steps: int) -> float:
    """The plant alone with the paper's brake timing; returns the simulated time walked."""
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0))
    while len(plant.steps) < steps and plant.fallen is None:
        for e in plant.advance(0.001):
            if e.kind is PlantEventKind.TOUCHDOWN:
                plant.command_brake(e.leg, True)
                plant.command_brake(other(e.leg), False)
    return plant.time


def bench_recorder(n: int) -> tuple[float, float]:
    """(messages/s of BagWriter, messages/s of a bare mcap writer) for n JointState messages."""
    from mcap.writer import Writer

    data = serialize("sensor_msgs/msg/JointState", {
        "header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": ""},
        "name": [f"j{i}" for i in range(6)], "position": [0.1] * 6, "velocity": [0.2] * 6,
        "effort": [0.3] * 6})
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with BagWriter(Path(tmp) / "ours") as w:
            w.add_topic("/exo/joint_states", "sensor_msgs/msg/JointState")
            for i in range(n):
                w.write("/exo/joint_states", data, 1_000_000 * i)
        ours = n / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        with open(Path(tmp) / "bare.mcap", "wb") as f:
            mw = Writer(f)
            mw.start(profile="ros2", library="bench")
            sid = mw.register_schema("sensor_msgs/msg/JointState", "ros2msg", b"")
            cid = mw.register_channel("/exo/joint_states", "cdr", sid)
            for i in range(n):
                mw.add_message(cid, log_time=1_000_000 * i, data=data, publish_time=1_000_000 * i)
            mw.finish()
        bare = n / (time.perf_counter() - t0)
    return ours, bare


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--messages", type=int, default=50_000)
    args = ap.parse_args()
    fastflow.warmup()
    fastds.warmup()
    print(f"{'walker':6s} {'loop':34s} {'sim [s]':>8s} {'wall [s]':>9s} {'real-time factor':>17s}")
    for case in (Case.EXO, Case.ALONE):
        solver = GaitSolver(ModelParams(), case)
        plan = solver.solve(GaitSpec(0.5, 0.45))
        brakes = bk.BrakeConfig(debounce=0.002)

        def loop(solver: GaitSolver = solver, plan=plan, brakes: bk.BrakeConfig = brakes) -> float:
            # 1 s of standing first: not integrated, so excluded from the walked time
            return simulate(solver, plan, PLANT, brakes, LoopConfig(steps=args.steps)).time - PLANT.stand_time

        def bare(solver: GaitSolver = solver, plan=plan) -> float:
            return paper_timing_walk(solver, plan, args.steps)

        t_loop, walked = timed(loop, args.repeat)
        t_bare, sim = timed(bare, args.repeat)
        for label, s_, t_ in (("plant + brake logic, 1 kHz contacts", walked, t_loop),
                              ("plant alone, paper brake timing", sim, t_bare)):
            print(f"{case.value:6s} {label:34s} {s_:8.3f} {t_:9.3f} {s_ / t_:17.2f}")
    print("target: >= 50 headless (not met: the constrained flow is NumPy, ~0.3 ms per RK4 step)")
    ours, bare = bench_recorder(args.messages)
    print(f"recorder: BagWriter {ours:,.0f} msg/s, bare mcap writer {bare:,.0f} msg/s "
          f"(ratio {ours / bare:.2f}); JointState at 1 kHz needs 1,000 msg/s")


if __name__ == "__main__":
    main()
