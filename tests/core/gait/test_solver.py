"""The periodic ballistic gait at the paper's stick-figure point (L = 0.5 m, T = 0.45 s, §5.1).

Checks the solved single support against the unreduced 7-DOF model (eq. 2 with the constraint
eq. 12 and the COP torque eq. 17), the boundary conditions (§3.1), the energies (eqs. 31, 42),
input validation and the no-raise contract of a failing solve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from exo_core.common.errors import ParameterError
from exo_core.dynamics.single_support import cop_abscissa
from exo_core.gait.solver import (
    BVPStatus,
    Fallback,
    GaitResult,
    GaitSolver,
    GaitSpec,
    GaitStatus,
    SolverOptions,
    compare,
    follow_path,
)
from exo_core.model.biped import D_MATRIX, Biped, Case, swap_legs
from exo_core.model.params import ModelParams

CASES = [Case.ALONE, Case.EXO]
SPEC = GaitSpec(0.5, 0.45)


@dataclass
class Solved:
    solver: GaitSolver
    gait: GaitResult


_CACHE: dict[Case, Solved] = {}


def solved(case: Case) -> Solved:
    if case not in _CACHE:
        solver = GaitSolver(ModelParams(), case)
        _CACHE[case] = Solved(solver, solver.solve(SPEC))
    return _CACHE[case]


@pytest.fixture(scope="module", params=CASES, ids=lambda c: c.value)
def sol(request: pytest.FixtureRequest) -> Solved:
    return solved(request.param)


# --- the solution -----------------------------------------------------------------------------


def test_solves_and_converges(sol: Solved) -> None:
    g = sol.gait
    assert g.success and g.status is GaitStatus.OK, g.message
    assert g.bvp.success and g.bvp.status is BVPStatus.CONVERGED
    assert g.bvp.residual < 1e-9
    # recompute the shooting residual independently of the stored number
    res = sol.solver.residual(SPEC, g.bvp.w0)
    assert np.abs(res).max() < 1e-9
    assert g.bvp.w0.shape == (4 if g.case is Case.EXO else 5,)


def test_human_like_features(sol: Solved) -> None:
    g = sol.gait
    traj = g.trajectory
    assert traj is not None and g.bvp.features is not None
    swing_knee = np.degrees(traj.q[:, 2] - traj.q[:, 3])  # theta4 = q3 - q4, flexion positive
    assert swing_knee.max() > 15.0
    assert g.bvp.features.swing_knee_max == pytest.approx(swing_knee.max(), abs=0.5)
    assert swing_knee[1:-1].min() >= -0.5  # the swing knee bends forward only (§3.3)
    trunk = np.degrees(traj.q[:, 4])
    assert np.abs(trunk - SPEC.trunk_angle).max() < 10.0  # one small trunk oscillation
    stance_knee = np.degrees(traj.q[:, 1] - traj.q[:, 0])
    assert np.abs(stance_knee).max() < 10.0  # stance leg almost straight (§3.3)
    ok, why = g.bvp.features.human_like()
    assert ok, why


def test_admissibility_checks_a_posteriori(sol: Solved) -> None:
    """§3.3's a-posteriori checks, recomputed from the trajectory and compared with the solver's verdict.

    Finding (not asserted as a failure): at this point the swing ankle dips ~1.5 mm below l_y
    about 10 ms before T and meets the ground moving upwards, so the solver's own clearance check
    fails (``admissible`` is False) although §5.1 calls the paper's motion admissible. Sub-phase 1
    must turn that upward foot velocity into V_2y^- <= 0 (eq. 43).
    """
    g = sol.gait
    traj = g.trajectory
    assert traj is not None
    checks = {c.name: c for c in g.checks}
    assert traj.r[:, 1].min() > 0.0  # no take-off (Fig. 9 b)
    assert checks["min vertical ground reaction"].passed
    assert checks["min vertical ground reaction"].value == pytest.approx(traj.r[:, 1].min())
    clear = traj.clearance[1:-1].min()
    assert checks["min swing-foot clearance"].value == pytest.approx(clear, abs=1e-15)
    assert checks["min swing-foot clearance"].passed == (clear > 0.0)
    assert checks["swing knee bends forward"].passed
    assert checks["COP inside the foot"].passed
    assert g.admissible == all(c.passed for c in g.checks)
    # the penetration is small: the swing foot scuffs, it does not go through the floor
    assert clear > -0.005
    b = sol.solver.biped
    if clear < 0.0:
        assert (b.contact_jacobian(g.x_T, 2) @ g.v_b)[1] > 0.0  # foot 2 rises into contact
    # with a 5 mm tolerance the same trajectory is admissible
    tolerant = GaitSolver(ModelParams(), g.case, SolverOptions(clearance_tolerance=0.005))
    assert g.bvp.features is not None
    assert all(c.passed for c in tolerant.checks(SPEC, traj, g.bvp.features))
    # the horizontal reaction changes sign once (§5.1)
    rx = traj.r[1:-1, 0]
    assert np.count_nonzero(np.diff(np.sign(rx[np.abs(rx) > 1e-6]))) == 1
    # the friction the single support needs is max |r_x| / r_y
    assert g.friction_needed_ss == pytest.approx(float(np.max(np.abs(traj.r[:, 0]) / traj.r[:, 1])))


def test_boundary_configurations(sol: Solved) -> None:
    """Start: straight legs, stance leg in front, trunk -3 deg; end: the same with legs swapped."""
    g = sol.gait
    traj = g.trajectory
    assert traj is not None
    q0, qT = traj.q[0], traj.q[-1]
    a = math.asin(SPEC.step_length / 2.0)  # leg length 1 m
    np.testing.assert_allclose(q0, [a, a, -a, -a, math.radians(-3.0)], atol=1e-14)
    np.testing.assert_allclose(qT, swap_legs(q0), atol=1e-9)
    np.testing.assert_allclose(g.x_T[:5], swap_legs(q0), atol=1e-9)
    b = sol.solver.biped
    np.testing.assert_allclose(b.ankle(g.x_T, 1), [0.0, b.model.foot.ankle_height], atol=1e-12)
    np.testing.assert_allclose(b.ankle(g.x_T, 2) - b.ankle(g.x_T, 1), [SPEC.step_length, 0.0], atol=1e-9)
    np.testing.assert_allclose(traj.t[[0, -1]], [0.0, SPEC.step_duration], atol=1e-15)


def test_velocities_of_the_reset(sol: Solved) -> None:
    """v_b is the end of this step (foot 1 still); v_a is the start of the next with legs relabelled."""
    g = sol.gait
    b = sol.solver.biped
    traj = g.trajectory
    assert traj is not None
    np.testing.assert_allclose(g.v_b[:5], traj.qdot[-1], atol=1e-12)
    np.testing.assert_allclose(swap_legs(g.v_a)[:5], traj.qdot[0], atol=1e-12)
    np.testing.assert_allclose(b.contact_jacobian(g.x_T, 1) @ g.v_b, 0.0, atol=1e-12)
    np.testing.assert_allclose(b.contact_jacobian(g.x_T, 2) @ g.v_a, 0.0, atol=1e-12)
    if g.case is Case.EXO:
        # the next stance knee (leg 2 after relabelling) starts locked
        assert (D_MATRIX.T @ g.v_a)[3] == pytest.approx(0.0, abs=1e-12)


def test_stance_knee_locked_for_exo(sol: Solved) -> None:
    g = sol.gait
    traj = g.trajectory
    assert traj is not None
    if g.case is Case.EXO:
        assert np.all(traj.q[:, 1] - traj.q[:, 0] == 0.0)
        assert np.all(traj.qdot[:, 1] - traj.qdot[:, 0] == 0.0)
        assert np.abs(traj.gamma1).max() > 1.0  # the brake does hold a torque
        assert g.max_brake_torque == pytest.approx(np.abs(traj.gamma1).max())
    else:
        assert np.all(traj.gamma1 == 0.0)
        assert np.abs(traj.q[:, 1] - traj.q[:, 0]).max() > 1e-3  # the knee moves
        assert g.max_brake_torque == 0.0


def test_trajectory_satisfies_unreduced_dynamics(sol: Solved) -> None:
    """A(x) xdd + h = D (Gamma1, 0, 0, 0, Gamma5, 0) + J1^T r1 with J1 xdd + Jdot1 v = 0 (eqs. 2, 12, 17)."""
    g = sol.gait
    solver = sol.solver
    dyn, b = solver.dyn, solver.biped
    traj = g.trajectory
    assert traj is not None
    sel = [0, 2, 3, 4] if g.case is Case.EXO else [0, 1, 2, 3, 4]
    T = SPEC.step_duration
    foot = b.model.foot
    worst = 0.0
    for k in range(0, len(traj.t), 10):
        t, q, qd = float(traj.t[k]), traj.q[k], traj.qdot[k]
        a, r_chk, g5_chk = dyn.accel(t, q[sel], qd[sel], T)
        assert r_chk == pytest.approx(traj.r[k], rel=1e-12)
        assert g5_chk == pytest.approx(traj.gamma5[k], rel=1e-12)
        qdd = dyn.S @ a
        x, v = b.full_state(q, qd)
        J1 = b.contact_jacobian(x, 1)
        Jd1 = b.contact_jacobian_dot(x, v, 1)
        xdd = np.zeros(7)
        xdd[:5] = qdd
        xdd[5:] = -(J1[:, :5] @ qdd + Jd1 @ v)  # J1[:, 5:] is the identity (hip coordinates)
        assert np.abs(J1 @ xdd + Jd1 @ v).max() < 1e-12
        Gamma = np.array([traj.gamma1[k], 0.0, 0.0, 0.0, traj.gamma5[k], 0.0])
        lhs = b.mass_matrix(x) @ xdd + b.bias(x, v)
        rhs = D_MATRIX @ Gamma + J1.T @ traj.r[k]
        scale = max(np.abs(lhs).max(), np.abs(b.bias(x, v)).max())
        worst = max(worst, np.abs(lhs - rhs).max() / scale)
        # eq. (17): the ankle torque is the moment of the reaction about the ankle from the COP
        lx = float(cop_abscissa(t / T, foot.heel, foot.cop_end))
        assert traj.cop[k] == pytest.approx(lx, abs=1e-15)
        assert traj.gamma5[k] == pytest.approx(lx * traj.r[k, 1] + foot.ankle_height * traj.r[k, 0],
                                               rel=1e-9, abs=1e-9)
    assert worst < 1e-8, worst


# --- energy -------------------------------------------------------------------------------------------


def test_energy_totals(sol: Solved) -> None:
    g = sol.gait
    traj = g.trajectory
    assert traj is not None
    assert g.W == g.W_ss + g.W_ds
    assert g.W_ss > 0.0 and g.W_ds > 0.0
    power = np.abs(traj.gamma5 * traj.qdot[:, 0])  # |Gamma5 theta5_dot|, theta5 = q1 (eq. 31)
    quad = float(np.sum((power[1:] + power[:-1]) / 2 * np.diff(traj.t)))
    assert g.W_ss == pytest.approx(quad, rel=0.01)
    # §5.2: the double support costs much more than the single support
    assert g.W_ds > 5 * g.W_ss


def test_exo_costs_more_in_single_support_and_less_overall() -> None:
    """Fig. 10 and Fig. 12 at (0.5 m, 0.45 s): W_ss(exo) > W_ss(alone), W(exo) < W(alone)."""
    alone, exo = solved(Case.ALONE).gait, solved(Case.EXO).gait
    assert exo.W_ss > alone.W_ss
    assert exo.W < alone.W
    # the ground reaction is larger with the 14 kg exoskeleton (Fig. 9 b)
    assert exo.trajectory is not None and alone.trajectory is not None
    assert exo.trajectory.r[:, 1].mean() > alone.trajectory.r[:, 1].mean()


def test_compare_matches_individual_solves() -> None:
    c = compare(ModelParams(), SPEC)
    alone, exo = solved(Case.ALONE).gait, solved(Case.EXO).gait
    assert c.alone.W == pytest.approx(alone.W, rel=1e-9)
    assert c.exo.W == pytest.approx(exo.W, rel=1e-9)
    assert c.economy == pytest.approx((alone.W - exo.W) / alone.W, rel=1e-9)
    assert 0.0 < c.economy < 1.0


# --- invalid input --------------------------------------------------------------------------------------


@pytest.mark.parametrize("length", [2.5, 2.0, 0.0, -0.5, math.nan, math.inf])
def test_bad_step_length_raises(length: float) -> None:
    solver = GaitSolver(ModelParams(), Case.EXO)
    with pytest.raises(ParameterError) as info:
        solver.solve(GaitSpec(step_length=length))
    assert "step_length" in str(info.value)


@pytest.mark.parametrize("duration", [0.0, -0.45, math.nan, math.inf, 6.0])
def test_bad_step_duration_raises(duration: float) -> None:
    solver = GaitSolver(ModelParams(), Case.EXO)
    with pytest.raises(ParameterError) as info:
        solver.solve(GaitSpec(step_duration=duration))
    assert "step_duration" in str(info.value)


def test_step_length_error_names_range() -> None:
    with pytest.raises(ParameterError) as info:
        GaitSolver(ModelParams(), Case.ALONE).solve(GaitSpec(step_length=2.5))
    msg = str(info.value)
    assert "step_length" in msg and "(0, 2" in msg and "m" in msg


def test_bad_trunk_angle_and_options_raise() -> None:
    with pytest.raises(ParameterError) as info:
        GaitSolver(ModelParams(), Case.EXO).solve(GaitSpec(trunk_angle=90.0))
    assert "trunk_angle" in str(info.value)
    with pytest.raises(ParameterError) as info2:
        GaitSolver(ModelParams(), Case.EXO, SolverOptions(max_step=1.0))
    assert "max_step" in str(info2.value)
    with pytest.raises(ParameterError):
        GaitSolver(ModelParams(), Case.EXO, SolverOptions(friction=-0.1))


# --- failure is a result, not an exception -----------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(("case", "L", "T"), [(Case.ALONE, 0.5, 0.45), (Case.EXO, 0.3, 1.5)],
                         ids=["alone-reference-1-iteration", "exo-odd-point-1-iteration"])
def test_unconvergeable_bvp_returns_failure(case: Case, L: float, T: float) -> None:
    solver = GaitSolver(ModelParams(), case, SolverOptions(max_iterations=1))
    g = solver.solve(GaitSpec(L, T))
    assert not g.success
    assert g.status is GaitStatus.BVP_FAILED
    assert g.bvp.status is not BVPStatus.CONVERGED and not g.bvp.success
    assert isinstance(g.message, str) and len(g.message) > 10
    assert g.message == g.bvp.message
    assert math.isnan(g.W) and math.isnan(g.W_ss) and math.isnan(g.W_ds)
    assert g.ds is None and g.trajectory is None


def test_model_for_gait_uses_its_own_biped() -> None:
    """The solver's walker has the mass of its case (guards against a case mix-up in the solver)."""
    assert solved(Case.ALONE).solver.biped.total_mass == pytest.approx(115.0)
    assert solved(Case.EXO).solver.biped.total_mass == pytest.approx(129.0)
    assert Biped(ModelParams(), Case.EXO).total_mass == solved(Case.EXO).solver.biped.total_mass


