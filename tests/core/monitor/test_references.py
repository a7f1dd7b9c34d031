"""exo_core.monitor.references and exo_core.gait.planning: message values of solved gaits and plant
records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_core.common.errors import ExoError
from exo_core.common.types import Leg
from exo_core.gait.planning import GaitPlanner, GaitRequest, plan_summary
from exo_core.gait.solver import GaitSpec
from exo_core.model.biped import Case
from exo_core.monitor.references import (
    DS_POINTS,
    ds_points,
    planned_ds,
    reference_difference,
    reference_samples,
    spec_from_reference,
    stick_segments,
)
from exo_core.sim.plant import Plant, PlantConfig

PLANNER = GaitPlanner()
NAMES = {f"{leg}_{j}" for leg in ("left", "right") for j in ("hip", "knee", "ankle")}


@pytest.fixture(scope="module")
def exo():
    return PLANNER.solve(GaitRequest())


def test_reference_is_the_plants_motion_on_the_left_foot(exo) -> None:
    solver, plan = exo
    ref = reference_samples(plan)
    assert set(ref.positions) == set(ref.velocities) == NAMES
    assert ref.t[0] == 0.0 and ref.t[-1] == pytest.approx(0.45) and len(ref.t) == len(plan.trajectory.t)
    assert np.all(ref.positions["left_knee"] == 0.0)  # the exoskeleton's locked stance knee
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0))
    smp = plant.sample()
    for name in NAMES:
        assert smp.theta[name] == pytest.approx(ref.positions[name][0], abs=1e-12)
        assert smp.theta_dot[name] == pytest.approx(ref.velocities[name][0], abs=1e-9)
    right = reference_samples(plan, Leg.RIGHT)
    assert np.array_equal(right.positions["right_ankle"], ref.positions["left_ankle"])


def test_spec_round_trips_through_the_reference(exo) -> None:
    solver, plan = exo
    assert spec_from_reference(reference_samples(plan), solver.model.leg_length) == GaitSpec(0.5, 0.45, -3.0)
    _, other = PLANNER.solve(GaitRequest(step_length=0.55, step_duration=0.5, trunk_lean=math.radians(-5.0)))
    back = spec_from_reference(reference_samples(other, Leg.RIGHT), 1.0, Leg.RIGHT)
    assert back == GaitSpec(0.55, 0.5, -5.0)


def test_reference_difference(exo) -> None:
    _, plan = exo
    ref = reference_samples(plan)
    assert reference_difference(ref, ref) == (0.0, 0.0)
    _, longer = PLANNER.solve(GaitRequest(step_duration=0.5))
    assert reference_difference(ref, reference_samples(longer)) == (math.inf, math.inf)
    _, wider = PLANNER.solve(GaitRequest(step_length=0.52))
    dp, dv = reference_difference(ref, reference_samples(wider))
    assert 0.01 < dp < 0.1 and dv > 0.0


@pytest.mark.parametrize("exo_on", [True, False])
def test_planned_double_support(exo_on: bool) -> None:
    _, plan = PLANNER.solve(GaitRequest(exo=exo_on))
    ds = planned_ds(plan)
    assert ds.W_minus + ds.W_plus == pytest.approx(plan.W_ds, rel=1e-12)
    pts = ds_points(ds, Leg.LEFT)
    assert [p.name for p in pts] == list(DS_POINTS)
    assert all(p.time_from_start == 0.0 for p in pts)
    assert pts[2].rates == pts[3].rates  # no wait in the plan
    quiet = [p for p in pts if p.name not in ("after_T_minus", "after_T_plus")]
    assert all(v == 0.0 for p in quiet for v in p.impulses.values())
    # leg 1 = left (trailing): its knee impulse at T^- is the brake's with the exoskeleton, the landing
    # (right) knee's at T^+ too
    assert (pts[1].impulses["left_knee"] == 0.0) is exo_on
    assert (pts[4].impulses["right_knee"] == 0.0) is exo_on


def test_stick_segments(exo) -> None:
    solver, plan = exo
    smp = Plant(solver, plan, PlantConfig(stand_time=0.0)).sample()
    segs = stick_segments(smp)
    assert [s[0] for s in segs] == ["left", "left", "right", "right", "trunk"]
    lengths = [math.dist(a, b) for _, a, b in segs]
    assert lengths == pytest.approx([0.55, 0.45, 0.55, 0.45, 0.75])


def test_planner_sentences_and_summary(exo) -> None:
    assert plan_summary(exo[1]).startswith("exo plan at L = 0.5 m, T = 0.45 s: W_ss 22.77 J, W_ds 319.77 J")
    with pytest.raises(ExoError, match=r"^step_length must be in \(0, 2\) m: with straight legs"):
        PLANNER.solve(GaitRequest(step_length=2.0))
    with pytest.raises(ExoError, match=r"^step_duration must be in \(0, 5\] s, got -1\.0\.$"):
        PLANNER.solve(GaitRequest(step_duration=-1.0))
    with pytest.raises(ExoError, match=r"^model file /nonexistent.yaml cannot be read"):
        PLANNER.solve(GaitRequest(model="/nonexistent.yaml"))
    assert PLANNER.solver(GaitRequest()).case is Case.EXO
    assert PLANNER.solver(GaitRequest(exo=False)).case is Case.ALONE
