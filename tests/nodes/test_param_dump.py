"""``ros2 param dump`` of every node, fed back with ``--params-file`` and with ``ros2 param load``, gives the
node's configuration back (issue 15, "parameters round-trip").

ros2cli is not installable here, so its two verbs are done the way Jazzy's ros2param does them, over the
node's real parameter services: *dump* lists every parameter, gets them in one request (rclpy answers
nothing at all for the request if one of them has no value) and writes ``/<node>: ros__parameters:`` with
dotted names nested; *load* reads the file with ``rclpy.parameter.parameter_dict_from_yaml_file`` (which
turns every value into text and guesses its type again: ``1e-05`` and ``inf`` come back as strings) and
sends all of it in one SetParameters request.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from _harness import Processes, RosSession, stop, wait_for

ROOT = Path(__file__).resolve().parents[2]
BAG = ROOT / "bags" / "walk_exo"

#: node -> (start-up arguments that differ from the defaults, run-time changes that ``load`` must undo)
CASES: dict[str, tuple[list[str], dict[str, Any]]] = {
    "brake_logic": (["-p", "load_on:=150.0", "-p", "load_off:=120.0", "-p", "policy:=predictive"],
                    {"load_on": 170.0, "debounce": 0.01, "stale_timeout": 0.08}),
    "planner": (["-p", "step_length:=0.45", "-p", "payload_mass:=30.0"], {"step_length": 0.5}),
    "plant": (["-p", "paused:=true", "-p", "friction:=10.0", "-p", "sensors.insole.noise:=1e-05"],
              {"real_time_factor": 2.0}),
    "energy_monitor": (["-p", "summary_period:=0.5"], {}),
    "brake_driver": ([], {}),
    "replay": (["-p", f"bag:={BAG}", "-p", "start_paused:=true", "-p", "topics:=['/exo/energy']"],
               {"rate": 3.0}),
}


class ParamVerbs:
    """ros2param's dump and load, from a client node of this test's rclpy session."""

    def __init__(self, ros: RosSession) -> None:
        self.node = ros.node("param_verbs")

    def call(self, srv: Any, target: str, service: str, request: Any) -> Any:
        """One request, asked again (up to 3 times, a new client each) when no reply comes: right after a
        node restarts, a request can go to the endpoint of the process that just exited (CI saw one lost
        so). The services are idempotent: the node's verdict is its reply, not the transport's loss."""
        for _ in range(3):
            client = self.node.create_client(srv, f"/{target}/{service}")
            assert client.wait_for_service(timeout_sec=30.0), f"/{target}/{service} did not appear"
            future = client.call_async(request)
            try:
                wait_for(future.done, 10.0, f"a reply from /{target}/{service}")
                return future.result()
            except TimeoutError:
                self.node.destroy_client(client)
        raise AssertionError(f"no reply from /{target}/{service} to 3 requests")

    def dump(self, target: str) -> dict[str, Any]:
        """Every parameter of ``target``, name -> value (what ``ros2 param dump`` writes)."""
        from rcl_interfaces.srv import GetParameters, ListParameters
        from rclpy.parameter import parameter_value_to_python

        listed = self.call(ListParameters, target, "list_parameters", ListParameters.Request())
        names = sorted(listed.result.names)
        values = self.call(GetParameters, target, "get_parameters", GetParameters.Request(names=names)).values
        assert len(values) == len(names), f"/{target} answered {len(values)} of {len(names)} parameters"
        return {n: parameter_value_to_python(v) for n, v in zip(names, values, strict=True)}

    @staticmethod
    def write(target: str, values: dict[str, Any], path: Path) -> Path:
        """The dump file: dotted names nested, as ros2param's ``insert_dict`` does."""
        nested: dict[str, Any] = {}
        for name, value in values.items():
            *head, last = name.split(".")
            d = nested
            for key in head:
                d = d.setdefault(key, {})
            d[last] = value
        path.write_text(yaml.dump({f"/{target}": {"ros__parameters": nested}}, default_flow_style=False),
                        encoding="utf-8")
        return path

    def set(self, target: str, values: dict[str, Any]) -> list[tuple[bool, str]]:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
        return [(r.successful, r.reason) for r in self.call(SetParameters, target, "set_parameters",
                                                             request).results]

    def load(self, target: str, path: Path) -> list[tuple[bool, str]]:
        """``ros2 param load /target FILE``: the whole file in one SetParameters request."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import parameter_dict_from_yaml_file

        params = parameter_dict_from_yaml_file(str(path), target_nodes=[f"/{target}"])
        request = SetParameters.Request(parameters=list(params.values()))
        return [(r.successful, r.reason) for r in self.call(SetParameters, target, "set_parameters",
                                                             request).results]


@pytest.mark.parametrize("node", sorted(CASES))
def test_a_dump_fed_back_gives_the_configuration_back(node: str, ros: RosSession, processes: Processes,
                                                      tmp_path: Path) -> None:
    args, changes = CASES[node]
    verbs = ParamVerbs(ros)
    proc = processes.node(node, *args)
    dumped = verbs.dump(node)
    assert len(dumped) > len(args) // 2 + 2 and None not in dumped.values(), dumped  # own ones, not only ROS
    for arg in args[1::2]:  # the start-up values are in the dump
        name, value = arg.split(":=", 1)
        assert str(dumped[name]).lower() == str(yaml.safe_load(value)).lower(), (name, dumped[name])
    file = verbs.write(node, dumped, tmp_path / f"{node}.yaml")

    if changes:  # ros2 param load of the dump undoes run-time changes
        assert all(ok for ok, _ in verbs.set(node, changes)), verbs.set(node, changes)
        assert {k: verbs.dump(node)[k] for k in changes} == changes
        results = verbs.load(node, file)
        refused = [reason for ok, reason in results if not ok]
        assert all("read-only" in r for r in refused), refused  # start_type_description_service
        assert verbs.dump(node) == dumped
    assert stop(proc).clean, proc.stderr()

    again = processes.node(node, "--params-file", str(file))  # the dump as the only start-up input
    again.wait_for_output("ready (start-up", timeout=120.0)
    assert verbs.dump(node) == dumped
    assert stop(again).clean, again.stderr()