# --- warm starts and continuation ---------------------------------------------------------------


def test_continuation_keeps_the_branch_and_fails_fast() -> None:
    """continue_to in small steps reaches the root a direct warm start finds, and is not remembered;
    without a fallback a jump the branch cannot make is reported as such (no seeds are tried)."""
    ref = solved(Case.EXO).gait.bvp
    spec = GaitSpec(0.5, 0.47)
    solver = GaitSolver(ModelParams(), Case.EXO)
    direct = solver.solve_bvp(spec, ref)
    assert direct.success and solver.last is direct
    stepped = solver.continue_to(spec, ref, 0.005)
    assert stepped.success and stepped.spec == spec and solver.last is direct
    np.testing.assert_allclose(stepped.w0, direct.w0, rtol=0, atol=1e-8)
    far = GaitSolver(ModelParams(), Case.EXO).solve(GaitSpec(0.3, 1.5), ref, fallback=Fallback.NONE)
    assert far.status is GaitStatus.BVP_FAILED and far.bvp.branches_seen <= 1
    assert "cannot be followed to" in far.message or "stops being human-like" in far.message
    with pytest.raises(ParameterError, match="needs a warm start"):
        solver.solve_bvp(spec, fallback=Fallback.NONE)


def test_follow_path_passes_over_failed_points_when_asked() -> None:
    ref = solved(Case.EXO).gait.bvp
    solver = GaitSolver(ModelParams(), Case.EXO)
    path = [(solver, GaitSpec(3.0, 0.45)), (solver, GaitSpec(0.5, 0.46))]  # the first cannot be solved
    out = follow_path(path, ref, skip_failures=True)
    assert out.success and out.spec == GaitSpec(0.5, 0.46)
    with pytest.raises(ParameterError, match="step_length"):
        follow_path(path, ref)


@pytest.mark.parametrize("L, T", [(0.5, 0.45), (0.5, 0.5), (0.4, 0.45), (0.6, 0.55), (0.3, 0.4)])
def test_the_biped_alone_from_the_locked_knee_start_is_the_seeds_solution(L: float, T: float) -> None:
    """compare() warm-starts the biped alone from the exoskeleton walker's solution (stance knee
    unlocked, straight): the same human-like solution a cold solve's seeds reach, to the solver's
    tolerance."""
    spec = GaitSpec(L, T)
    c = compare(ModelParams(), spec)
    cold = GaitSolver(ModelParams(), Case.ALONE).solve_bvp(spec)
    assert c.alone.bvp.success and cold.success, (c.alone.bvp.message, cold.message)  # (0.3, 0.4): no DS
    assert "warm start" in c.alone.bvp.message and "warm start" not in cold.message
    assert np.abs(c.alone.bvp.w0 - cold.w0).max() < 1e-9
    assert c.alone.bvp.features.human_like()[0]
