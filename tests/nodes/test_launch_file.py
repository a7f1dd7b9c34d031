"""launch/walk.launch.yaml, the graph for ``ros2 launch exo_nodes walk.launch.yaml`` (installed under
``share/exo_nodes/launch``), which ``exo launch`` runs too.

``ros2 launch`` cannot be installed here, so the file is read the way launch_ros reads its YAML frontend
(``exo_nodes.runtime.launch_file``), and each node is started as ``ros2 launch`` would (the installed
launcher of pkg/exec, ``-r __node:=name -r __ns:=namespace``, the parameters in a ``--params-file``), in a
ROS domain of its own, and the graph walks.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest
import yaml
from _harness import DOMAIN_RANGE, NodeProcess, Processes, find_executable, start_process, stop, wait_for
from diagnostic_msgs.msg import DiagnosticArray
from test_launch import closed_loop

from exo_core.model.biped import Case
from exo_nodes.interfaces import brake as bi
from exo_nodes.runtime import registry
from exo_nodes.runtime.domains import free_domain
from exo_nodes.runtime.launch_file import LaunchFileError, read

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "launch" / "walk.launch.yaml"
DOCS = ROOT / "msgs_doc"
ROS_OWN = {"use_sim_time"}
PARAM_ROW = re.compile(r"^\| `([^`]+)` \| (\w+) \| `([^`]*)` \|")


def documented(node: str) -> set[str]:
    text = (DOCS / f"{node}.md").read_text(encoding="utf-8")
    return {m.group(1) for line in text.splitlines() if (m := PARAM_ROW.match(line))}


def test_the_launch_file_starts_every_node_with_parameters_it_declares() -> None:
    started = read(LAUNCH, {})
    assert [n.executable for n in started] == ["energy_monitor", "planner", "brake_logic", "plant"]
    assert {n.namespace for n in started} == {"/exo"}  # today's /exo/... names are the defaults
    for n in started:
        registry.lookup(n.executable)
        extra = set(n.parameters) - ROS_OWN - documented(n.name)
        assert n.package == registry.PACKAGE and not extra, (n.name, extra)
    by_name = {n.name: n.parameters for n in started}
    assert by_name["brake_logic"] == {"use_sim_time": True, "autostart": True, "policy": "contact",
                                      "debounce": 0.002}
    assert by_name["plant"]["encoders"] is False and by_name["plant"]["real_time_factor"] == 1.0
    assert by_name["energy_monitor"]["bag"] == ""  # a string, as launch_ros passes '' (not None)
    alone = read(LAUNCH, {"exo": "false"})
    assert [n.executable for n in alone] == ["energy_monitor", "planner", "plant"]
    assert read(LAUNCH, {"policy": "predictive"})[3].parameters["encoders"] is True
    assert {n.namespace for n in read(LAUNCH, {"namespace": "exo2"})} == {"/exo2"}
    with pytest.raises(LaunchFileError, match="declares no launch argument 'walker'"):
        read(LAUNCH, {"walker": "exo"})


def test_pip_install_puts_the_launch_file_under_share() -> None:
    installed = Path(sys.prefix) / "share" / registry.PACKAGE / "launch" / LAUNCH.name
    assert installed.read_text(encoding="utf-8") == LAUNCH.read_text(encoding="utf-8")


def start_graph(processes: Processes, args: dict[str, str], domain: int) -> list[NodeProcess]:
    """The launch file's nodes started as ``ros2 launch`` starts them (the installed launcher of pkg/exec,
    ``__node``/``__ns`` remaps, the parameters in a ``--params-file``), in ROS domain ``domain``."""
    procs = []
    for n in read(LAUNCH, args):
        log_dir = processes.log_dir / args["namespace"].strip("/")
        log_dir.mkdir(parents=True, exist_ok=True)
        file = log_dir / f"{n.name}.params.yaml"
        file.write_text(yaml.safe_dump({"/**": {"ros__parameters": n.parameters}}), encoding="utf-8")
        argv = [str(find_executable(n.package, n.executable)), "--ros-args", "-r", f"__node:={n.name}",
                "-r", f"__ns:={n.namespace}", "--params-file", str(file)]
        procs.append(processes.add(start_process(argv, n.name, log_dir, env={"ROS_DOMAIN_ID": str(domain)})))
    return procs


def test_two_graphs_from_the_launch_file_walk_side_by_side(ros, ros_domain: int, processes: Processes,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The recipe of docs/usage.md: one simulated exoskeleton per ROS domain (``/clock`` is per domain),
    each graph in its own namespace. Both walks run at once, each in lockstep with its own brake logic, and
    the contact graph's steps are the closed loop's (what it walks alone, tests/nodes/test_launch.py)."""
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)  # ros2 run's lookup of pkg/exec
    other = free_domain(DOMAIN_RANGE)  # held by this process: never the test run's own
    assert other != ros_domain
    steps: dict[int, float] = {}  # the /exo plant's step statuses (this test's domain): step -> W

    def diagnostics(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == "exo/plant: step":
                values = {kv.key: kv.value for kv in st.values}
                steps[int(float(values["step"]))] = float(values["W"])

    sub = ros.node("watcher").create_subscription(DiagnosticArray, bi.DIAGNOSTICS_TOPIC, diagnostics,
                                                  bi.DIAGNOSTICS_QOS)
    graphs = {"/exo": start_graph(processes, {"steps": "2", "real_time_factor": "max", "policy": "contact",
                                              "namespace": "/exo"}, ros_domain),
              "/exo2": start_graph(processes, {"steps": "2", "real_time_factor": "max",
                                               "policy": "predictive", "namespace": "/exo2"}, other)}
    for procs in graphs.values():
        procs[-1].wait_for_output("walked 2 steps", timeout=240.0)
    for ns, procs in graphs.items():
        err = procs[-1].stderr()
        assert "walking (in lockstep with the brake logic)" in err and "silent for" not in err, (ns, err)
    wait_for(lambda: len(steps) == 2, 10.0, "the /exo plant's two step statuses")
    assert sub.get_publisher_count() >= 1
    assert [steps[k] for k in sorted(steps)] == pytest.approx(closed_loop(Case.EXO, 2), rel=1e-9), steps
    for procs in graphs.values():
        for proc in reversed(procs):
            assert stop(proc).clean, proc.stderr()


def test_nodes_started_with_their_defaults_walk(ros_domain: int, processes: Processes) -> None:
    """``ros2 run exo_nodes <node>`` for every node, defaults only, plus ``use_sim_time:=true`` (ROS practice
    in a simulated-time graph) and the brake logic's ``autostart:=true`` (a lifecycle node stays
    unconfigured, both knees locked, until told): the graph walks (issue 15, "defaults that walk")."""
    sim = ["-p", "use_sim_time:=true"]
    for exe, extra in (("energy_monitor", sim), ("planner", sim),
                       ("brake_logic", [*sim, "-p", "autostart:=true"]), ("plant", ["-p", "steps:=2"])):
        processes.node(exe, *extra)
    plant = processes.started[-1]
    plant.wait_for_output("walked 2 steps", timeout=120.0)
    assert "fell" not in plant.stderr() and "walking (in lockstep with the brake logic)" in plant.stderr()
    for proc in processes.started:  # every node on the plant's clock: no false alarm
        assert "clock" not in "".join(line for line in proc.stderr().splitlines() if "[WARN]" in line)


def test_a_brake_logic_on_the_wall_clock_says_so_in_one_warn_line(ros_domain: int,
                                                                   processes: Processes) -> None:
    brake = processes.node("brake_logic", "-p", "autostart:=true")  # no use_sim_time
    processes.node("plant", "-p", "steps:=1")
    brake.wait_for_output("runs on the wall clock", timeout=60.0)
    lines = [line for line in brake.stderr().splitlines() if "runs on the wall clock" in line]
    assert len(lines) == 1 and "[WARN]" in lines[0], lines
    assert "/left/foot_wrench is stamped in simulated time" in lines[0] or "/right/foot_wrench" in lines[0]
    assert "-p use_sim_time:=true" in lines[0]


def test_a_planner_and_a_monitor_on_the_wall_clock_are_named_in_one_warn_line_each(
        ros_domain: int, processes: Processes) -> None:
    """The planner stamps its reference with its clock: the plant (the clock) names it; the monitor
    compares the joint states' stamps with its own clock."""
    monitor = processes.node("energy_monitor")  # neither with use_sim_time
    processes.node("planner")
    processes.node("brake_logic", "-p", "use_sim_time:=true", "-p", "autostart:=true")
    plant = processes.node("plant", "-p", "steps:=1")
    plant.wait_for_output("runs on another clock", timeout=60.0)
    monitor.wait_for_output("runs on the wall clock", timeout=60.0)
    lines = [line for line in plant.stderr().splitlines() if "clock" in line and "[WARN]" in line]
    assert len(lines) == 1 and "/reference is stamped" in lines[0], lines
    assert "publisher (/planner)" in lines[0] and "-p use_sim_time:=true" in lines[0], lines
    lines = [line for line in monitor.stderr().splitlines() if "runs on the wall clock" in line]
    assert len(lines) == 1 and "[WARN]" in lines[0], lines
    assert "/joint_states is stamped in simulated time" in lines[0], lines


def test_exo_launch_starts_what_the_launch_file_starts() -> None:
    """``exo launch`` reads the installed launch file: its nodes, names, namespace and parameters (its own
    settings come after them on each command line, so they win where both set one)."""
    from exo_cli.commands.launch import (
        brake_policy,
        launch_arguments,
        node_commands,
        options_of,
        parameter_text,
    )
    from exo_cli.main import build_parser
    from exo_nodes.runtime.launch_file import installed

    assert installed() == Path(sys.prefix) / "share" / registry.PACKAGE / "launch" / LAUNCH.name
    for argv in (["--steps", "3", "--policy", "predictive", "--namespace", "exo2"], ["--no-exo"]):
        opts = options_of(build_parser().parse_args(["launch", *argv]))
        commands = node_commands(opts)
        from_file = read(installed(), launch_arguments(opts, brake_policy(opts) if opts.exo else None))
        assert list(commands) == [n.name for n in from_file]
        for n in from_file:
            cmd = commands[n.name]
            assert cmd[cmd.index("--ros-args") + 1:][:4] == ["-r", f"__node:={n.name}", "-r",
                                                             f"__ns:={n.namespace}"]
            assert all(f"{k}:={parameter_text(v)}" in cmd for k, v in n.parameters.items()), (n.name, cmd)


def test_device_profiles_are_launch_arguments_through_generated_parameter_files() -> None:
    """``sensors:=`` and ``brakes:=`` load ``config/<kind>/<profile>.yaml`` (generated from the shipped
    profiles, installed under share/exo_nodes/config) into the plant's parameters."""
    from exo_core.devices.profiles import load_brakes, load_sensors, profile_names
    from exo_core.docs import leaves, regenerate_config

    assert regenerate_config(ROOT / "config") == [], "run python -m exo_core.docs --write"
    share = Path(sys.prefix) / "share" / registry.PACKAGE / "config"
    for kind, load in (("sensors", load_sensors), ("brakes", load_brakes)):
        for name in profile_names(kind):
            rel = Path(kind) / f"{name}.yaml"
            assert (share / rel).read_text() == (ROOT / "config" / rel).read_text(), f"reinstall: {rel}"
            plant = read(LAUNCH, {kind: name})[3].parameters
            want = {leaf.name: leaf.default for leaf in leaves(load(name), kind)}
            assert {k: plant[k] for k in want} == want, (kind, name)
    plant = read(LAUNCH, {"sensors": "insole-200", "brakes": "em-brake", "steps": "3"})[3].parameters
    assert plant["sensors.insole.rate"] == 200.0 and plant["brakes.engage_delay"] == 0.015
    assert plant["steps"] == 3  # the file's own values after the profiles
