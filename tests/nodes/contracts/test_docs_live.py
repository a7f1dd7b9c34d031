"""msgs_doc against the running nodes: topics and types of every publication and subscription, and
every documented parameter's default, introspected from a live node over DDS (issue 5).

Covers the planner, the plant, the energy monitor and the recorder (the brake logic and the replay node
have their own, deeper checks: test_brake_logic_doc.py, test_replay_doc.py). A doc row is
``| `topic` | `type` |`` under "## Publications" / "## Subscriptions"; the parameter table is the
generated one.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from _harness import Processes, stop, wait_for
from rcl_interfaces.msg import ParameterType
from rclpy.parameter_client import AsyncParameterClient

DOCS = Path(__file__).resolve().parents[3] / "msgs_doc"
ROW = re.compile(r"^\| `([^`]+)` \| `([^`]+)` \|")
PARAM_ROW = re.compile(r"^\| `([^`]+)` \| (\w+) \| `([^`]*)` \|")
ROS_OWN_TOPICS = {"/rosout", "/parameter_events"}
READY = {"planner": "plan at L = 0.5 m", "plant": "plan at L = 0.5 m"}
#: Start-up parameters: the plant with every documented publisher (the encoders only with encoders:=true).
ARGS = {"plant": ("-p", "paused:=true", "-p", "encoders:=true")}


def sections(text: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    current = ""
    for line in text.splitlines():
        if line.startswith("## "):
            current = line[3:].strip().lower()
            out.setdefault(current, [])
        elif current:
            out[current].append(line)
    return out


def documented_topics(node: str, section: str) -> set[tuple[str, str]]:
    lines = sections((DOCS / f"{node}.md").read_text(encoding="utf-8")).get(section, [])
    out = set()
    for line in lines:
        m = ROW.match(line)
        if m and "/msg/" in m.group(2):
            name = m.group(1) if m.group(1).startswith("/") else "/" + m.group(1)
            out.add((name, m.group(2)))
    return out


def documented_defaults(node: str) -> dict[str, tuple[str, str]]:
    text = (DOCS / f"{node}.md").read_text(encoding="utf-8")
    out = {}
    for line in text.splitlines():  # every parameter row: `name` | type | `default`
        m = PARAM_ROW.match(line)
        if m and m.group(2) in ("double", "integer", "bool", "string"):
            out[m.group(1)] = (m.group(2), m.group(3))
    return out


def matches(kind: str, doc: str, value) -> bool:  # noqa: ANN001 - a ParameterValue
    if kind == "double":  # .inf: an optional double left unset (YAML's spelling)
        want = math.inf if doc == ".inf" else float(doc)
        return value.type == ParameterType.PARAMETER_DOUBLE and math.isclose(value.double_value, want)
    if kind == "integer":
        return value.type == ParameterType.PARAMETER_INTEGER and value.integer_value == int(doc)
    if kind == "bool":
        return value.type == ParameterType.PARAMETER_BOOL and value.bool_value == (doc == "true")
    return value.type == ParameterType.PARAMETER_STRING and value.string_value == doc


@pytest.mark.parametrize("node", ["planner", "plant", "energy_monitor", "recorder"])
def test_live_node_matches_its_contract_document(ros, processes: Processes, node: str) -> None:
    proc = processes.node(node, *ARGS.get(node, ()))
    if node in READY:
        proc.wait_for_output(READY[node], timeout=30.0)
    probe = ros.node(f"{node}_contract_probe")
    want_pub = documented_topics(node, "publications")
    want_sub = documented_topics(node, "subscriptions")
    assert want_pub or node == "recorder", f"msgs_doc/{node}.md lists no publications"  # (it has none)

    def live(kind: str) -> set[tuple[str, str]]:
        get = (probe.get_publisher_names_and_types_by_node if kind == "pub"
               else probe.get_subscriber_names_and_types_by_node)
        try:
            pairs = get(node, "/")
        except Exception:  # the node is not in the graph yet
            return set()
        return {(n, t) for n, types in pairs for t in types if n not in ROS_OWN_TOPICS}

    wait_for(lambda: live("pub") >= want_pub and live("sub") >= want_sub, 15.0,
             f"{node}'s documented topics in the graph")
    assert live("pub") == want_pub, f"msgs_doc/{node}.md publications differ from the live node"
    assert live("sub") == want_sub, f"msgs_doc/{node}.md subscriptions differ from the live node"

    defaults = documented_defaults(node)
    assert defaults
    client = AsyncParameterClient(probe, node)
    assert client.wait_for_services(timeout_sec=10.0)
    overridden = {"paused", "encoders"} if node == "plant" else set()
    # one by one: a parameter declared without a value answers with none
    for name in sorted(set(defaults) - overridden):
        future = client.get_parameters([name])
        wait_for(future.done, 10.0, f"get_parameters {name}")
        values = future.result().values
        kind, doc = defaults[name]
        if doc == "unset":
            assert not values or values[0].type == ParameterType.PARAMETER_NOT_SET, (node, name, values)
            continue
        assert len(values) == 1 and matches(kind, doc, values[0]), (node, name, kind, doc, values)
    assert stop(proc).clean
