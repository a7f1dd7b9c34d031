"""``exo launch`` end to end: the four nodes as processes over DDS, energies, the bag, a fall, bad input.

The walk's energies are checked against the plant's own account (its /diagnostics step statuses, in the
JSON output) and against exo_core.sim.closed_loop.simulate of the same walk; the bag is read by
exo_core.bag (strict) and by the independent reader rosbags, every topic of the graph present.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from exo_cli.commands.launch import DEBOUNCE, STAND_TIME
from exo_core.bag.reader import open_bag
from exo_core.brake import machine as bk
from exo_core.gait.solver import GaitSolver, GaitSpec
from exo_core.model.biped import Case
from exo_core.model.params import ModelParams
from exo_core.sim.closed_loop import LoopConfig, simulate
from exo_core.sim.plant import PlantConfig

ROOT = Path(__file__).resolve().parents[2]
GRAPH_TOPICS = {"/clock", "/exo/joint_states", "/exo/left/foot_wrench", "/exo/right/foot_wrench",
                "/exo/markers", "/exo/double_support", "/exo/reference", "/exo/double_support_plan",
                "/exo/energy", "/diagnostics", "/rosout"}
BRAKE_TOPICS = {"/exo/left/knee_brake", "/exo/right/knee_brake", "/exo/brake_state"}


DISTURBED_MISSES = 0.01  # fraction of the joint states: a monitor starved by the host (see launch)


def launch(*args: str, timeout: float = 120.0, attempts: int = 3) -> tuple[int, Any, str, float]:
    """Run ``exo launch --json ARGS`` (this test run's ROS domain is inherited); (status, JSON, stderr, s).

    A run the host disturbed is repeated; each repeat is printed. Two disturbances seen on this 2-core
    machine, neither of which says anything about the graph:

    * stale contacts in the simulation (the brake logic starved of CPU for more than its 50 ms stale
      timeout, under load from other processes) lock the swing knee and end in a fall;
    * a starved energy monitor: at a real-time factor of 1 the graph takes ~1.6 of the 2 cores (plant
      0.65, monitor 0.4, brake logic 0.35: msgs_doc/energy_monitor.md), so a busy spell of the host lets
      the monitor fall more than its 1000-deep queues behind. It then misses samples of every stream,
      counted and reported (once in CI: 697 of 3365 joint states, a 173 ms hole in the first step), and
      the energies it can still give are trapezoids over the holes. A run where it missed more than
      :data:`DISTURBED_MISSES` is repeated.
    """
    for attempt in range(1, attempts + 1):
        t0 = time.monotonic()
        for bag in (Path(a) for a, prev in zip(args[1:], args, strict=False) if prev == "--bag"):
            shutil.rmtree(bag, ignore_errors=True)
        p = subprocess.run([sys.executable, "-m", "exo_cli.main", "launch", "--json", *args], cwd=ROOT,
                           capture_output=True, text=True, timeout=timeout, env=os.environ.copy())
        doc = json.loads(p.stdout) if p.stdout.strip().startswith("{") else None
        stale = [f for f in (doc or {}).get("brake_faults", []) if f.startswith("stale")]
        monitor = (doc or {}).get("monitor", {})
        missed, received = int(monitor.get("missed_joint_states", 0)), int(monitor.get("joint_states", 0))
        why = (stale[0] if stale and p.returncode != 0 else
               f"the monitor missed {missed} of {missed + received} joint states"
               if missed > DISTURBED_MISSES * (missed + received) else None)
        if why is None or attempt == attempts:
            return p.returncode, doc, p.stderr, time.monotonic() - t0
        print(f"\nexo launch {' '.join(args)}: disturbed run ({why}), repeated")
    raise AssertionError("unreachable")


def closed_loop(case: Case, steps: int) -> list[float]:
    solver = GaitSolver(ModelParams(), case)
    ref = simulate(solver, solver.solve(GaitSpec(0.5, 0.45)), PlantConfig(stand_time=STAND_TIME),
                   bk.BrakeConfig(debounce=DEBOUNCE), LoopConfig(steps=steps))
    return [s.W for s in ref.steps]


def check_energies(doc: Any, case: Case, steps: int) -> None:
    """Per step: the monitor's W against the plant's, the plant's against closed_loop.simulate.

    On a quiet machine the monitor misses nothing; under load from other processes (load average ~4 on
    2 cores) it was seen to miss 0.7-1.3 % of the joint states (gaps of 2-33 ms: a starved receiver is
    repaired only from the plant's 100-deep writer history), counted and reported, and bridged by the
    trapezoid: W still agreed to 1.2e-7. Misses are therefore allowed (up to 5 %) and printed."""
    assert [r["step"] for r in doc["steps"]] == list(range(1, steps + 1))
    missed, received = int(doc["monitor"]["missed_joint_states"]), int(doc["monitor"]["joint_states"])
    for r, w in zip(doc["steps"], closed_loop(case, steps), strict=True):
        # the first step too (the plant's double support "from rest" starts it at the push-off)
        assert r["W"] == pytest.approx(r["W_plant"], rel=1e-6 if not missed else 1e-5)
        assert r["W_plant"] == pytest.approx(w, rel=1e-9)  # the graph walks closed_loop.simulate's walk
    assert missed <= 0.05 * received and doc["monitor"]["skipped_steps"] == "0"
    if missed:
        print(f"\nthe monitor missed {missed} of {received + missed} joint states (host load)")


def test_launch_walks_measures_and_records_every_topic(ros_domain: int, tmp_path: Path) -> None:
    bag = tmp_path / "walk"
    rc, doc, err, took = launch("--steps", "3", "--bag", str(bag))
    assert rc == 0, err
    assert doc["outcome"] == "ok" and doc["problems"] == [], err
    check_energies(doc, Case.EXO, 3)
    # the finding kept visible: the contact-based release costs the human against the paper's timing
    assert doc["W_mean"] > 1.2 * doc["W_planned"] and doc["other"]["case"] == "alone"
    assert 0.0 < doc["economy"] < doc["economy_planned"]

    b = open_bag(bag)  # strict: the monitor closed it on SIGINT
    counts = {t.name: t.message_count for t in b.info.topics}
    assert GRAPH_TOPICS | BRAKE_TOPICS <= set(counts), sorted(counts)
    assert counts["/exo/energy"] == 3 and counts["/exo/double_support"] == 3 + 1  # the steps and the start
    assert counts["/exo/joint_states"] >= int(doc["monitor"]["joint_states"])
    assert all(counts[t] >= 1 for t in GRAPH_TOPICS | BRAKE_TOPICS)

    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    seen: dict[str, int] = {}
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            seen[conn.topic] = seen.get(conn.topic, 0) + 1
    assert seen == {t: n for t, n in counts.items() if n}
    print(f"\nexo launch --steps 3 --bag: {took:.1f} s; {sum(counts.values())} messages on {len(counts)} "
          "topics")


def test_launch_biped_alone(ros_domain: int) -> None:
    rc, doc, err, took = launch("--steps", "2", "--no-exo")
    assert rc == 0 and doc["case"] == "alone", err
    check_energies(doc, Case.ALONE, 2)
    assert doc["W_mean"] == pytest.approx(doc["W_planned"], rel=1e-4)  # no brakes, no wait: the plan
    assert doc["other"]["case"] == "exo"
    print(f"\nexo launch --steps 2 --no-exo: {took:.1f} s")


def test_realistic_devices_fall_as_in_the_closed_loop_exit_1_and_in_the_bag(ros_domain: int,
                                                                           tmp_path: Path) -> None:
    """200 Hz insoles with latency, noise and dropouts, electromagnetic brakes, the predictive policy: the
    graph falls where ``exo simulate`` falls for the same seed (the paper's impulsive double support
    admits no brake delay: docs/devices.md), exit 1, and the bag holds the fall. In namespace ``/exo2``:
    every topic of the graph but /clock, /diagnostics and /rosout is under it."""
    from exo_cli.commands.launch import brake_policy, devices, options_of
    from exo_cli.main import build_parser

    bag = tmp_path / "fall"
    args = ["--steps", "3", "--sensors", "insole-200", "--brakes", "em-brake", "--policy", "predictive",
            "--seed", "3"]
    rc, doc, err, took = launch(*args, "--bag", str(bag), "--namespace", "exo2")
    assert rc == 1 and doc["outcome"] == "fell" and doc["reason"], err
    assert "the walker fell" in err
    opts = options_of(build_parser().parse_args(["launch", *args]))
    sensors, brakes = devices(opts)
    solver = GaitSolver(ModelParams(), Case.EXO)
    plant = PlantConfig(stand_time=STAND_TIME, brakes=brakes, seed=3)
    want = simulate(solver, solver.solve(GaitSpec(0.5, 0.45)), plant, config=LoopConfig(steps=3, seed=3),
                    sensors=sensors, policy=brake_policy(opts))
    assert want.fallen == doc["reason"] and doc["fell_at"] == pytest.approx(want.time, abs=1e-9)
    b = open_bag(bag)
    moved = {t.replace("/exo/", "/exo2/") for t in GRAPH_TOPICS | BRAKE_TOPICS | {"/exo/encoders"}}
    assert moved <= set(b.topics) and not [t for t in b.topics if t.startswith("/exo/")], sorted(b.topics)
    statuses = [s for m in b.messages(["/diagnostics"]) for s in b.decode(m).status
                if s.name.startswith("exo2/plant")]
    values = [{kv.key: kv.value for kv in s.values} for s in statuses]
    falls = [s.message for s, v in zip(statuses, values, strict=True) if v.get("kind") == "fall"]
    fallen = {v["fallen"] for v in values if v.get("fallen")}  # the plant's summaries after the fall
    assert set(falls) <= {doc["reason"]} and fallen == {doc["reason"]}
    assert all(s.level == 2 for s, v in zip(statuses, values, strict=True) if v.get("fallen"))  # ERROR
    print(f"\nexo launch {' '.join(args)}: {took:.1f} s; {doc['reason']}")


def test_sigterm_to_the_launch_stops_every_node(ros_domain: int) -> None:
    """A launch that is told to stop (SIGTERM, as a CI timeout does) stops its nodes and exits 130."""
    p = subprocess.Popen([sys.executable, "-m", "exo_cli.main", "launch", "--steps", "100"], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    children: set[int] = set()

    def nodes_started() -> bool:
        tasks = Path(f"/proc/{p.pid}/task")
        for task in tasks.iterdir() if tasks.exists() else ():
            try:
                children.update(int(c) for c in (task / "children").read_text().split())
            except FileNotFoundError:  # a thread of the launcher ended between the listing and the read
                continue
        return len(children) >= 4
    deadline = time.monotonic() + 30.0
    while not nodes_started() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(children) == 4, children  # monitor, planner, brake logic, plant
    time.sleep(3.0)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 130 and "the nodes were stopped" in err, err
    assert not [c for c in children if Path(f"/proc/{c}").exists()]


@pytest.mark.parametrize("args, text", [
    (["--steps", "0"], "--steps must be in [1, 100000]"),
    (["--brake-delay", "0.7"], "--brake-delay must be in [0, 0.5] s"),
    (["--brakes", "no-such-brake"], "--brakes 'no-such-brake' is neither a shipped brakes profile"),
    (["--sensors", "no-such-insole"], "--sensors 'no-such-insole' is neither a shipped sensors profile"),
    (["--seed", "-1"], "--seed must be in [0, 2147483647]"),
    (["--real-time-factor", "fast"], "--real-time-factor must be in (0, 1000] or 'max'"),
    (["--params", "/nonexistent/params.yaml"], "cannot be read as YAML"),
    (["--namespace", "exo 2"], "--namespace must be a ROS namespace"),
])
def test_bad_input_is_exit_2_before_anything_starts(args: list[str], text: str) -> None:
    p = subprocess.run([sys.executable, "-m", "exo_cli.main", "launch", *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2 and text in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_existing_bag_and_bad_parameter_values_are_exit_2(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "x").write_text("")
    p = subprocess.run([sys.executable, "-m", "exo_cli.main", "launch", "--bag", str(bag)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "already exists" in p.stderr, p.stderr
    params = tmp_path / "params.yaml"
    params.write_text("plant:\n  ros__parameters:\n    step_duration: -1.0\n")
    p = subprocess.run([sys.executable, "-m", "exo_cli.main", "launch", "--params", str(params)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "step_duration" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_brakes_profile_sets_the_plants_brake_parameters_and_the_reference() -> None:
    """``--brakes`` gives the plant node every field of the profile (``--brake-delay`` overrides its
    engagement), and the reference closed loop the same brakes (no DDS: the command lines only)."""
    from exo_cli.commands.launch import node_commands, options_of
    from exo_cli.main import build_parser
    from exo_core.devices.profiles import load_brakes

    parse = build_parser().parse_args
    opts = options_of(parse(["launch", "--brakes", "em-brake", "--brake-delay", "0.02"]))
    assert opts.brakes == replace(load_brakes("em-brake"), engage_delay=0.02)
    def effective(cmd: list[str]) -> dict[str, str]:  # rcl: the last -p of a name wins
        return dict(a.split(":=", 1) for a in cmd if a.startswith("brakes."))

    plant = effective(node_commands(opts)["plant"])
    assert plant == {"brakes.engage_delay": "0.02", "brakes.release_delay": "0.01", "brakes.jitter": "0.2",
                     "brakes.holding_torque": "190.0", "brakes.name": '"em-brake"'}  # the launch file's
    plain = effective(node_commands(options_of(parse(["launch", "--brake-delay", "0.01"])))["plant"])
    assert plain == {"brakes.engage_delay": "0.01", "brakes.release_delay": "0.0", "brakes.jitter": "0.0",
                     "brakes.holding_torque": "1000000.0", "brakes.name": '"ideal"'}


def test_sensors_and_policy_set_the_plant_and_the_brake_logic() -> None:
    """``--sensors`` gives the plant every field of the profile, ``--policy predictive`` the plant's encoders
    and the brake logic its policy with ``Policy.for_devices``'s settings (no DDS: the command lines)."""
    from exo_cli.commands.launch import brake_policy, node_commands, options_of
    from exo_cli.main import build_parser
    from exo_core.brake.policies import PolicyKind

    opts = options_of(build_parser().parse_args(["launch", "--sensors", "insole-200", "--brakes", "em-brake",
                                                 "--policy", "predictive", "--seed", "7"]))
    cmds = node_commands(opts)
    plant, brake = cmds["plant"], cmds["brake_logic"]
    assert "sensors.insole.rate:=200.0" in plant and "sensors.insole.latency:=0.002" in plant
    assert "encoders:=true" in plant and "seed:=7" in plant
    assert "policy:=predictive" in brake and "debounce:=0.01" in brake  # two 200 Hz samples
    policy = brake_policy(opts)
    lead = getattr(policy.config, "lock_lead", None)
    assert policy.kind is PolicyKind.PREDICTIVE and lead and f"predictive.lock_lead:={lead!r}" in brake
    contact = node_commands(options_of(build_parser().parse_args(["launch"])))
    assert "encoders:=true" not in contact["plant"] and "policy:=contact" in contact["brake_logic"]
    assert "debounce:=0.002" in contact["brake_logic"]
