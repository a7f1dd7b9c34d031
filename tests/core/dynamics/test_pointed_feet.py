"""The pointed-feet model of the authors' earlier work, and the paper's claim comparing it with feet.

The paper (Aoustin & Formal'skii 2018), §2.3, last paragraph: "In paper [25], we used the same (as for
the biped with massless feet) vector (1) of the generalized coordinates to describe the biped without
feet (with pointed feet). The mathematical model is also the same (see matrix equation (2)). But the
size of vector Γ are 4×1, because with pointed feet the torques in the ankle-joints are Γ5 = Γ6 = 0.
And in double-support for a biped with pointed feet it is possible to apply torques only in the hip-
and knee-joints of both legs." (``ModelParams.feet = FeetModel.POINTED``; the shin's end point is the
contact, the shin keeps its length, l_y is dropped; see ``exo_core/model/params.py``.)

The claim, §1 (introduction), with no walker, step length or duration given: "We also see in our
calculations that the energy consumption of the biped with the feet is more than of the biped without
feet (with pointed feet)." We test it for both walkers at the paper's two points, (0.5 m, 0.45 s)
(§5.1, the stick figures) and (0.5 m, 0.5 s) (§5.2, the economy). It reproduces, by a factor of about
three (W per step, J, this model):

    ============  ============  =============  ============  =============
    walker        flat, 0.45 s  pointed, 0.45  flat, 0.5 s   pointed, 0.5
    ============  ============  =============  ============  =============
    alone         552.3         183.5          494.0         148.4
    exo           342.5         114.4          302.1         95.5
    ============  ============  =============  ============  =============

and not only through W_ss (which is 0 with pointed feet): the double support alone costs more with
feet (alone 534.6 vs 183.5 J at 0.45 s). The result of [25] that the paper "confirms" (the exoskeleton
saves energy) holds with pointed feet too: 37.6 % at 0.45 s, 35.6 % at 0.5 s.

Physics checks: no ankle torque or impulse at all (exactly zero); the single support conserves the
mechanical energy (no actuated joint works: the ankle is free, the brake holds a knee that does not
move); the unreduced dynamics (eq. 2) hold with Γ = (Γ1, 0, 0, 0, 0, 0); the double support satisfies
the paper's equations with Γ5 = Γ6 = 0 rebuilt independently (``test_double_support.PaperSystem`` with
the zero foot, whose (22) and (29) then read I5⁻ = 0 and I6⁺ = 0), the angular momentum about each
contact point is conserved through the sub-phase in which that point carries the ground impulse, and
the linear momentum jumps by the ground impulse. The compiled flow agrees with the NumPy one.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_double_support import EQ_TOL, PaperSystem, linear_momentum

from exo_cli.main import main
from exo_core.common.errors import ParameterError
from exo_core.dynamics import fastflow
from exo_core.dynamics.double_support import DoubleSupportProblem, DSStatus, Layout
from exo_core.gait.solver import BVPStatus, GaitResult, GaitSolver, GaitSpec, GaitStatus
from exo_core.model.biped import D_MATRIX, Biped, Case
from exo_core.model.params import POINT_FOOT, FeetModel, ModelParams, load_model, model_to_yaml

CASES = [Case.ALONE, Case.EXO]
#: The paper's points: §5.1 (stick figures, Figs. 7-9) and §5.2 (the economy, "approximately 28 %").
POINTS = [(0.5, 0.45), (0.5, 0.5)]
FLAT = ModelParams()
POINTED = replace(ModelParams(), feet=FeetModel.POINTED)


@dataclass
class Solved:
    solver: GaitSolver
    gait: GaitResult


_SOLVERS: dict[tuple[FeetModel, Case], GaitSolver] = {}
_CACHE: dict[tuple[FeetModel, Case, tuple[float, float]], GaitResult] = {}


def solved(feet: FeetModel, case: Case, point: tuple[float, float]) -> Solved:
    """The gait at ``point``; the points are solved in order by one solver (each warm-starts the next)."""
    key = (feet, case)
    if key not in _SOLVERS:
        _SOLVERS[key] = GaitSolver(POINTED if feet is FeetModel.POINTED else FLAT, case)
    solver = _SOLVERS[key]
    for p in POINTS[: POINTS.index(point) + 1]:
        if (feet, case, p) not in _CACHE:
            _CACHE[(feet, case, p)] = solver.solve(GaitSpec(*p))
    return Solved(solver, _CACHE[(feet, case, point)])


@pytest.fixture(scope="module", params=[(c, p) for p in POINTS for c in CASES],
                ids=lambda cp: f"{cp[0].value}-L{cp[1][0]:g}-T{cp[1][1]:g}")
def sol(request: pytest.FixtureRequest) -> Solved:
    case, point = request.param
    return solved(FeetModel.POINTED, case, point)


def spec_of(s: Solved) -> GaitSpec:
    return s.gait.spec


# --- the model option -----------------------------------------------------------------------------------


def test_option_default_yaml_and_validation(tmp_path: Path) -> None:
    assert ModelParams().feet is FeetModel.FLAT and not ModelParams().pointed_feet
    assert ModelParams().contact_foot == ModelParams().foot
    assert POINTED.pointed_feet and POINTED.contact_foot == POINT_FOOT
    assert (POINT_FOOT.heel, POINT_FOOT.cop_end, POINT_FOOT.ankle_height) == (0.0, 0.0, 0.0)
    f = tmp_path / "pointed.yaml"
    f.write_text("feet: pointed\n")
    assert load_model(f) == POINTED
    f.write_text(model_to_yaml(POINTED))
    assert load_model(f) == POINTED
    f.write_text("feet: spiky\n")
    with pytest.raises(ParameterError) as info:
        load_model(f)
    assert "feet" in str(info.value)
    # the foot geometry is ignored with pointed feet, so a zero foot is valid there and only there
    with pytest.raises(ParameterError) as info:
        replace(ModelParams(), foot=POINT_FOOT)
    assert "foot.heel + foot.cop_end" in str(info.value)
    assert replace(POINTED, foot=POINT_FOOT).contact_foot == POINT_FOOT


def test_leg_geometry_is_the_flat_model_without_the_ankle_height() -> None:
    """Same links, A(x), h and contact Jacobians; the stance shin's end is on the ground (§2.3)."""
    for case in CASES:
        bf, bp = Biped(FLAT, case), Biped(POINTED, case)
        rng = np.random.default_rng(6)
        x, v = rng.normal(size=7), rng.normal(size=7)
        np.testing.assert_array_equal(bf.mass_matrix(x), bp.mass_matrix(x))
        np.testing.assert_array_equal(bf.bias(x, v), bp.bias(x, v))
        np.testing.assert_array_equal(bf.contact_jacobian(x, 1), bp.contact_jacobian(x, 1))
        assert bp.leg_length == bf.leg_length == pytest.approx(1.0)
        q = x[:5]
        lift = bf.hip_from_stance(q) - bp.hip_from_stance(q)
        np.testing.assert_allclose(lift, [0.0, FLAT.foot.ankle_height], atol=1e-15)


