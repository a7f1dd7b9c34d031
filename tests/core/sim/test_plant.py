"""The simulated plant (exo_core.sim.plant): hybrid flow, brake locks, touchdown guard, reset map, falls.

Physics checks: with the paper's brake timing the plant retraces the planned gait step after step
(energies, durations, step length); a locked knee keeps its angle; the brake torque is the
multiplier that the free-chain equations need; locking a moving knee conserves the angular
momentum about the stance ankle and loses exactly the reported kinetic energy; a free stance knee
under the exoskeleton gait buckles and is reported as a fall. And the finding the closed loop
shows: a contact-based brake logic that never frees a loaded knee cannot release the trailing
knee during the instantaneous double support, so the human's push-off comes late and costs more.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_core.brake import machine as bk
from exo_core.common.config import validate
from exo_core.common.errors import ExoError
from exo_core.common.types import Leg
from exo_core.devices.profiles import BrakeProfile
from exo_core.gait.solver import GaitResult, GaitSolver, GaitSpec
from exo_core.model.biped import Case
from exo_core.model.params import Foot, ModelParams
from exo_core.sim.closed_loop import LoopConfig, simulate
from exo_core.sim.plant import ImpulseMode, Plant, PlantConfig, PlantEventKind

SPEC = GaitSpec(0.5, 0.45)
_PLANS: dict[Case, tuple[GaitSolver, GaitResult]] = {}


def planned(case: Case) -> tuple[GaitSolver, GaitResult]:
    if case not in _PLANS:
        solver = GaitSolver(ModelParams(), case)
        _PLANS[case] = (solver, solver.solve(SPEC))
    return _PLANS[case]


def walk_with_paper_brakes(plant: Plant, steps: int) -> list:
    """The paper's brake timing: at touchdown lock the landing knee and free the trailing one within
    the instant of the double support (after T^-: brake states at the guard hold through T^-)."""
    events = []
    while len(plant.steps) < steps and plant.fallen is None:
        for e in plant.advance(0.05):
            events.append(e)
            if e.kind is PlantEventKind.TOUCHDOWN:
                plant.command_brake(e.leg, True)
                plant.command_brake(e.leg.other, False)
                events.extend(plant.advance(0.0))
    return events


@pytest.mark.parametrize("case", [Case.ALONE, Case.EXO], ids=lambda c: c.value)
def test_plant_retraces_the_planned_gait(case: Case) -> None:
    solver, plan = planned(case)
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0))
    walk_with_paper_brakes(plant, 6)
    assert plant.fallen is None
    assert len(plant.steps) == 6
    for rec in plant.steps:
        assert rec.t_end - rec.t_start == pytest.approx(SPEC.step_duration, abs=2e-6)
        assert rec.step_length == pytest.approx(SPEC.step_length, abs=1e-6)
        assert rec.W_ss == pytest.approx(plan.W_ss, rel=1e-6)
        assert rec.W_ds == pytest.approx(plan.W_ds, rel=1e-5)
        assert rec.brake_loss == 0.0
        assert rec.drift < 1e-6
    assert [r.stance for r in plant.steps] == [Leg.LEFT, Leg.RIGHT] * 3


def test_plant_retraces_a_gait_with_another_cop_law() -> None:
    """The plant's compiled COP law is the solver's for any Foot.psi_mid (the quartic reading of eq. 16)."""
    solver = GaitSolver(ModelParams(foot=Foot(psi_mid=0.55)), Case.EXO)
    plan = solver.solve(SPEC)
    assert plan.success
    assert plan.W_ss != pytest.approx(planned(Case.EXO)[1].W_ss, rel=1e-3)  # the law changes the gait
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0))
    walk_with_paper_brakes(plant, 2)
    assert plant.fallen is None
    for rec in plant.steps:
        assert rec.W_ss == pytest.approx(plan.W_ss, rel=1e-6)
        assert rec.drift < 1e-6


def test_locked_knee_keeps_its_angle_and_brake_torque_is_the_multiplier() -> None:
    solver, plan = planned(Case.EXO)
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0))
    assert plant.locked(Leg.LEFT) and not plant.locked(Leg.RIGHT)
    traj = plan.trajectory
    assert traj is not None
    for _ in range(40):
        plant.advance(0.01)
        smp = plant.sample()
        assert abs(smp.theta["left_knee"]) < 1e-12  # locked straight
        k = int(np.argmin(np.abs(traj.t - smp.time)))
        if abs(traj.t[k] - smp.time) < 1e-9:  # a sample time of the planned trajectory
            assert smp.effort["left_knee"] == pytest.approx(traj.gamma1[k], rel=1e-6, abs=1e-6)
            assert smp.effort["left_ankle"] == pytest.approx(traj.gamma5[k], rel=1e-6, abs=1e-6)
            assert smp.ground[Leg.LEFT][1] == pytest.approx(traj.r[k, 1], rel=1e-9)
        assert smp.ground[Leg.RIGHT] == (0.0, 0.0)


def test_locking_a_moving_knee_is_an_inelastic_brake_impulse() -> None:
    solver, plan = planned(Case.EXO)
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0))
    plant.advance(0.2)  # mid swing: the right (swing) knee flexes
    s = plant._s
    biped = plant.biped
    x0, v0 = biped.full_state(s.q, s.w)
    ankle = biped.ankle(x0, 1)
    H0 = biped.angular_momentum(x0, v0, ankle)
    M = plant.dyn.chain.mass_matrix(s.q)
    E0 = 0.5 * float(s.w @ M @ s.w)
    assert abs(s.w[2] - s.w[3]) > 0.1
    plant.command_brake(Leg.RIGHT, True)
    events = plant.advance(1e-9)
    loss_events = [e for e in events if e.kind is PlantEventKind.BRAKE_IMPULSE]
    assert loss_events
    # the impulse itself (before the flow step of 1e-9 s moves anything measurably)
    x1, v1 = biped.full_state(s.q, s.w)
    assert abs(s.w[2] - s.w[3]) < 1e-12
    assert biped.angular_momentum(x1, v1, ankle) == pytest.approx(H0, rel=1e-7)
    E1 = 0.5 * float(s.w @ plant.dyn.chain.mass_matrix(s.q) @ s.w)
    assert E0 - E1 == pytest.approx(s.brake_loss, rel=1e-6)
    assert s.brake_loss > 0.1


def test_free_stance_knee_under_the_exo_gait_buckles_and_is_a_fall() -> None:
    solver, plan = planned(Case.EXO)
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0))
    plant.advance(0.05)
    plant.command_brake(Leg.LEFT, False)  # the stance brake lets go under load
    events = plant.advance(1.0)
    falls = [e for e in events if e.kind is PlantEventKind.FALL]
    assert len(falls) == 1 and plant.fallen is not None
    assert "buckled" in falls[0].message
    t_fall = plant.time
    assert plant.advance(1.0) == [] and plant.time == t_fall  # a fallen walker stays down


def test_biped_alone_ignores_brake_commands() -> None:
    solver, plan = planned(Case.ALONE)
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0))
    plant.command_brake(Leg.RIGHT, True)
    plant.advance(0.1)
    assert not plant.locked(Leg.LEFT) and not plant.locked(Leg.RIGHT)


def test_brake_delay_leaves_the_landing_knee_free_at_the_impact() -> None:
    solver, plan = planned(Case.EXO)
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0, brakes=BrakeProfile(engage_delay=0.02)))
    events = walk_with_paper_brakes(plant, 1)
    impact = next(e for e in events if e.kind is PlantEventKind.IMPACT)
    assert "right knee free at the impact" in impact.message
    rec = plant.steps[0]
    assert rec.ds is not None and rec.ds.impulse_knee2_impact == 0.0  # no brake impulse at the impact
    assert rec.W_ds > plan.W_ds  # the human arrests the landing knee itself
    locked = [e for e in plant.advance(0.05) if e.kind is PlantEventKind.KNEE_LOCKED]
    assert locked and locked[0].time == pytest.approx(rec.t_end + 0.02, abs=1e-9)


@pytest.mark.parametrize("case", [Case.ALONE, Case.EXO], ids=lambda c: c.value)
def test_re_planning_human_keeps_the_orbit_where_velocity_reset_alone_drifts(case: Case) -> None:
    """Finding: the ballistic orbit is unstable; resetting only the velocities at each impact (the
    issue's 'adaptive' human, here RESOLVE) lets configuration errors grow (x ~3000 per step alone,
    x ~8 exo); re-planning the next step from the actual configuration (ADAPTIVE) keeps them at
    the solver's tolerance."""
    solver, plan = planned(case)
    drifts = {}
    for mode in (ImpulseMode.RESOLVE, ImpulseMode.ADAPTIVE):
        plant = Plant(solver, plan, PlantConfig(stand_time=0.0, impulses=mode))
        walk_with_paper_brakes(plant, 5)
        drifts[mode] = [r.drift for r in plant.steps]
    assert max(drifts[ImpulseMode.ADAPTIVE]) < 1e-8
    growth = drifts[ImpulseMode.RESOLVE][-1] / max(drifts[ImpulseMode.RESOLVE][1], 1e-300)
    assert growth > 10.0


