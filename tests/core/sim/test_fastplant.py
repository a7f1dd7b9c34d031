"""The plant's compiled constrained flow (exo_core.sim.fastplant) against its NumPy definition
(exo_core.sim.plant).

Agreement: accelerations, brake torques (the multipliers of the locked knees), ground reaction and
ankle torque at random states for every set of locked knees; one RK4 step; the touchdown witness; a
whole step of walking to the touchdown (state to 1e-9); walks with a brake delay, with a fall, and
the closed loop with the brake state machine (per-step energies to 1e-8). Physics of the compiled
flow on its own: the brake torques and the ankle torque along the planned gait are those of the
gait solver's reduced (locked-knee) formulation; a passive chain (no ankle torque) with locked knees
conserves its energy (from :class:`exo_core.model.biped.PlanarChain`) and keeps the locked knees still.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from exo_core.brake import machine as bk
from exo_core.common.types import Leg
from exo_core.devices.profiles import BrakeProfile
from exo_core.gait.solver import GaitResult, GaitSolver, GaitSpec
from exo_core.model.biped import Case
from exo_core.model.params import ModelParams
from exo_core.sim import fastplant as fp
from exo_core.sim.closed_loop import LoopConfig, simulate
from exo_core.sim.plant import KNEE_ROW, Plant, PlantConfig, PlantEventKind

SPEC = GaitSpec(0.5, 0.45)
CASES = [Case.EXO, Case.ALONE]
ROWS = {"none": [], "stance": ["stance"], "swing": ["swing"], "both": ["stance", "swing"]}


@functools.cache
def planned(case: Case) -> tuple[GaitSolver, GaitResult]:
    solver = GaitSolver(ModelParams(), case)
    return solver, solver.solve(SPEC)


def plant(case: Case, compiled: bool = True, brake_delay: float = 0.0, **config: float) -> Plant:
    solver, plan = planned(case)
    return Plant(solver, plan, PlantConfig(stand_time=0.0, brakes=BrakeProfile(engage_delay=brake_delay),
                                           **config), compiled=compiled)  # type: ignore[arg-type]


def rows(names: list[str]) -> np.ndarray:
    return np.ascontiguousarray(np.array([KNEE_ROW[n] for n in names], float).reshape(-1, 5))


def random_states(case: Case, k: int, seed: int = 1) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(t, q, w): samples of the planned step, perturbed, and t beyond [0, T] too (the COP law clips)."""
    _, plan = planned(case)
    traj = plan.trajectory
    assert traj is not None
    rng = np.random.default_rng(seed)
    out = []
    for i in rng.integers(0, len(traj.t), k):
        q = np.asarray(traj.q[i], float) + rng.normal(scale=0.05, size=5)
        w = np.asarray(traj.qdot[i], float) + rng.normal(scale=1.0, size=5)
        out.append((float(rng.uniform(-0.1, 1.1) * SPEC.step_duration), q, w))
    return out


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
@pytest.mark.parametrize("locked", list(ROWS), ids=str)
def test_accelerations_brake_torques_ground_and_ankle_torque_agree(case: Case, locked: str) -> None:
    p = plant(case)
    C = rows(ROWS[locked])
    for t, q, w in random_states(case, 25):
        a, lam, r, g5 = p.flow_accel(t, q, w, C)
        a_c, lam_c, r_c, g5_c = fp.accel(t, q, w, C, p._mu, p._con, p._prm)
        np.testing.assert_allclose(a_c, a, rtol=1e-11, atol=1e-10)
        np.testing.assert_allclose(lam_c, lam, rtol=1e-11, atol=1e-9)
        np.testing.assert_allclose(r_c, r, rtol=1e-11, atol=1e-9)
        assert g5_c == pytest.approx(g5, rel=1e-11, abs=1e-9)
        if len(C):
            assert np.abs(C @ a_c).max() < 1e-10  # the locked knees do not accelerate


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_one_rk4_step_and_the_witness_agree(case: Case) -> None:
    p = plant(case)
    for names in ROWS.values():
        C = rows(names)
        for t, q, w in random_states(case, 10, seed=2):
            qn, wn, dW = p._rk4(q, w, t, p.h, C)
            qc, wc, dWc = fp.rk4_step(q, w, t, p.h, C, p._mu, p._con, p._prm)
            np.testing.assert_allclose(qc, qn, rtol=0, atol=1e-14)
            np.testing.assert_allclose(wc, wn, rtol=0, atol=1e-11)
            assert dWc == pytest.approx(dW, rel=1e-11, abs=1e-13)
            g, d = p.touchdown_witness(q)
            gc, dc = fp.witness(q, p._prm)
            assert gc == pytest.approx(g, abs=1e-15) and dc == pytest.approx(d, abs=1e-15)


