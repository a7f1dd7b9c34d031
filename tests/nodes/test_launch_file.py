"""launch/walk.launch.yaml, the graph for ``ros2 launch exo_nodes walk.launch.yaml`` (installed under
``share/exo_nodes/launch``).

``ros2 launch`` cannot be installed here, so the file is read the way launch_ros reads its YAML frontend, for
the part of it the file uses: ``arg`` (default, overridden by ``name:=value``), ``node`` (pkg, exec, name,
``if``, param name/value), the substitutions ``$(var NAME)`` and ``$(eval EXPR)``, and parameter values
typed by YAML, as launch_ros types them. Each node is then started as ``ros2 run`` would (the installed
launcher of pkg/exec, ``-r __node:=name -p name:=value``), in a ROS domain of its own, and the graph walks.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from _harness import Processes, find_executable, start_process, stop

from exo_nodes.runtime import registry

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "launch" / "walk.launch.yaml"
DOCS = ROOT / "msgs_doc"
ROS_OWN = {"use_sim_time"}
PARAM_ROW = re.compile(r"^\| `([^`]+)` \| (\w+) \| `([^`]*)` \|")
VAR = re.compile(r"\$\(var ([a-z_]+)\)")
EVAL = re.compile(r"^\$\(eval (.*)\)$")


def substitute(text: str, args: dict[str, str]) -> str:
    """``$(var NAME)`` then ``$(eval EXPR)`` (a Python expression), as launch evaluates them."""
    text = VAR.sub(lambda m: args[m.group(1)], text)
    m = EVAL.match(text)
    if m:
        return str(eval(yaml.safe_load(m.group(1)), {}, {}))  # noqa: S307 - the file's own expression
    return text


def typed(text: str) -> Any:
    """A substituted parameter value typed as launch_ros types it: a YAML scalar, else the string itself."""
    value = yaml.safe_load(text)
    return value if type(value) in (bool, int, float, str) else text


def nodes_of(path: Path, overrides: dict[str, str]) -> list[tuple[str, str, str, dict[str, Any]]]:
    """(exec, namespace, name, parameters) of every node the file starts with these ``name:=value``
    arguments."""
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    args: dict[str, str] = {}
    out = []
    for action in doc["launch"]:
        (kind, body), = action.items()
        if kind == "arg":
            args[body["name"]] = overrides.get(body["name"], body["default"])
        elif kind == "node":
            assert body["pkg"] == registry.PACKAGE
            if "if" in body and substitute(body["if"], args).lower() != "true":
                continue
            params = {}
            for p in body.get("param", []):
                value = p["value"]
                params[p["name"]] = typed(substitute(value, args)) if isinstance(value, str) else value
            out.append((body["exec"], substitute(body.get("namespace", "/"), args), body["name"], params))
        else:
            raise AssertionError(f"an action this reading does not know: {kind}")
    return out


def documented(node: str) -> set[str]:
    text = (DOCS / f"{node}.md").read_text(encoding="utf-8")
    return {m.group(1) for line in text.splitlines() if (m := PARAM_ROW.match(line))}


def test_the_launch_file_starts_every_node_with_parameters_it_declares() -> None:
    started = nodes_of(LAUNCH, {})
    assert [e for e, _, _, _ in started] == ["energy_monitor", "planner", "brake_logic", "plant"]
    assert {ns for _, ns, _, _ in started} == {"/exo"}  # today's /exo/... names are the defaults
    for exe, _, name, params in started:
        registry.lookup(exe)
        assert set(params) - ROS_OWN <= documented(name), (name, set(params) - ROS_OWN - documented(name))
    by_name = {name: params for _, _, name, params in started}
    assert by_name["brake_logic"] == {"use_sim_time": True, "autostart": True, "policy": "contact",
                                      "debounce": 0.002}
    assert by_name["plant"]["encoders"] is False and by_name["plant"]["real_time_factor"] == 1.0
    alone = nodes_of(LAUNCH, {"exo": "false"})
    assert [e for e, _, _, _ in alone] == ["energy_monitor", "planner", "plant"]
    assert nodes_of(LAUNCH, {"policy": "predictive"})[3][3]["encoders"] is True
    assert {ns for _, ns, _, _ in nodes_of(LAUNCH, {"namespace": "/exo2"})} == {"/exo2"}


def test_pip_install_puts_the_launch_file_under_share() -> None:
    installed = Path(sys.prefix) / "share" / registry.PACKAGE / "launch" / LAUNCH.name
    assert installed.read_text(encoding="utf-8") == LAUNCH.read_text(encoding="utf-8")


@pytest.mark.parametrize("policy, namespace", [("contact", "/exo"), ("predictive", "/exo2")])
def test_the_launch_file_walks(ros_domain: int, processes: Processes, monkeypatch: pytest.MonkeyPatch,
                               policy: str, namespace: str) -> None:
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)  # ros2 run's lookup of pkg/exec
    procs = []
    args = {"steps": "2", "real_time_factor": "max", "policy": policy, "namespace": namespace}
    for exe, ns, name, params in nodes_of(LAUNCH, args):
        processes.log_dir.mkdir(parents=True, exist_ok=True)
        file = processes.log_dir / f"{name}.params.yaml"  # launch_ros hands parameters over in a file
        file.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}), encoding="utf-8")
        argv = [str(find_executable(registry.PACKAGE, exe)), "--ros-args", "-r", f"__node:={name}",
                "-r", f"__ns:={ns}", "--params-file", str(file)]
        procs.append(processes.add(start_process(argv, name, processes.log_dir)))
    plant = procs[-1]
    plant.wait_for_output("walked 2 steps", timeout=120.0)
    assert "walking (in lockstep with the brake logic)" in plant.stderr()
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


def test_a_brake_logic_on_the_wall_clock_says_so_in_one_warn_line(ros_domain: int,
                                                                   processes: Processes) -> None:
    brake = processes.node("brake_logic", "-p", "autostart:=true")  # no use_sim_time
    processes.node("plant", "-p", "steps:=1")
    brake.wait_for_output("runs on the wall clock", timeout=60.0)
    lines = [line for line in brake.stderr().splitlines() if "runs on the wall clock" in line]
    assert len(lines) == 1 and "[WARN]" in lines[0], lines
    assert "/left/foot_wrench is stamped in simulated time" in lines[0] or "/right/foot_wrench" in lines[0]
    assert "-p use_sim_time:=true" in lines[0]