def test_open_loop_impulses_reproduce_the_plan_from_the_planned_state() -> None:
    solver, plan = planned(Case.EXO)
    plant = Plant(solver, plan, PlantConfig(stand_time=0.0, impulses=ImpulseMode.OPEN_LOOP))
    walk_with_paper_brakes(plant, 2)
    first = plant.steps[0]
    assert first.W_ds == pytest.approx(plan.W_ds, rel=1e-6)
    assert plant.steps[1].drift < 1e-6


def test_closed_loop_biped_alone_retraces_the_plan() -> None:
    solver, plan = planned(Case.ALONE)
    r = simulate(solver, plan, config=LoopConfig(steps=4))
    assert r.success and len(r.steps) == 4
    assert r.mean("W") == pytest.approx(plan.W, rel=1e-5)


def test_closed_loop_release_delay_costs_the_human() -> None:
    """Finding: the contact brake logic frees the trailing knee only once its foot is seen unloaded
    for the debounce, after the impact; the human waits with both knees braked and pushes off late.
    With the default 20 ms debounce the walker falls within two steps; with 2 ms (noise-free
    simulated contacts at 1 kHz) it walks, but spends more than the paper's ideal timing."""
    solver, plan = planned(Case.EXO)
    slow = simulate(solver, plan, brake_config=bk.BrakeConfig(), config=LoopConfig(steps=4))
    assert not slow.success and len(slow.steps) <= 3
    fast = simulate(solver, plan, brake_config=bk.BrakeConfig(debounce=0.002), config=LoopConfig(steps=4))
    assert fast.success and len(fast.steps) == 4
    pushes = [e for e in fast.plant_events if e.kind is PlantEventKind.PUSH_OFF]
    assert len(pushes) >= 4  # the start and every step
    assert fast.mean("W") > plan.W * 1.05
    assert fast.mean("W_ss") == pytest.approx(plan.W_ss, rel=0.05)
    assert sum(fast.brake_counts.values()) == 1  # only the start-up RESTART fault


def test_bad_input() -> None:
    assert validate(PlantConfig(brakes=BrakeProfile(engage_delay=-1.0)))
    assert validate(PlantConfig(scuff_depth=math.nan))
    solver, plan = planned(Case.EXO)
    plant = Plant(solver, plan)
    with pytest.raises(ExoError, match="duration"):
        plant.advance(math.nan)
    with pytest.raises(ExoError, match="pending touchdown"):
        plant.impact()


def test_the_plant_refuses_pointed_feet() -> None:
    from dataclasses import replace as _replace

    from exo_core.common.errors import ParameterError
    from exo_core.model.params import FeetModel
    pointed = GaitSolver(_replace(ModelParams(), feet=FeetModel.POINTED), Case.EXO)
    flat = GaitSolver(ModelParams(), Case.EXO)
    plan = flat.solve(GaitSpec(0.5, 0.45))
    with pytest.raises(ParameterError, match="flat feet only"):
        Plant(pointed, plan)