def to_touchdown(p: Plant) -> list:
    events = []
    while not p.touchdown_pending and p.fallen is None:
        events += p.advance(0.001)
    return events


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_a_whole_step_agrees_to_the_touchdown(case: Case) -> None:
    """One single support of the plan, advanced 1 ms at a time, to the located touchdown."""
    c, n = plant(case), plant(case, compiled=False)
    ec, en = to_touchdown(c), to_touchdown(n)
    assert c.fallen is None and n.fallen is None
    assert [e.kind for e in ec] == [e.kind for e in en] == [PlantEventKind.TOUCHDOWN]
    assert c.time == pytest.approx(n.time, abs=1e-9)
    assert c.time == pytest.approx(SPEC.step_duration, abs=2e-6)  # the plan's T
    np.testing.assert_allclose(c._s.q, n._s.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c._s.w, n._s.w, rtol=0, atol=1e-9)
    assert c._s.W_ss == pytest.approx(n._s.W_ss, rel=1e-9)
    sc, sn = c.sample(), n.sample()
    assert sc.effort == pytest.approx(sn.effort, rel=1e-8, abs=1e-8)
    loads = c.foot_loads()
    assert {leg: sc.ground[leg][1] for leg in Leg} == loads
    assert c.ground() == sc.ground and n.ground() == sn.ground  # at a pending touchdown


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_ground_is_the_samples_ground_standing_and_in_single_support(compiled: bool) -> None:
    solver, plan = planned(Case.EXO)
    p = Plant(solver, plan, PlantConfig(stand_time=0.1), compiled=compiled)
    assert p.ground() == p.sample().ground  # standing: half the weight on each foot
    while p.time < 0.2 + p.config.stand_time:
        p.advance(0.001)
        assert p.ground() == p.sample().ground


def paper_walk(p: Plant, steps: int) -> list:
    events = []
    while len(p.steps) < steps and p.fallen is None:
        for e in p.advance(0.001):
            events.append(e)
            if e.kind is PlantEventKind.TOUCHDOWN:
                p.command_brake(e.leg, True)
                p.command_brake(e.leg.other, False)
    return events


def test_a_walk_with_a_brake_delay_agrees() -> None:
    """The delayed lock splits a sub-step at its engagement time, then stops the moving knee (brake
    impulse, applied between compiled calls)."""
    c, n = plant(Case.EXO, brake_delay=0.0123), plant(Case.EXO, compiled=False, brake_delay=0.0123)
    ec, en = paper_walk(c, 2), paper_walk(n, 2)
    assert [(e.kind, e.leg) for e in ec] == [(e.kind, e.leg) for e in en]
    assert any(e.kind is PlantEventKind.BRAKE_IMPULSE for e in ec)
    for a, b in zip([e.time for e in ec], [e.time for e in en], strict=True):
        assert a == pytest.approx(b, abs=1e-9)
    for a, b in zip(c.steps, n.steps, strict=True):
        assert a.t_end == pytest.approx(b.t_end, abs=1e-9)
        assert a.brake_loss == pytest.approx(b.brake_loss, rel=1e-7)
        assert a.W_ss == pytest.approx(b.W_ss, rel=1e-8) and a.W_ds == pytest.approx(b.W_ds, rel=1e-8)


def test_a_fall_agrees() -> None:
    c, n = plant(Case.EXO), plant(Case.EXO, compiled=False)
    for p in (c, n):
        p.advance(0.05)
        p.command_brake(Leg.LEFT, False)  # the stance brake lets go under load
        p.advance(1.0)
    assert c.fallen is not None and c.fallen == n.fallen
    assert c.time == pytest.approx(n.time, abs=1e-12)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_the_closed_loop_agrees(case: Case) -> None:
    """The brake state machine in the loop at 1 kHz: same events, per-step energies to 1e-8.

    (The double support's W_ds is very sensitive to the pre-impact rates, up to ~4e4 J per rad/s at the
    paper's point, so this needs the two flows to agree to ~1e-12; the former 2e-6 gap for the biped
    alone was the old minimiser stopping at a kink, see tests/core/dynamics/test_ds_warm.py.)
    """
    solver, plan = planned(case)
    brakes = bk.BrakeConfig(debounce=0.002)
    rc = simulate(solver, plan, PlantConfig(), brakes, LoopConfig(steps=2))
    rn = simulate(solver, plan, PlantConfig(), brakes, LoopConfig(steps=2), compiled=False)
    assert rc.success and rn.success and len(rc.steps) == len(rn.steps) == 2
    assert [(e.kind, e.leg) for e in rc.plant_events] == [(e.kind, e.leg) for e in rn.plant_events]
    assert [e.kind for e in rc.brake_events] == [e.kind for e in rn.brake_events]
    for a, b in zip(rc.steps, rn.steps, strict=True):
        assert a.t_end == pytest.approx(b.t_end, abs=1e-9)
        assert a.W_ss == pytest.approx(b.W_ss, rel=1e-8)
        assert a.applied is not None and b.applied is not None
        np.testing.assert_allclose(a.applied.rates[0], b.applied.rates[0], rtol=0, atol=1e-9)
        assert a.W_ds == pytest.approx(b.W_ds, rel=1e-8)


