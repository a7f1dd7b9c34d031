"""The scenario library against the live brake node over DDS; ``exo scenario run``'s exit codes and output.

Time: a scenario takes its own duration plus ~1-3 s (node start-up and discovery). The whole library is
~81 s of scenarios (~100 s here) and runs in full by default (issue 3: the library runs in CI against
the real node); ``EXO_SCENARIO_LIBRARY=subset`` runs a representative subset for a quick local run
(every fault kind, the restart, scuff, stumble, chatter and one cadence: ~40 s of scenarios).
test_brake_logic.py runs walk_100 besides. A run that failed while this machine was too busy to keep
the schedule is repeated (twice at most); if this test process itself still could not keep the
schedule (a message > 10 ms late), the test is skipped as inconclusive, with the runner's report.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from exo_core.brake.machine import SAFE_COMMANDS, Event, EventKind, Fault
from exo_core.brake.scenario import Observation, load_scenario
from exo_nodes.runtime.scenario_runner import DEFAULT_ALLOWANCE, LATE_MARGIN, judge, run_dds, runner_lateness

ROOT = Path(__file__).resolve().parents[2]
LIBRARY = sorted((ROOT / "scenarios").glob("*.yaml"))
SUBSET = {"both_feet_off", "dropout_one_foot", "early_contact_stumble", "heel_strike_chatter",
          "mid_swing_scuff", "nan_message", "out_of_order_message", "restart_single_support", "walk_125"}
FULL = os.environ.get("EXO_SCENARIO_LIBRARY", "full") != "subset"
SELECTED = [p for p in LIBRARY if FULL or p.stem in SUBSET]

STAND = """\
name: {name}
description: Standing for 1 s after the start.
samples:
  - stand: {{start: 0.0, duration: 1.0}}
expect:
  - {{t: 0.52, within: 0.03, event: recovered}}
  - {{t: 0.6, left: {left}, right: locked, phase: double_support, until: 1.0}}