def test_cli_flag(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", "--pointed-feet", "--case", "exo", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["feet"] == "pointed"
    assert doc["exo"]["W_ss"] == 0.0
    assert doc["exo"]["W"] == pytest.approx(solved(FeetModel.POINTED, Case.EXO, POINTS[0]).gait.W, rel=1e-9)
    assert doc["exo"]["double_support"]["impulses_minus"][4] == 0.0
    assert doc["exo"]["double_support"]["impulses_plus"][5] == 0.0
    assert main(["solve", "--feet", "pointed", "--case", "exo"]) == 0
    text = capsys.readouterr().out
    assert "pointed feet" in text
    cop = next(line for line in text.splitlines() if "COP inside the foot" in line)
    assert "n/a" in cop
    assert main(["solve", "--case", "exo", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["feet"] == "flat"
    with pytest.raises(SystemExit) as info:
        main(["solve", "--feet", "spiky"])
    assert info.value.code == 2
    assert "--feet" in capsys.readouterr().err


# --- the gait -------------------------------------------------------------------------------------------


def test_solves_at_papers_points(sol: Solved) -> None:
    g = sol.gait
    assert g.success and g.status is GaitStatus.OK, g.message
    assert g.bvp.status is BVPStatus.CONVERGED and g.bvp.residual < 1e-9
    assert np.abs(sol.solver.residual(g.spec, g.bvp.w0)).max() < 1e-9
    # the BVP has as many unknowns as equations, as with flat feet: 5 rates alone, 4 with the locked knee
    assert g.bvp.w0.shape == (4 if g.case is Case.EXO else 5,)
    assert g.bvp.features is not None and g.bvp.features.human_like()[0]
    assert g.ds is not None and g.ds.status is DSStatus.OPTIMAL
    assert g.W == g.W_ss + g.W_ds and g.W_ds > 0.0


def test_no_ankle_torques_or_impulses(sol: Solved) -> None:
    g = sol.gait
    traj, ds = g.trajectory, g.ds
    assert traj is not None and ds is not None
    assert np.all(traj.gamma5 == 0.0)
    assert g.W_ss == 0.0  # eq. (31) has nothing to integrate
    assert np.all(traj.cop == 0.0)  # the COP is the contact point
    assert ds.impulses_minus[4] == 0.0 and ds.impulses_minus[5] == 0.0
    assert ds.impulses_plus[4] == 0.0 and ds.impulses_plus[5] == 0.0
    assert ds.energy_minus[4] == 0.0 and ds.energy_plus[5] == 0.0
    assert np.abs(ds.impulses_minus[1:4]).max() > 0.1 and np.abs(ds.impulses_plus[:3]).max() > 0.1
    # the COP check does not apply, and says so
    cop = next(c for c in g.checks if c.name == "COP inside the foot")
    assert cop.passed and cop.requirement.startswith("not applicable") and cop.value == 0.0


def test_double_support_unknowns_and_equations(sol: Solved) -> None:
    """No I5^-, I6^+ and no (22), (29): 29 unknowns / 27 equations (exo), 28 / 25 (alone); same dof."""
    g = sol.gait
    prob = DoubleSupportProblem(sol.solver.biped, g.x_T, g.v_b, g.v_a)
    assert not {"I5m", "I6p"} & set(prob.layout.names)
    assert "22" not in prob.equation_of_row and "29" not in prob.equation_of_row
    expected = (29, 27, 2) if g.case is Case.EXO else (28, 25, 3)
    assert (prob.layout.size, prob.E.shape[0], prob.dof) == expected
    assert prob.consistency < 1e-9
    assert Layout(g.case, ankles=False).size == prob.layout.size
    assert Layout(g.case).size == prob.layout.size + 2  # the flat-feet layout keeps its ankle impulses


def test_single_support_conserves_mechanical_energy(sol: Solved) -> None:
    """dE/dt = sum of the actuated joints' powers = Gamma1 * theta1_dot (brake, exo) + Gamma5 * q1_dot = 0."""
    g, b = sol.gait, sol.solver.biped
    traj = g.trajectory
    assert traj is not None
    E = np.array([b.kinetic_energy(*b.full_state(q, w)) + b.potential_energy(b.full_state(q, w)[0])
                  for q, w in zip(traj.q, traj.qdot, strict=True)])
    K = np.array([b.kinetic_energy(*b.full_state(q, w)) for q, w in zip(traj.q, traj.qdot, strict=True)])
    power = traj.gamma1 * (traj.qdot[:, 1] - traj.qdot[:, 0]) + traj.gamma5 * traj.qdot[:, 0]
    assert np.all(power == 0.0)
    assert K.max() - K.min() > 5.0  # energy really moves between kinetic and potential
    assert np.abs(E - E[0]).max() < 1e-9 * K.max(), np.abs(E - E[0]).max()  # RK4 error: ~1e-12


def test_unreduced_dynamics_without_ankle_torque(sol: Solved) -> None:
    """A(x) xdd + h = D (Gamma1, 0, 0, 0, 0, 0) + J1^T r1 with J1 xdd + Jdot1 v = 0 (eq. 2, 12)."""
    g, solver = sol.gait, sol.solver
    dyn, b = solver.dyn, solver.biped
    traj = g.trajectory
    assert traj is not None
    sel = [0, 2, 3, 4] if g.case is Case.EXO else [0, 1, 2, 3, 4]
    worst = 0.0
    for k in range(0, len(traj.t), 20):
        q, qd = traj.q[k], traj.qdot[k]
        a, r, g5 = dyn.accel(float(traj.t[k]), q[sel], qd[sel], g.spec.step_duration)
        assert g5 == 0.0
        np.testing.assert_allclose(r, traj.r[k], rtol=1e-10)
        x, v = b.full_state(q, qd)
        J1, Jd1 = b.contact_jacobian(x, 1), b.contact_jacobian_dot(x, v, 1)
        xdd = np.zeros(7)
        xdd[:5] = dyn.S @ a
        xdd[5:] = -(J1[:, :5] @ xdd[:5] + Jd1 @ v)
        lhs = b.mass_matrix(x) @ xdd + b.bias(x, v)
        rhs = D_MATRIX @ np.array([traj.gamma1[k], 0.0, 0.0, 0.0, 0.0, 0.0]) + J1.T @ traj.r[k]
        worst = max(worst, np.abs(lhs - rhs).max() / np.abs(b.bias(x, v)).max())
    assert worst < 1e-8, worst


def test_compiled_flow_matches_numpy() -> None:
    """The compiled kernels given the zero foot are the passive flow bit for bit, and agree with the
    NumPy flow of ``StanceDynamics`` (pointed) integrated by DOP853."""
    s = solved(FeetModel.POINTED, Case.ALONE, POINTS[0])
    solver, g = s.solver, s.gait
    dyn, n, T = solver.dyn, solver.dyn.n, g.spec.step_duration
    assert not dyn.ankle_actuated
    ch = dyn.chain
    c = (ch.mu, ch.beta, ch.inertia, ch.g, ch.total_mass, 0.0, 0.0, 0.0, 0.0)
    _, p0, _ = solver.boundary(g.spec)
    N = solver.nsteps(T)
    with_law = fastflow.integrate(p0, g.bvp.w0, T, N, *c, True, True)
    passive = fastflow.integrate(p0, g.bvp.w0, T, N, *c, False, True)
    np.testing.assert_array_equal(with_law, passive)
    assert np.all(passive[:, 2 * n] == 0.0)
    # the shooting kernels (always with the COP-law branch) on the same grid: the same states
    ends, _ = fastflow.segments(passive[:1].copy(), np.array([0.0, T]), N, T, *c, 1e-7, False)
    np.testing.assert_array_equal(ends[0], passive[-1])
    final, _ = fastflow.shoot_with_jacobian(p0, g.bvp.w0, T, N, *c, 1e-6)
    np.testing.assert_array_equal(final, passive[-1])
    ref = solve_ivp(lambda t, y: dyn.rhs(t, y, T), (0.0, T), np.concatenate([p0, g.bvp.w0, [0.0]]),
                    method="DOP853", rtol=1e-12, atol=1e-12)
    assert ref.success
    np.testing.assert_allclose(passive[-1, :n], ref.y[:n, -1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(passive[-1, n:2 * n], ref.y[n:2 * n, -1], rtol=0, atol=1e-5)
    assert ref.y[2 * n, -1] == 0.0
    # and the flat-feet flow from the same start is a different one (the ankle torque acts)
    flat = GaitSolver(FLAT, Case.ALONE)
    assert np.abs(flat.integrate(g.spec, g.bvp.w0)[0, :n] - passive[-1, :n]).max() > 1e-3


# --- the double support ----------------------------------------------------------------------------------


def test_double_support_satisfies_the_papers_equations(sol: Solved) -> None:
    """(21)-(29) rebuilt from the paper with Γ5 = Γ6 = 0: ``PaperSystem`` given the zero foot, whose
    (22) and (29) read I5^- = 0 and I6^+ = 0; the same solution dimension as the solver's system."""
    g, ds = sol.gait, sol.gait.ds
    assert ds is not None
    zero_foot = Biped(replace(POINTED, foot=POINT_FOOT), g.case)
    ps = PaperSystem(zero_foot, g.x_T, g.v_b, g.v_a)
    u = ps.pack(ds)
    scale = max(ps.Amax * ps.vmax, np.abs(u).max())
    for name, (E, rhs) in ps.blocks.items():
        assert np.abs(E @ u - rhs).max() <= EQ_TOL * scale, name
    prob = DoubleSupportProblem(sol.solver.biped, g.x_T, g.v_b, g.v_a)
    assert ps.n - np.linalg.matrix_rank(ps.M) == prob.dof
    # constraints (43), and (44) for the biped alone
    b, x = sol.solver.biped, g.x_T
    J1, J2 = b.contact_jacobian(x, 1), b.contact_jacobian(x, 2)
    tol = 1e-9
    assert ds.ground_minus[1] >= -tol and ds.ground_impact[1] >= -tol and ds.ground_plus[1] >= -tol
    assert (J2 @ ds.v_minus)[1] <= tol and (J1 @ ds.v_plus)[1] >= -tol
    th_m, th_p = D_MATRIX.T @ ds.v_minus, D_MATRIX.T @ ds.v_plus
    if g.case is Case.ALONE:
        assert min(th_m[0], th_m[3], th_p[0], th_p[3]) >= -tol
    else:
        assert abs(th_m[0]) <= tol and abs(th_p[3]) <= tol
    # both shin ends on the ground, L apart
    np.testing.assert_allclose(b.ankle(x, 1), [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(b.ankle(x, 2), [g.spec.step_length, 0.0], atol=1e-9)


def test_momentum_through_the_double_support(sol: Solved) -> None:
    """Angular momentum about the contact point carrying the ground impulse is conserved in each
    sub-phase (no ankle impulse: the impulse passes through the point); linear momentum jumps by it."""
    g, b = sol.gait, sol.solver.biped
    ds, x = g.ds, g.x_T
    assert ds is not None
    tip1, tip2 = b.ankle(x, 1), b.ankle(x, 2)
    for name, v0, v1, about in (("sub-phase 1 about tip 1", ds.v_before, ds.v_minus, tip1),
                                ("passive impact about tip 2", ds.v_minus, ds.v_plus, tip2),
                                ("sub-phase 3 about tip 2", ds.v_plus, ds.v_after, tip2)):
        H0, H1 = b.angular_momentum(x, v0, about), b.angular_momentum(x, v1, about)
        assert abs(H1 - H0) <= 1e-9 * max(abs(H0), abs(H1)), (name, H0, H1)
    for v0, v1, imp in ((ds.v_before, ds.v_minus, ds.ground_minus), (ds.v_minus, ds.v_plus, ds.ground_impact),
                        (ds.v_plus, ds.v_after, ds.ground_plus)):
        dP = linear_momentum(b, x, v1) - linear_momentum(b, x, v0)
        np.testing.assert_allclose(dP, imp, rtol=0, atol=1e-9 * max(1.0, np.abs(imp).max()))
    # negative control: about a point 0.3 m above tip 1 the horizontal ground impulse has a moment
    H0 = b.angular_momentum(x, ds.v_before, tip1 + [0.0, 0.3])
    H1 = b.angular_momentum(x, ds.v_minus, tip1 + [0.0, 0.3])
    assert abs(ds.ground_minus[0]) > 1.0
    assert abs(H1 - H0) == pytest.approx(0.3 * abs(ds.ground_minus[0]), rel=1e-9)


def test_flat_feet_ankle_impulse_is_the_momentum_change_about_the_ankle() -> None:
    """The contrast that makes the pointed-feet check meaningful: with flat feet the ground impulse of
    sub-phase 1 acts at the COP (L_f ahead of and l_y below the ankle), and the angular momentum about
    the ankle changes by exactly the ankle impulse I5^- of eq. (22)."""
    s = solved(FeetModel.FLAT, Case.EXO, POINTS[0])
    g, b = s.gait, s.solver.biped
    ds = g.ds
    assert ds is not None
    ankle1 = b.ankle(g.x_T, 1)
    dH = b.angular_momentum(g.x_T, ds.v_minus, ankle1) - b.angular_momentum(g.x_T, ds.v_before, ankle1)
    assert abs(ds.impulses_minus[4]) > 1.0
    assert dH == pytest.approx(ds.impulses_minus[4], rel=1e-9)


# --- the paper's claim -------------------------------------------------------------------------------


@pytest.mark.parametrize("point", POINTS, ids=lambda p: f"L{p[0]:g}-T{p[1]:g}")
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_feet_cost_more_energy_than_pointed_feet(case: Case, point: tuple[float, float]) -> None:
    """§1: "the energy consumption of the biped with the feet is more than of the biped without feet
    (with pointed feet)". Reproduced at both points for both walkers (numbers in the module docstring):
    with feet W is about 3x larger, and not only because W_ss > 0: the double support itself costs more."""
    flat = solved(FeetModel.FLAT, case, point).gait
    pointed = solved(FeetModel.POINTED, case, point).gait
    assert flat.success and pointed.success
    msg = f"{case.value} at {point}: W flat {flat.W:.1f} J, pointed {pointed.W:.1f} J"
    assert flat.W > pointed.W, msg
    assert flat.W_ds > pointed.W_ds, msg
    assert flat.W > 2.0 * pointed.W, msg
    assert pointed.W_ss == 0.0 < flat.W_ss


@pytest.mark.parametrize("point", POINTS, ids=lambda p: f"L{p[0]:g}-T{p[1]:g}")
def test_exoskeleton_saves_energy_with_pointed_feet(point: tuple[float, float]) -> None:
    """The result of [25] that the paper confirms with feet: with pointed feet, too, W(exo) < W(alone)
    (economy 37.6 % at 0.45 s, 35.6 % at 0.5 s; with feet 38.0 % and 38.9 %)."""
    alone = solved(FeetModel.POINTED, Case.ALONE, point).gait
    exo = solved(FeetModel.POINTED, Case.EXO, point).gait
    assert exo.W < alone.W
    assert 0.2 < (alone.W - exo.W) / alone.W < 0.5


def test_foot_geometry_is_ignored_with_pointed_feet() -> None:
    """With pointed feet the flat-foot dimensions do not enter anything: another foot gives the same gait."""
    ref = solved(FeetModel.POINTED, Case.EXO, POINTS[0]).gait
    other = GaitSolver(replace(POINTED, foot=replace(POINTED.foot, heel=0.1, cop_end=0.2, ankle_height=0.15)),
                       Case.EXO).solve(GaitSpec(*POINTS[0]))
    assert other.W == ref.W and other.W_ds == ref.W_ds
    np.testing.assert_array_equal(other.bvp.w0, ref.bvp.w0)