def test_brake_and_ankle_torques_along_the_plan_are_the_gait_solvers() -> None:
    """The multiplier of the locked stance knee is the brake torque that the gait solver recovers from
    the reduced (4-angle) dynamics; Gamma5 and the ground reaction are its too."""
    p = plant(Case.EXO)
    _, plan = planned(Case.EXO)
    traj = plan.trajectory
    assert traj is not None
    C = rows(["stance"])
    for k in range(0, len(traj.t), 37):
        q, w = np.ascontiguousarray(traj.q[k], float), np.ascontiguousarray(traj.qdot[k], float)
        _, lam, r, g5 = fp.accel(float(traj.t[k]), q, w, C, p._mu, p._con, p._prm)
        assert lam[0] == pytest.approx(traj.gamma1[k], rel=1e-6, abs=1e-6)
        assert g5 == pytest.approx(traj.gamma5[k], rel=1e-6, abs=1e-6)
        np.testing.assert_allclose(r, traj.r[k], rtol=1e-9, atol=1e-6)


def passive_prm(p: Plant) -> np.ndarray:
    """No ankle torque (a point foot at the ankle: l_f = L_f = l_y = 0), no touchdown, no fall but the
    stance foot lifting off."""
    b = p.biped
    return fp.params(b.gravity, b.total_mass, 0.0, 0.0, 0.0, SPEC.step_duration, b.l_shin, b.l_thigh,
                     SPEC.step_length, 0.0, np.inf, 1e9, -np.inf, np.inf, np.inf)


@pytest.mark.parametrize("locked", ["stance", "both"], ids=str)
def test_passive_constrained_motion_conserves_energy_and_keeps_the_knees_locked(locked: str) -> None:
    p = plant(Case.EXO)
    chain = p.dyn.chain  # the free 5-angle chain pinned at the stance ankle
    prm = passive_prm(p)
    C = rows(ROWS[locked])
    q0 = p._s.q.copy()
    w0 = p._s.w.copy()
    if locked == "both":
        w0[3] = w0[2]  # the swing knee still too (C w = 0)
    y = np.concatenate([q0, w0, [0.0, 0.0, 0.0]])
    out = np.zeros(4)

    def energy(q: np.ndarray, w: np.ndarray) -> float:
        return chain.kinetic_energy(q, w) + chain.potential_energy(q)

    E0 = energy(q0, w0)
    for _ in range(250):  # 0.25 s, 1 ms per call
        status = fp.run(y, C, y[fp.Y_T] + 0.001, p.h, False, True, 0.0, p._mu, p._con, prm, out)
        assert status == fp.DONE
        q, w = y[:5], y[5:10]
        assert energy(q, w) == pytest.approx(E0, abs=1e-8)  # J, of ~1500 J (RK4 error ~1e-10)
        assert np.abs(C @ w).max() < 1e-12
        np.testing.assert_allclose(C @ q, C @ q0, rtol=0, atol=1e-12)
    assert y[fp.Y_W] == 0.0  # no ankle work
    assert np.abs(y[5:10] - w0).max() > 0.1  # it moved


def test_a_moving_locked_knee_asks_for_the_brake_impulse() -> None:
    p = plant(Case.EXO)
    C = rows(["stance", "swing"])
    w = p._s.w.copy()
    assert abs(w[2] - w[3]) > 1e-3  # the swing knee moves
    y = np.concatenate([p._s.q, w, [0.0, 0.0, 0.0]])
    before = y.copy()
    assert fp.run(y, C, 0.001, p.h, False, True, 0.0, p._mu, p._con, p._prm, np.zeros(4)) == fp.IMPULSE
    assert np.array_equal(y, before)  # nothing integrated
    assert fp.run(y, C, 0.001, p.h, False, False, 0.0, p._mu, p._con, p._prm, np.zeros(4)) == fp.IMPULSE
    assert y[fp.Y_T] == pytest.approx(p.h)  # the first sub-step unchecked, the second refused
