"""The clearance study (exo_core.studies.clearance, ``exo clearance``): the touchdown velocity is the swing
ankle's, a rising ankle forces the dip, each variant is the model it says, reruns resume, bad input is one
line."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exo_core.common.errors import ExoError
from exo_core.gait.solver import GaitSolver, GaitSpec, compare, touchdown
from exo_core.model.biped import Case
from exo_core.model.params import ModelParams
from exo_core.studies import clearance as cl

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize(("case", "knee"), [(Case.ALONE, 0.0), (Case.EXO, 0.0), (Case.ALONE, 15.0)],
                         ids=["alone", "exo", "alone-bent-15"])
def test_touchdown_velocity_is_the_swing_ankles(case: Case, knee: float) -> None:
    """v(T) from the angles and rates at T equals the derivative of the sampled swing-ankle height at T,
    and its two terms add up to it (straight legs and bent)."""
    m, spec = ModelParams(), GaitSpec(0.5, 0.5)
    solver = GaitSolver(m, case) if not knee else cl.BentKneeSolver(m, math.radians(knee))
    res = solver.solve(spec)
    td = touchdown(res, m)
    assert td is not None
    dense = solver.trajectory(spec, res.bvp.w0, samples=100001)
    t, c = dense.t, dense.clearance
    h = t[-1] - t[-2]
    slope = (3 * c[-1] - 4 * c[-2] + c[-3]) / (2 * h)  # second-order one-sided difference at T
    assert td.v_T == pytest.approx(slope, rel=2e-3)
    assert td.v_T == pytest.approx(td.v_shins + td.v_thighs, abs=1e-12)
    assert abs(c[-1]) < 1e-9  # the ankle is at its ground height at T (the boundary configuration)
    k = int(c[1:-1].argmin()) + 1
    if knee:  # the foot clears the ground: its lowest inner sample is the one next to touchdown
        assert td.dip > 0.0 and c[k] > 0.0 and td.below == 0.0
    else:
        assert td.dip == pytest.approx(c[k], abs=1e-6)  # the 201 samples, interpolated, find the same dip
        assert td.t_dip == pytest.approx(t[k], abs=5e-4)  # a fifth of the 2.5 ms sample spacing
    assert td.knee_rate == pytest.approx(dense.qdot[-1, 2] - dense.qdot[-1, 3])
    if not knee:  # both legs straight at T: the closed form of the module docstring
        a, w = math.asin(0.5 / (2 * m.leg_length)), dense.qdot[-1]
        ls, lt = m.human.shin.length, m.human.thigh.length
        assert td.v_T == pytest.approx(math.sin(a) * (ls * (w[0] + w[3]) + lt * (w[1] + w[2])), rel=1e-9)


def test_bent_knee_boundaries_are_what_they_say_and_lift_the_foot() -> None:
    """Both ankles on the ground L apart at t = 0 and T with both knees at the flexion asked; 0 is the
    paper's solver exactly; at 15 deg the foot comes down onto the ground (v(T) < 0) and clears it."""
    m, spec = ModelParams(), GaitSpec(0.5, 0.5)
    k = math.radians(15.0)
    bent = cl.BentKneeSolver(m, k)
    q0, p0, pT = bent.boundary(spec)
    biped = bent.biped
    for q in (q0, np.asarray(pT)):
        assert q[1] - q[0] == pytest.approx(k) and q[2] - q[3] == pytest.approx(k)  # theta1, theta4
        hip = biped.hip_from_stance(q)
        ankle2 = hip - m.human.thigh.length * np.array([-math.sin(q[2]), math.cos(q[2])]) \
            - m.human.shin.length * np.array([-math.sin(q[3]), math.cos(q[3])])
        assert ankle2[1] == pytest.approx(m.foot.ankle_height, abs=1e-12)  # on the ground
        assert abs(ankle2[0]) == pytest.approx(0.5, abs=1e-12)  # L from the stance ankle
    straight = cl.BentKneeSolver(m, 0.0).boundary(spec)
    for got, want in zip(straight, GaitSolver(m, Case.ALONE).boundary(spec), strict=True):
        np.testing.assert_array_equal(got, want)
    res = bent.solve(spec)
    td = touchdown(res, m)
    assert res.success and td is not None and td.v_T < 0.0 and td.dip > 0.0 and td.below == 0.0
    check = next(c for c in res.checks if c.name == "min swing-foot clearance")
    assert check.passed


def test_a_rising_ankle_forces_a_dip_and_each_variant_is_what_it_says(tmp_path: Path) -> None:
    m = ModelParams()
    picks = [cl.variant("ours"), cl.variant("psi_mid=0.4"), cl.variant("trunk_angle=-6"),
             cl.variant("knee_flexion=15")]
    model, spec = cl.apply(m, picks[1], 0.5)
    assert model.foot.psi_mid == 0.4 and spec == GaitSpec(0.5, 0.5)
    model, spec = cl.apply(m, picks[2], 0.45)
    assert model == m and spec == GaitSpec(0.5, 0.45, trunk_angle=-6.0)
    rows = cl.run_clearance(m, variants=picks, durations=(0.5,), workers=1, store_dir=tmp_path)
    assert [r["variant"] for r in rows] == ["ours", "psi_mid=0.4", "trunk_angle=-6", "knee_flexion=15"]
    direct = compare(m, GaitSpec(0.5, 0.5))
    assert rows[0]["economy"] == direct.economy and rows[0]["exo_W"] == direct.exo.W
    *paper, knee = rows
    assert knee["alone_ok"] and cl.holds(knee, "alone") and knee["alone_v_T"] < 0.0
    assert not knee["exo_ok"] and knee["exo_message"] == cl.NO_EXO and math.isnan(knee["economy"])
    for r in paper:
        for w in ("alone", "exo"):
            assert r[f"{w}_ok"]
            assert r[f"{w}_v_T"] > 0.0 and r[f"{w}_dip"] < 0.0  # rising onto the ground: below just before
            assert 0.9 * r["T"] < r[f"{w}_t_dip"] < r["T"] and 0.0 < r[f"{w}_below"] < 0.1 * r["T"]
            assert not cl.holds(r, w)
    assert cl.holding(rows) == []
    seen: list[tuple[int, int]] = []
    again = cl.run_clearance(m, variants=picks, durations=(0.5,), workers=1, store_dir=tmp_path,
                             progress=lambda done, total: seen.append((done, total)))
    assert seen == [(len(rows), len(rows))]  # one report, of the rows read back: nothing solved again
    assert [r["exo_W"] for r in again] == [r["exo_W"] for r in rows]
    csv_path, json_path = cl.write_clearance(rows, tmp_path)
    assert len(csv_path.read_text().splitlines()) == 5 and '"kind": "sensitivity"' in json_path.read_text()
    assert all(math.isfinite(r["alone_v_T"]) for r in rows) and np.isfinite(rows[0]["economy"])
    assert cl.holding(rows) == []  # the bent knee lifts the biped's foot, but there is no exoskeleton row


def test_bad_variant_is_one_sentence() -> None:
    with pytest.raises(ExoError, match=r"unknown clearance variant 'psi=1' \(variants: ours, psi_mid"):
        cl.variant("psi=1")
    p = subprocess.run([sys.executable, "-m", "exo_cli.main", "clearance", "--variant", "lean"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "'lean'" in p.stderr