"""


def test_the_subset_covers_every_fault_kind_and_exists() -> None:
    assert SUBSET <= {p.stem for p in LIBRARY}
    faults = {e.fault for p in LIBRARY if p.stem in SUBSET for e in load_scenario(p).expectations if e.fault}
    assert faults == set(Fault) - {Fault.OUT_OF_RANGE}  # no library scenario has an out-of-range load


@pytest.mark.parametrize("path", SELECTED, ids=[p.stem for p in SELECTED])
def test_library_scenario_passes_against_the_live_node(path: Path, tmp_path: Path, ros_domain: int) -> None:
    result, = run_dds([load_scenario(path)], log_dir=tmp_path, retries=2)
    if not result.passed and result.runner_late:
        pytest.skip(f"inconclusive, this machine is too busy: {result.disturbance}\n{result.report()}")
    assert result.passed, result.report()
    assert all(rc == 0 and locked for _, rc, locked in result.exits), result.exits


def test_a_window_is_widened_by_how_late_the_runner_sent_its_messages() -> None:
    """CI's failure (stop 8): both_feet_off's flight fault (t 2.0, within 0.11 s) arrived 0.5 ms past
    2.115 s because this process sent the 2.10 s samples 9.5 ms late. The node is judged from when
    its messages went out: the same observation passes with the lateness known, fails without it."""
    flight = next(e for e in load_scenario(ROOT / "scenarios" / "both_feet_off.yaml").expectations
                  if e.fault is Fault.FLIGHT)
    seen = [Observation(2.1155, SAFE_COMMANDS,  # over DDS an event is timed at its receipt
                        (Event(2.1155, EventKind.FAULT, None, Fault.FLIGHT, "flight"),))]
    schedule = {round(2.0 + 0.005 * k, 3): round(2.0 + 0.005 * k, 3) for k in range(40)}
    late = {**schedule, 2.1: 2.1095, 2.105: 2.1095}
    assert runner_lateness(schedule, 2.0, 2.11) == 0.0
    assert runner_lateness(late, 2.0, 2.11) == pytest.approx(0.0095)
    assert runner_lateness(late, 2.2, 2.3) == 0.0  # outside the window: nothing added
    on_time, = judge([flight], seen, SAFE_COMMANDS, schedule, DEFAULT_ALLOWANCE)[0]
    widened, slack = judge([flight], seen, SAFE_COMMANDS, late, DEFAULT_ALLOWANCE)
    assert not on_time.passed, on_time.detail
    only_late, = judge([flight], seen, SAFE_COMMANDS, schedule, DEFAULT_ALLOWANCE + LATE_MARGIN)[0]
    assert only_late.passed  # what makes run_dds repeat such a run (DdsResult.late_only)
    assert not judge([flight], [], SAFE_COMMANDS, schedule, DEFAULT_ALLOWANCE + LATE_MARGIN)[0][0].passed
    assert widened[0].passed and slack == [pytest.approx(0.0095)], widened[0].detail
    count = next(e for e in load_scenario(ROOT / "scenarios" / "both_feet_off.yaml").expectations
                 if e.count is not None)
    assert judge([count], seen, SAFE_COMMANDS, late, DEFAULT_ALLOWANCE)[1] == [0.0]  # counts not widened


def exo(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "exo_cli.main", "scenario", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def test_cli_pass_and_fail_exit_1_with_latencies_and_json(tmp_path: Path, ros_domain: int) -> None:
    (tmp_path / "ok.yaml").write_text(STAND.format(name="stand_ok", left="locked"))
    (tmp_path / "wrong.yaml").write_text(STAND.format(name="stand_wrong", left="unlocked"))
    launcher = Path(sys.prefix) / "lib" / "exo_nodes" / "brake_logic"  # what `ros2 run` runs
    run = exo("run", str(tmp_path / "ok.yaml"), str(tmp_path / "wrong.yaml"), "--node-cmd", str(launcher),
              "--json", "--log-dir", str(tmp_path / "logs"))
    assert run.returncode == 1, run.stderr
    doc = json.loads(run.stdout)
    ok, wrong = doc["scenarios"]
    assert not doc["passed"] and ok["passed"] and not wrong["passed"]
    assert [e["passed"] for e in wrong["expectations"]] == [True, False]
    recovered = ok["expectations"][0]
    assert recovered["latency_ms"] is not None and recovered["transport_ms"] is not None
    assert ok["exits"] == [{"signal": "SIGINT", "status": 0, "locked": True}]
    assert doc["event_latency_ms"]["n"] >= 2


def test_cli_text_report_exit_0(tmp_path: Path, ros_domain: int) -> None:
    (tmp_path / "ok.yaml").write_text(STAND.format(name="stand_ok", left="locked"))
    run = exo("run", str(tmp_path))  # a directory: its *.yaml
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.splitlines()
    assert lines[0].startswith("PASS stand_ok: 2/2 expectations over DDS (within + 5 ms)")
    assert "ok   #0 t=0.52+0.03 s: event recovered: at " in run.stdout and "message to output" in run.stdout
    assert lines[-1].startswith("1/1 scenarios passed over DDS; latency from the triggering message: ")


@pytest.mark.parametrize("args, message", [
    (["run"], "exo: name scenario files, a directory, or --library"),
    (["run", "missing.yaml"], "exo: scenario file missing.yaml cannot be read: No such file or directory."),
    (["run", "--node-cmd", "", "scenarios/walk_80.yaml"], "exo: --node-cmd is empty"),
    (["run", "--node-cmd", "/nonexistent/brake_logic", "scenarios/walk_80.yaml"],
     "exo: cannot start the node (/nonexistent/brake_logic): No such file or "
     "directory"),
    ([], "exo scenario: error: name an action: run (see exo scenario --help)"),
])
def test_cli_bad_input_is_one_line_exit_2(args: list[str], message: str) -> None:
    run = exo(*args)
    assert run.returncode == 2 and run.stderr.splitlines() == [message], run.stderr


def test_cli_bad_scenario_file_is_one_line_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(STAND.format(name="Bad Name", left="locked"))
    run = exo("run", str(bad))
    assert run.returncode == 2 and run.stderr.splitlines() == [
        f"exo: {bad}: name must be a lower-case word (letters, digits, _), got 'Bad Name'."], run.stderr
