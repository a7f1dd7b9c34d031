"""The ``exo`` command line as a user runs it (a separate process, exit codes, stdout/stderr); its verbs."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from exo_cli.main import PACKAGE, VERBS, build_parser

ROOT = Path(__file__).resolve().parents[2]


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "exo_cli.main", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def headline() -> dict:
    proc = run("solve", "--step-length", "0.5", "--step-duration", "0.45", "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_solve_json_has_both_cases(headline: dict) -> None:
    for case in ("alone", "exo"):
        entry = headline[case]
        assert entry["status"] == "ok"
        assert entry["W"] == pytest.approx(entry["W_ss"] + entry["W_ds"], rel=1e-12)
        assert entry["W_ss"] > 0 and entry["W_ds"] > 0
        names = {c["name"] for c in entry["checks"]}
        assert {"min vertical ground reaction", "min swing-foot clearance", "swing knee bends forward",
                "COP inside the foot", "friction coefficient needed (single support)"} <= names
        assert len(entry["double_support"]["friction_needed"]) == 3
    e = headline["economy"]
    assert e == pytest.approx((headline["alone"]["W"] - headline["exo"]["W"]) / headline["alone"]["W"])


def test_solve_text_report() -> None:
    proc = run("solve", "--step-length", "0.5", "--step-duration", "0.45", "--case", "exo")
    assert proc.returncode == 0, proc.stderr
    assert "W_ss" in proc.stdout and "W_ds" in proc.stdout and "admissibility" in proc.stdout


def test_model_file_changes_the_result(tmp_path: Path, headline: dict) -> None:
    f = tmp_path / "light.yaml"
    f.write_text("payload:\n  mass: 20.0\n")
    proc = run("solve", "--model", str(f), "--case", "exo", "--json")
    assert proc.returncode == 0, proc.stderr
    light = json.loads(proc.stdout)
    assert light["payload_mass"] == 20.0
    assert light["exo"]["W"] != pytest.approx(headline["exo"]["W"], rel=1e-3)


@pytest.mark.parametrize("args, needle", [
    (("--step-length", "2.5"), "step_length"),
    (("--step-duration", "0"), "step_duration"),
    (("--step-duration", "nan"), "step_duration"),
    (("--step-length", "-0.1"), "step_length"),
    (("--payload-mass", "-3"), "payload.mass"),
    (("--model", "/nonexistent/model.yaml"), "model file"),
    (("--step-length", "abc"), "--step-length"),
])
def test_bad_input_is_one_line_exit_2(args: tuple[str, ...], needle: str) -> None:
    proc = run("solve", *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_bad_yaml_values(tmp_path: Path) -> None:
    for text, needle in (("human:\n  shin:\n    mass: -1\n", "human.shin.mass"),
                         ("human: [1, 2\n", "not valid YAML"),
                         ("payload:\n  weight: 3\n", "payload.weight"),
                         ("- 1\n- 2\n", "mapping")):
        f = tmp_path / "m.yaml"
        f.write_text(text)
        proc = run("solve", "--model", str(f))
        assert proc.returncode == 2, (text, proc.stdout)
        assert needle in proc.stderr and "Traceback" not in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1


def test_non_convergence_exits_2_with_reason(tmp_path: Path) -> None:
    # a walker whose legs are too short for this step length: fails validation with the leg length
    f = tmp_path / "short.yaml"
    f.write_text("human:\n  shin: {length: 0.2, com: 0.1}\n  thigh: {length: 0.2, com: 0.1}\n"
                 "exo:\n  shin: {length: 0.2, com: 0.1}\n  thigh: {length: 0.2, com: 0.1}\n")
    proc = run("solve", "--model", str(f), "--step-length", "0.9")
    assert proc.returncode == 2
    assert "step_length" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("cmd", [(), ("solve",)])
def test_help(cmd: tuple[str, ...]) -> None:
    proc = run(*cmd, "--help")
    assert proc.returncode == 0
    assert "usage" in proc.stdout


def _verbs(parser: argparse.ArgumentParser) -> Any:
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))


def test_the_verb_table_is_what_the_command_modules_add() -> None:
    """``exo_cli.main.VERBS`` (what ``exo --help`` lists without importing a command) names each verb, its
    module and its help line as that module's ``add_parsers`` does, in the same order; a parser built for
    one verb gives the same help, for the verb and for ``exo``, as the whole parser."""
    whole = build_parser()
    sub = _verbs(whole)
    assert [(a.dest, a.help) for a in sub._choices_actions] == [(v.name, v.help) for v in VERBS]
    for v in VERBS:
        assert sub.choices[v.name].get_default("func").__module__ == f"{PACKAGE}.{v.module}", v.name
        one = build_parser((v.name,))
        assert _verbs(one).choices[v.name].format_help() == sub.choices[v.name].format_help()
        assert one.format_help() == whole.format_help()
    assert build_parser(()).format_help() == whole.format_help()


@pytest.mark.parametrize("argv, commands", [
    (["--help"], []), ([], []), (["bogus"], []), (["--version"], []),
    (["solve", "--help"], ["solve"]), (["sweep", "--help"], ["study"]), (["bag", "info", "--help"], ["bag"]),
])
def test_only_the_chosen_command_is_imported(argv: list[str], commands: list[str]) -> None:
    """``exo VERB ...`` imports VERB's command module and no other; ``exo`` without a verb none, nor NumPy,
    SciPy or Numba (the start-up times: bench/bench_cli.py)."""
    code = ("import json, sys\nfrom exo_cli.main import main\n"
            f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
            "print(json.dumps([sorted(m for m in sys.modules if m.startswith('exo_cli.commands.')),"
            " sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'scipy', 'numba'})]))\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    loaded, heavy = json.loads(proc.stdout.splitlines()[-1])
    assert loaded == [f"{PACKAGE}.{c}" for c in commands]
    if not commands:
        assert heavy == [], "exo without a verb needs no numerics"


def test_simulate_walks_the_biped_alone_like_its_plan() -> None:
    r = run("simulate", "--no-exo", "--steps", "2", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["success"] and len(out["steps"]) == 2
    assert out["W_mean"] == pytest.approx(out["W_planned"], rel=1e-5)


def test_simulate_exo_with_default_debounce_reports_the_fall() -> None:
    r = run("simulate", "--steps", "3")
    assert r.returncode == 1
    assert "FELL" in r.stdout and "Traceback" not in r.stderr


@pytest.mark.parametrize("args", [["--debounce", "-1"], ["--steps", "0"], ["--contact-rate", "nan"]])
def test_simulate_bad_input_is_one_line(args: list[str]) -> None:
    r = run("simulate", *args)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
