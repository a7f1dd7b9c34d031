"""msgs_doc/brake_logic.md: its generated parameter table is current, and a live node matches what it says.

The live check compares topics, types, reliability and durability (discovery does not carry the history
depth) and parameter names and defaults; the prose is for people.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from _harness import DISCOVERY_TIMEOUT, Processes, stop, wait_for
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import NodeNameNonExistentError
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from exo_core import docs
from exo_core.brake.machine import NODE_DEFAULTS

ROOT = Path(__file__).resolve().parents[3]
DOC = ROOT / "msgs_doc" / "brake_logic.md"
NODE = "brake_logic"
STANDARD_PUBLICATIONS = {"/rosout", "/parameter_events", f"/{NODE}/transition_event"}
STANDARD_PARAMETERS = {"use_sim_time", "start_type_description_service"}  # every rclpy node's
ROW = re.compile(r"^\| `([^`]+)` \| (.+?) \|")


def section(title: str) -> list[list[str]]:
    """The table rows (cells) of a ``## title`` section of the doc (up to the next ``## ``)."""
    text = DOC.read_text(encoding="utf-8").split(f"\n## {title}\n", 1)[1].split("\n## ", 1)[0]
    return [[c.strip() for c in line.strip("|").split(" | ")] for line in text.splitlines()
            if ROW.match(line)]


def topics(title: str) -> dict[str, tuple[str, str]]:
    """Fully qualified topic -> (type, QoS text) of the Subscriptions or Publications table."""
    out = {}
    for cells in section(title):
        name = cells[0].strip("`")
        out[name if name.startswith("/") else "/" + name] = (cells[1].strip("`"), cells[2])
    return out


def documented_parameters() -> dict[str, str]:
    """Parameter name -> default text, from every parameter table of the doc."""
    return {cells[0].strip("`"): cells[2].strip("`") for cells in section("Parameters")}


def test_generated_parameter_table_is_current() -> None:
    stale = docs.regenerate(ROOT / "msgs_doc")
    assert str(DOC) not in stale, "regenerate: python -m exo_core.docs --write"
    assert docs.parameter_table_markdown(NODE_DEFAULTS) in DOC.read_text(encoding="utf-8")


def test_splice_replaces_only_its_block_and_needs_the_markers() -> None:
    begin, end = docs.BEGIN_MARK.format(name="t"), docs.END_MARK.format(name="t")
    text = f"before\n{begin}\nold\n{end}\nafter\n"
    assert docs.splice(text, "t", "new\n") == f"before\n{begin}\nnew\n{end}\nafter\n"
    with pytest.raises(ValueError, match="no block 'u'"):
        docs.splice(text, "u", "x")


def _qos_text(qos) -> str:
    reliability = {ReliabilityPolicy.RELIABLE: "reliable", ReliabilityPolicy.BEST_EFFORT: "best effort"}
    durability = {DurabilityPolicy.VOLATILE: "volatile", DurabilityPolicy.TRANSIENT_LOCAL: "transient local"}
    return f"{reliability[qos.reliability]}, {durability[qos.durability]}"


def _call(node, srv_type, name: str, request):
    client = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT), name
    future = client.call_async(request)
    wait_for(future.done, DISCOVERY_TIMEOUT, f"a reply from {name}")
    return future.result()


def test_live_node_matches_the_doc(ros, processes: Processes) -> None:
    publications, subscriptions = topics("Publications"), topics("Subscriptions")
    proc = processes.node(NODE, "-p", "autostart:=true", "-p", "policy:=predictive")  # every subscription
    node = ros.node("doc_checker")

    def graph() -> tuple[dict[str, list[str]], dict[str, list[str]]] | None:
        try:
            pubs = dict(node.get_publisher_names_and_types_by_node(NODE, "/"))
            subs = dict(node.get_subscriber_names_and_types_by_node(NODE, "/"))
        except NodeNameNonExistentError:  # not discovered yet
            return None
        return (pubs, subs) if set(publications) <= set(pubs) and set(subscriptions) <= set(subs) else None

    # 3 x the discovery timeout, though the last CI failure here was not slow discovery: an in-process
    # brake_logic of test_brake_logic.py stayed in the graph and the by-name queries read that one
    try:
        pubs, subs = wait_for(graph, 3 * DISCOVERY_TIMEOUT, "the node's topics in the graph")
    except TimeoutError as exc:
        seen = node.get_node_names_and_namespaces()
        ghost = " (two of that name: the by-name queries may read one an earlier test left behind)" \
            if seen.count((NODE, "/")) > 1 else ""
        raise AssertionError(f"{exc}; nodes seen: {seen}{ghost}; node alive: {proc.alive()}\n"
                             f"{proc.stderr()}") from None
    assert {t: types for t, types in pubs.items() if t not in STANDARD_PUBLICATIONS} == {
        t: [typ] for t, (typ, _) in publications.items()}
    assert subs == {t: [typ] for t, (typ, _) in subscriptions.items()}
    for table, infos in ((publications, node.get_publishers_info_by_topic),
                         (subscriptions, node.get_subscriptions_info_by_topic)):
        for topic, (_, qos) in table.items():
            mine = [i for i in infos(topic) if i.node_name == NODE]
            assert len(mine) == 1 and qos.startswith(_qos_text(mine[0].qos_profile)), (topic, qos)

    names = _call(node, ListParameters, f"/{NODE}/list_parameters", ListParameters.Request()).result.names
    documented = documented_parameters()
    assert set(names) - STANDARD_PARAMETERS == set(documented)
    values = _call(node, GetParameters, f"/{NODE}/get_parameters", GetParameters.Request(
        names=list(documented))).values
    live = {n: docs.format_value(parameter_value_to_python(v))
            for n, v in zip(documented, values, strict=True)}
    assert live == {**documented, "autostart": "true", "policy": "predictive"}  # set; every other a default
    assert stop(proc).clean
