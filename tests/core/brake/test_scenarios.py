"""Scenario library and format (exo_core.brake.scenario): every library scenario passes under the pure runner,
the generators produce what the format promises, expectations are judged as documented, and malformed
files give one-sentence errors naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from exo_core.brake.machine import SAFE_COMMANDS, Brake, BrakeConfig, Commands, Event, EventKind, Fault, Phase
from exo_core.brake.scenario import (
    Message,
    Observation,
    Restart,
    Scenario,
    ScenarioError,
    Walk,
    check_expectations,
    expand,
    load_scenario,
    run_scenario,
    scenario_from_mapping,
)
from exo_core.common.errors import ExoError
from exo_core.common.types import Leg

LIBRARY = Path(__file__).resolve().parents[3] / "scenarios"
FILES = sorted(LIBRARY.glob("*.yaml"))
REQUIRED = {"walk_80", "walk_100", "walk_125", "heel_strike_chatter", "mid_swing_scuff",
            "long_double_stance", "standing_still", "dropout_one_foot", "dropout_both_feet", "both_feet_off",
            "early_contact_stumble", "nan_message", "out_of_order_message", "restart_single_support",
            "predictive_walk", "predictive_mid_swing_scuff", "predictive_heel_strike_chatter",
            "predictive_encoder_fault", "predictive_encoder_dropout"}
L, R = Leg.LEFT, Leg.RIGHT


def minimal(**extra: object) -> dict[str, object]:
    data: dict[str, object] = {"name": "x", "description": "a test", "samples": [{"t": 0.0, "leg": "left",
                                                                                  "load": 1.0}],
                               "expect": [{"t": 0.0, "left": "locked"}]}
    data.update(extra)
    return data


# --- the library ------------------------------------------------------------------------------------------


def test_library_covers_the_issue() -> None:
    names = [load_scenario(p).name for p in FILES]
    assert len(names) == len(set(names))
    assert REQUIRED <= set(names), REQUIRED - set(names)
    for p in FILES:
        assert load_scenario(p).name == p.stem


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_library_scenario_passes(path: Path) -> None:
    sc = load_scenario(path)
    assert len(sc.description) > 80 and len(sc.expectations) >= 5
    assert any(e.is_state for e in sc.expectations) and any(not e.is_state for e in sc.expectations)
    result = run_scenario(sc)
    assert result.passed, result.report()
    assert result.report().startswith(f"PASS {sc.name}:")
    for r in result.results:
        if r.latency is not None:
            assert 0.0 <= r.latency <= r.expectation.within + 1e-9


def test_a_wrong_expectation_fails_with_a_reason() -> None:
    sc = load_scenario(LIBRARY / "walk_100.yaml")
    wrong = dataclasses.replace(sc.expectations[1], left=Brake.UNLOCKED, right=Brake.UNLOCKED)
    result = run_scenario(dataclasses.replace(sc, expectations=(wrong,)))
    assert not result.passed
    assert "never matched" in result.results[0].detail and result.report().startswith("FAIL walk_100")


def test_config_overrides_reach_the_logic() -> None:
    sc = load_scenario(LIBRARY / "mid_swing_scuff.yaml")
    # with no dwell the 30 ms scuff at 1.25 s becomes a (brief) touchdown: the scenario must notice
    result = run_scenario(sc, dataclasses.replace(sc.config, min_swing_time=0.0))
    assert not result.passed
    over = scenario_from_mapping(minimal(config={"debounce": 0.05}))
    assert over.config.debounce == 0.05 and dict(over.overrides) == {"debounce": 0.05}


# --- expansion --------------------------------------------------------------------------------------------


def test_walk_timeline_and_loads() -> None:
    w = Walk(start=1.0, cadence=100.0, steps=3, first=Leg.RIGHT)
    assert (w.period, w.liftoff(0), w.touchdown(0), w.liftoff(1), w.end) == pytest.approx((0.6, 1.12, 1.6,
                                                                                            1.72, 2.92))
    assert (w.swing_leg(0), w.swing_leg(1)) == (R, L)
    sc = scenario_from_mapping(minimal(samples=[{"walk": {"start": 1.0, "cadence": 100, "steps": 3,
                                                          "first": "right"}}]))
    msgs = [m for m in expand(sc) if isinstance(m, Message)]
    by = {(round(m.t, 6), m.sample.leg): m.sample.load for m in msgs}
    assert by[1.0, L] == by[1.0, R] == 350.0  # starts at load/2 each
    assert by[1.3, R] == 0.0 and by[1.3, L] == 700.0  # right swing
    assert by[1.66, R] == pytest.approx(350.0) and by[1.66, L] == pytest.approx(350.0)  # mid double support
    assert by[2.0, L] == 0.0 and by[2.0, R] == 700.0  # left swing
    assert all(abs(by[t, L] + by[t, R] - 700.0) < 1e-6 for t, _ in by)  # load conserved
    times = [m.t for m in msgs]
    assert times == sorted(times) and times[0] == 1.0 and times[-1] == pytest.approx(2.915)
    assert [m.sample.leg for m in msgs[:2]] == [L, R] and all(m.sample.stamp == m.t for m in msgs)


def test_chatter_noise_and_stand() -> None:
    sc = scenario_from_mapping(minimal(samples=[
        {"walk": {"start": 0.0, "cadence": 100, "steps": 1, "chatter": 0.04, "chatter_period": 0.02}},
        {"stand": {"start": 0.72, "duration": 0.1, "split": 0.25, "noise": 5, "seed": 3}}]))
    by = {(round(m.t, 6), m.sample.leg): m.sample.load for m in expand(sc) if isinstance(m, Message)}
    assert [by[round(0.6 + 0.005 * i, 6), L] == 0.0 for i in range(8)] == [False, False, True, True] * 2
    assert by[0.6, L] == 300.0
    assert abs(by[0.75, L] - 175.0) <= 5.0 and abs(by[0.75, R] - 525.0) <= 5.0 and by[0.75, L] != 175.0
    assert expand(sc) == expand(sc)  # seeded


def test_hold_set_drop_single_and_restart() -> None:
    sc = scenario_from_mapping(minimal(samples=[
        {"hold": {"leg": "left", "start": 0.0, "end": 0.05, "load": 10}},
        {"hold": {"leg": "right", "start": 0.0, "end": 0.05, "contact": True, "rate_hz": 100}},
        {"set": {"leg": "left", "start": 0.01, "end": 0.02, "load": math.nan}},
        {"set": {"leg": "right", "start": 0.02, "end": 0.03, "contact": False}},
        {"drop": {"leg": "both", "start": 0.04, "end": 0.05}},
        {"t": 0.02, "leg": "left", "load": 5, "stamp": 0.001},
        {"restart": {"t": 0.02}}]))
    out = expand(sc)
    assert isinstance(out[0], Message) and out[0].t == 0.0
    restart_at = [i for i, x in enumerate(out) if isinstance(x, Restart)]
    assert len(restart_at) == 1 and all(x.t < 0.02 for x in out[:restart_at[0]])  # first among equal times
    msgs = [x for x in out if isinstance(x, Message)]
    left = [(m.t, m.sample.load) for m in msgs if m.sample.leg is L]
    assert [t for t, _ in left] == [0.0, 0.005, 0.01, 0.015, 0.02, 0.02, 0.025, 0.03, 0.035]
    assert math.isnan(left[2][1]) and math.isnan(left[3][1]) and left[4][1] == 10.0
    assert [m.sample.stamp for m in msgs if m.t == 0.02 and m.sample.leg is L] == [0.02, 0.001]
    right = [(m.t, m.sample.contact) for m in msgs if m.sample.leg is R]
    assert right == [(0.0, True), (0.01, True), (0.02, False), (0.03, True)]


# --- expectations ----------------------------------------------------------------------------------------


def ev(t: float, kind: EventKind, leg: Leg | None = None, fault: Fault | None = None) -> Event:
    return Event(t, kind, leg, fault, "why.")


FREE_R = Commands(Brake.LOCKED, Brake.UNLOCKED, Phase.LEFT_STANCE)
DS = Commands(Brake.LOCKED, Brake.LOCKED, Phase.DOUBLE_SUPPORT)
TIMELINE = (Observation(0.0, SAFE_COMMANDS, (ev(0.0, EventKind.FAULT, fault=Fault.RESTART),)),
            Observation(0.5, DS, (ev(0.5, EventKind.RECOVERED),)),
            Observation(1.01, FREE_R, (ev(1.01, EventKind.LIFTOFF, R), ev(1.01, EventKind.UNLOCK, R))),
            Observation(1.5, DS, (ev(1.5, EventKind.TOUCHDOWN, R),)))


@pytest.mark.parametrize("expect, passed, latency", [
    ({"t": 1.0, "within": 0.02, "right": "unlocked", "phase": "left_stance"}, True, 0.01),
    ({"t": 1.0, "within": 0.005, "right": "unlocked"}, False, None),
    ({"t": 1.2, "right": "unlocked", "until": 1.49}, True, 0.0),
    ({"t": 1.2, "right": "unlocked", "until": 1.6}, False, 0.0),
    ({"t": 0.2, "phase": "safe"}, True, 0.0),
    ({"t": 0.0, "within": 0.6, "event": "recovered"}, True, 0.5),
    ({"t": 0.0, "within": 0.1, "fault": "restart"}, True, 0.0),
    ({"t": 0.0, "within": 0.1, "fault": "stale"}, False, None),
    ({"t": 0.0, "until": 2.0, "fault": "any", "count": 1}, True, None),
    ({"t": 0.1, "until": 2.0, "fault": "any", "count": 0}, True, None),
    ({"t": 1.0, "within": 0.5, "event": "touchdown", "leg": "left"}, False, None),
    ({"t": 1.0, "within": 0.5, "event": "touchdown", "leg": "right"}, True, 0.5),
])
def test_expectation_semantics(expect: dict[str, object], passed: bool, latency: float | None) -> None:
    sc = scenario_from_mapping(minimal(expect=[expect]))
    (res,) = check_expectations(sc.expectations, TIMELINE)
    assert res.passed is passed, res.detail
    assert res.latency == (None if latency is None else pytest.approx(latency))
    assert res.detail.endswith(".") and sc.expectations[0].describe().startswith(f"t={expect['t']:g}")


def test_before_the_first_observation_the_state_is_safe() -> None:
    sc = scenario_from_mapping(minimal(expect=[{"t": 0.0, "phase": "safe", "left": "locked"}]))
    assert check_expectations(sc.expectations, ())[0].passed


# --- malformed files ------------------------------------------------------------------------------------


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.yaml"
    p.write_text(text, encoding="utf-8")
    return p


GOOD = """name: x
description: a test
samples:
  - {t: 0.0, leg: left, load: 1}
