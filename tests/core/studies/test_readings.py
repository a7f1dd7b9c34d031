"""The readings study (exo_core.studies.readings, ``exo readings``): each reading is the model it says,
the rows are the solver's own results, the summaries pick what they say, bad input is one line."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from exo_core.common.errors import ExoError
from exo_core.gait.solver import GaitSpec, compare
from exo_core.model.biped import Case, body_links
from exo_core.model.params import ModelParams, PayloadPlacement
from exo_core.studies import readings as rd

ROOT = Path(__file__).resolve().parents[3]


def test_each_reading_is_the_model_it_says() -> None:
    m = ModelParams()
    assert rd.apply(m, rd.default_reading(), 0.5) == (m, GaitSpec(0.5, 0.5))
    cm, _ = rd.apply(m, {"thigh_inertia": "centroidal", "trunk_inertia": "centroidal"}, 0.5)
    links = body_links(cm, Case.ALONE)
    assert math.isclose(links["thigh"].inertia, m.human.thigh.inertia)  # Table 1's value, about the CoM
    assert math.isclose(links["trunk"].inertia, m.human.trunk.inertia)
    ours = body_links(m, Case.ALONE)
    thigh = m.human.thigh
    assert math.isclose(ours["thigh"].inertia, thigh.inertia - thigh.mass * thigh.com ** 2)  # about the hip
    hip, _ = rd.apply(m, {"payload": "hip"}, 0.5)
    assert hip.payload.placement is PayloadPlacement.HIP
    high, _ = rd.apply(m, {"payload": "trunk_0.2"}, 0.5)
    assert high.payload.offset == 0.2 and high.payload.placement is PayloadPlacement.TRUNK_AXIS
    _, back = rd.apply(m, {"lean": "backward"}, 0.45)
    assert back.trunk_angle == -GaitSpec(0.5, 0.45).trunk_angle and back.step_duration == 0.45
    feet, _ = rd.apply(m, {"foot": "swapped"}, 0.5)
    assert (feet.foot.heel, feet.foot.cop_end) == (m.foot.cop_end, m.foot.heel)
    assert len(rd.readings()) == math.prod(len(c.levels) for c in rd.CHOICES) == 48
    assert rd.readings()[0] == rd.default_reading()


def test_bad_choices_and_levels_are_one_sentence() -> None:
    with pytest.raises(ExoError, match="unknown choice 'colour'"):
        rd.parse_reading("colour=red")
    with pytest.raises(ExoError, match=r"payload has no level 'back' \(levels: trunk_0.1, hip, trunk_0.2\)"):
        rd.parse_reading("payload=back")
    with pytest.raises(ExoError, match="is not CHOICE=LEVEL"):
        rd.parse_reading("payload")
    p = subprocess.run([sys.executable, "-m", "exo_cli.main", "readings", "--reading", "foot=left"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "no level 'left'" in p.stderr


def test_rows_are_the_solvers_results_and_the_summaries_pick_them(tmp_path: Path) -> None:
    m = ModelParams()
    points = [rd.default_reading(), {**rd.default_reading(), "payload": "hip"}]
    rows = rd.run_readings(m, points=points, durations=(0.5,), workers=1)
    direct = compare(m, GaitSpec(0.5, 0.5))
    assert rows[0]["economy"] == direct.economy and rows[0]["alone_W"] == direct.alone.W
    hip = compare(replace(m, payload=replace(m.payload, placement=PayloadPlacement.HIP)), GaitSpec(0.5, 0.5))
    assert rows[1]["economy"] == hip.economy and rows[1]["exo_W_ss"] == hip.exo.W_ss
    assert rows[0]["W_ss_exo_above_alone"] == (direct.exo.W_ss > direct.alone.W_ss)
    (effect,) = rd.effects(rows, 0.5)
    assert (effect["choice"], effect["level"]) == ("payload", "hip")
    assert effect["d_economy"] == rows[1]["economy"] - rows[0]["economy"]
    for key in rd.ENERGIES:  # each walker's W, W_ss and W_ds, against ours
        assert effect[key] == rows[1][key] and effect[f"d_{key}"] == rows[1][key] - rows[0][key]
    from exo_core.studies.figures import fig_readings_tornado

    png = fig_readings_tornado([effect], rows[0], tmp_path / "tornado.png", "test", rd.PAPER_ECONOMY)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    target = rows[1]["economy"]
    assert rd.near(rows, 0.5, target=target, within=1e-9) == [rows[1]]
    assert rd.closest(rows, 0.5, target=rows[0]["economy"]) is rows[0]
    assert rd.label(rows[1]) == "payload=hip" and rd.label(rows[0]) == "ours"
    csv_path, json_path = rd.write_readings(rows, tmp_path)
    assert len(csv_path.read_text().splitlines()) == 3 and '"paper_economy": 0.28' in json_path.read_text()


def test_a_rerun_into_the_same_directory_resumes(tmp_path: Path) -> None:
    m = ModelParams()
    points = [{**rd.default_reading(), "foot": "swapped"}]
    first = rd.run_readings(m, points=points, durations=(0.5,), workers=1, store_dir=tmp_path)
    seen: list[tuple[int, int]] = []
    again = rd.run_readings(m, points=points, durations=(0.5,), workers=1, store_dir=tmp_path,
                            progress=lambda done, total: seen.append((done, total)))
    assert again == first and seen == [(1, 1)]  # one report, of the rows read back: nothing solved again
    assert len((tmp_path / rd.STORE_NAME).read_text().splitlines()) == 2  # the header, one solve
    with pytest.raises(ExoError, match="readings"):
        rd.run_readings(m, points=[rd.default_reading()], durations=(0.5,), workers=1, store_dir=tmp_path)


def test_the_sweeps_and_headline_points_of_a_backward_lean_reading_are_solved_at_its_lean() -> None:
    """claims_under solves the paper's sweeps at the reading's boundary trunk angle (+3 deg for the
    backward lean): a sweep point and the headline points are the solver's own at that angle."""
    from exo_core.studies.study import headline_comparisons, run_sweep

    reading = {"lean": "backward", "payload": "trunk_0.2", "foot": "swapped"}  # a reading near 28 %
    m, spec = rd.apply(ModelParams(), reading, 0.5)
    assert spec.trunk_angle == 3.0
    (point,) = run_sweep(m, sweeps={"T": [(0.5, 0.5)]}, cases=("exo",), workers=1, trunk_angle=3.0)
    direct = compare(m, spec)
    assert point.W == direct.exo.W and math.isfinite(point.W)
    h045, h050 = headline_comparisons(m, trunk_angle=3.0)
    assert h050.economy == direct.economy and h045.exo.spec.trunk_angle == 3.0
    assert math.isnan(compare(ModelParams(), GaitSpec(0.5, 0.5, trunk_angle=3.0)).economy)  # ours: no gait
