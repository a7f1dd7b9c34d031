"""The sample bags in bags/: each replays (exo replay's node) into a fresh energy monitor, which gives the
recorded energies back; the fault bag holds the fall.

The replay leaves out what the monitor itself publishes (exo/energy, /diagnostics) and the log topics,
so the fresh monitor's exo/energy can be compared with the one recorded in the bag.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _harness import Inbox, Processes, wait_for, wait_for_match
from std_msgs.msg import Float64MultiArray

from exo_core.bag.reader import open_bag
from exo_nodes.interfaces import walk as wi

ROOT = Path(__file__).resolve().parents[2]
BAGS = ROOT / "bags"
NS = "/exo"  # the namespace the sample bags were recorded in (exo launch's default)
EXCLUDE = "/exo/energy|/diagnostics|/rosout|/parameter_events|/.*/transition_event"


def recorded_energies(bag_dir: Path) -> list[list[float]]:
    bag = open_bag(bag_dir)
    out = []
    for msg in bag.messages(topics=[f"{NS}/{wi.ENERGY_TOPIC}"]):
        out.append(list(bag.decode(msg).data))
    return out


@pytest.mark.parametrize("name", ["walk_exo", "walk_alone"])
def test_sample_walk_replays_into_a_fresh_monitor_with_the_recorded_energies(name: str, ros,
                                                                           processes: Processes) -> None:
    bag_dir = BAGS / name
    want = recorded_energies(bag_dir)
    assert len(want) >= 2, f"{name} holds {len(want)} step energies"
    node = ros.node("sample_bag_check", namespace=NS)
    inbox = Inbox()
    sub = node.create_subscription(Float64MultiArray, wi.ENERGY_TOPIC, inbox, wi.EVENT_QOS)
    processes.node("energy_monitor", "-r", f"__ns:={NS}")
    wait_for_match(sub)
    processes.node("replay", "-p", f"bag:={bag_dir}", "-p", "rate:=2.0", "-p", f"exclude_regex:={EXCLUDE}",
                   "-p", "delay:=2.0")
    wait_for(lambda: len(inbox.messages) >= len(want), 60.0, f"{len(want)} energies from the fresh monitor")
    got = [list(m.data) for m in inbox.messages[: len(want)]]
    labels = list(wi.ENERGY_LABELS)
    for g, w in zip(got, want, strict=True):
        for key in ("step", "W_ss", "W_ds", "W"):
            i = labels.index(key)
            assert g[i] == pytest.approx(w[i], rel=1e-9, abs=1e-9), (name, key, g, w)


def test_fault_bag_records_the_fall() -> None:
    bag = open_bag(BAGS / "fall_brake_delay")
    texts = []
    for msg in bag.messages(topics=["/diagnostics"]):
        for status in bag.decode(msg).status:
            texts.append(status.message)
    assert any("buckles" in t for t in texts), texts[-5:]
    assert not recorded_energies(BAGS / "fall_brake_delay")  # no step completed