expect:
  - {t: 0.0, left: locked}
"""


@pytest.mark.parametrize("text, message", [
    ("name: [unclosed", r"is not valid YAML at line 1\."),
    ("- a\n- b\n", r"bad\.yaml: must be a mapping"),
    (GOOD + "colour: red\n", r"colour is not a known field"),
    (GOOD.replace("name: x\n", ""), r"name is required\."),
    (GOOD.replace("name: x", "name: Walk Fast"), r"name must be a lower-case word"),
    (GOOD.replace("description: a test", "description: ''"), r"description must be a non-empty text"),
    (GOOD.replace("leg: left", "leg: middle"), r"samples\[0\]\.leg must be one of left, right, got 'middle'"),
    (GOOD.replace("load: 1", "load: 1, contact: true"), r"samples\[0\] needs exactly one of load"),
    (GOOD.replace("load: 1", "contact: 1"), r"samples\[0\]\.contact must be true or false"),
    (GOOD.replace("t: 0.0, leg", "t: .nan, leg"), r"samples\[0\]\.t must be in \[0, 100000\] s, got nan"),
    (GOOD.replace("load: 1", "load: heavy"), r"samples\[0\]\.load must be a number"),
    (GOOD.replace("{t: 0.0, leg: left, load: 1}", "{walk: {start: 0, cadence: 500, steps: 2}}"),
     r"samples\[0\]\.walk\.cadence must be in \[30, 200\] steps/min, got 500"),
    (GOOD.replace("{t: 0.0, leg: left, load: 1}", "{walk: {start: 0, cadence: 100, steps: 2.5}}"),
     r"samples\[0\]\.walk\.steps must be a whole number"),
    (GOOD.replace("{t: 0.0, leg: left, load: 1}", "{walk: {start: 0, steps: 2}}"),
     r"samples\[0\]\.walk\.cadence is required\."),
    (GOOD.replace("{t: 0.0, leg: left, load: 1}", "{walk: {start: 0, cadence: 100, steps: 2, pace: 3}}"),
     r"samples\[0\]\.walk\.pace is not a known field"),
    (GOOD.replace("{t: 0.0, leg: left, load: 1}", "{jump: {t: 1}}"), r"samples\[0\] must be a message"),
    (GOOD.replace("{t: 0.0, leg: left, load: 1}", "{drop: {leg: feet, start: 0, end: 1}}"),
     r"samples\[0\]\.drop\.leg must be one of left, right, both, encoders, all"),
    (GOOD.replace("{t: 0.0, leg: left, load: 1}", "{set: {leg: left, start: 1, end: 0.5, load: 0}}"),
     r"samples\[0\]\.set\.end must be after start"),
    (GOOD.replace("{t: 0.0, leg: left, load: 1}", "{hold: {leg: left, start: 0, end: 1}}"),
     r"samples\[0\]\.hold needs exactly one of load"),
    (GOOD.replace("samples:\n  - {t: 0.0, leg: left, load: 1}", "samples: []"),
     r"samples must be a non-empty"),
    (GOOD.replace("{t: 0.0, left: locked}", "{left: locked}"), r"expect\[0\]\.t is required\."),
    (GOOD.replace("{t: 0.0, left: locked}", "{t: 0, left: open}"),
     r"expect\[0\]\.left must be one of locked, unlocked"),
    (GOOD.replace("{t: 0.0, left: locked}", "{t: 0, fault: wobble}"), r"expect\[0\]\.fault must be one of"),
    (GOOD.replace("{t: 0.0, left: locked}", "{t: 0, left: locked, fault: stale}"),
     r"expect\[0\]\.left cannot be combined"),
    (GOOD.replace("{t: 0.0, left: locked}", "{t: 0, event: touchdown, fault: stale}"),
     r"expect\[0\]\.fault goes only with event: fault"),
    (GOOD.replace("{t: 0.0, left: locked}", "{t: 0, within: 1}"), r"expect\[0\] needs left, right or phase"),
    (GOOD.replace("{t: 0.0, left: locked}", "{t: 0, left: locked, count: 1}"),
     r"expect\[0\]\.count goes only with an event"),
    (GOOD.replace("{t: 0.0, left: locked}", "{t: 0, fault: any, count: 1.5}"),
     r"expect\[0\]\.count must be a whole number"),
    (GOOD.replace("{t: 0.0, left: locked}", "{t: 2, until: 1, fault: any}"), r"expect\[0\]\.until must be"),
    (GOOD.replace("{t: 0.0, left: locked}", "{t: 0, left: locked, soon: true}"),
     r"expect\[0\]\.soon is not a known field"),
    (GOOD + "config: {load_off: 150}\n", r"bad\.yaml: load_off must be below load_on \(100 N\)"),
    (GOOD + "config: {debounce: 1}\n", r"bad\.yaml: config\.debounce must be in \[0, 0\.2\] s, got 1"),
    (GOOD + "config: {stiffness: 1}\n", r"config\.stiffness is not a known field"),
    (GOOD + "tick_period: 0\n", r"tick_period must be a finite number"),
])
def test_malformed_files_give_one_sentence_errors(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ExoError, match=message) as info:
        load_scenario(path)
    text_of = str(info.value)
    assert str(path) in text_of and text_of.endswith(".") and "\n" not in text_of
    assert isinstance(info.value, ScenarioError)


def test_good_file_and_unreadable_file(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, GOOD))
    assert isinstance(sc, Scenario) and sc.config == BrakeConfig() and sc.tick_period == 0.01
    with pytest.raises(ScenarioError, match=r"scenario file .*missing\.yaml cannot be read"):
        load_scenario(tmp_path / "missing.yaml")


# --- the predictive policy's scenarios --------------------------------------------------------------------


def test_predictive_scenario_gives_encoders_a_plan_and_node_parameters() -> None:
    """``policy: predictive`` runs the predictive policy (node parameters ``policy``, ``predictive.*``), a
    walk with ``encoders`` also gives encoder messages whose ankle-to-ankle span is the step length at each
    touchdown, ``joints`` and ``drop: {leg: encoders}`` inject encoder faults."""
    from exo_core.brake.machine import JointSample
    from exo_core.brake.predictive import step_span
    from exo_core.brake.scenario import Message, expand

    sc = scenario_from_mapping(minimal(
        policy="predictive", predictive={"lock_angle": 0.05}, plan={"step_length": 0.5, "step_duration": 0.6},
        samples=[{"walk": {"start": 0.0, "cadence": 100, "steps": 2, "encoders": True,
                           "double_support": 0.04}},
                 {"drop": {"leg": "encoders", "start": 0.3, "end": 0.31}},
                 {"joints": {"t": 0.3, "left_knee": math.nan}}]))
    assert sc.policy.uses_joints and sc.plan is not None and sc.plan.step_length == 0.5
    assert dict(sc.overrides) == {"policy": "predictive", "predictive.lock_angle": 0.05}
    joints = [m for m in expand(sc) if isinstance(m, Message) and isinstance(m.sample, JointSample)]
    assert len([j for j in joints if 0.3 - 1e-9 <= j.t < 0.31 - 1e-9]) == 1  # dropped, then the NaN one
    assert any(math.isnan(j.sample.knee[0]) for j in joints)
    at_touchdown = next(j.sample for j in joints if abs(j.t - 0.6) < 1e-9)
    span = step_span(at_touchdown.knee, at_touchdown.hip, 0.45, 0.55, L)
    assert span == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize("extra, message", [
    ({"policy": "clever"}, r"policy must be one of contact, predictive"),
    ({"predictive": {"lock_lead": 0.1}}, r"predictive goes only with policy: predictive"),
    ({"policy": "predictive", "predictive": {"lock_lead": 9}},
     r"predictive\.lock_lead must be in \[0, 0\.5\] s"),
    ({"plan": {"step_length": 0.5}}, r"plan needs exactly step_length \(m\) and step_duration \(s\)"),
    ({"plan": {"step_length": 0.5, "step_duration": -1}}, r"plan\.step_duration must be a finite number"),
])
def test_bad_policy_or_plan_is_one_sentence(extra: dict[str, object], message: str) -> None:
    with pytest.raises(ExoError, match=message) as info:
        scenario_from_mapping(minimal(**extra), "bad.yaml")
    assert "\n" not in str(info.value)
