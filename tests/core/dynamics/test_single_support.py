"""Single support: COP law (§3.2), the pinned-chain flow (eqs. 11-18) and the compiled RK4 shooting.

* psi satisfies the five conditions of §3.2;
* the passive pinned chain conserves mechanical energy, and with the ankle torque the energy
  changes by the work of Gamma5 (theta5 = q1) — this checks the mass matrix, the bias and the
  COP-law torque together, for both reductions (knee free / knee locked);
* the reduced mass matrix is Z^T A Z with Z = dx/dq (finite differences of the hip position);
* the numba RK4 flow agrees with scipy's DOP853 on the numpy flow at the gait's step size;
* the shooting Jacobian handed to Newton agrees with a Richardson-extrapolated finite difference.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from exo_core.common.errors import ExoError
from exo_core.dynamics import fastflow
from exo_core.dynamics.single_support import (
    PSI_COEFFS,
    StanceDynamics,
    cop_abscissa,
    psi,
    psi_coeffs,
    swing_clearance,
)
from exo_core.gait.solver import GaitSolver, GaitSpec
from exo_core.model.biped import Biped, Case
from exo_core.model.params import Foot, ModelParams

CASES = [Case.ALONE, Case.EXO]
SPEC = GaitSpec(0.5, 0.45)


def dynamics(case: Case) -> StanceDynamics:
    return StanceDynamics.of(Biped(ModelParams(), case), knee_locked=case is Case.EXO)


def energy(dyn: StanceDynamics, p: np.ndarray, w: np.ndarray) -> float:
    return dyn.chain.kinetic_energy(p, w) + dyn.chain.potential_energy(p)


def random_state(dyn: StanceDynamics, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.5, 0.5, dyn.n), rng.uniform(-2.0, 2.0, dyn.n)


# --- COP law ------------------------------------------------------------------------------------


def test_psi_conditions() -> None:
    h = 1e-6
    dpsi = lambda s: (psi(s + h) - psi(s - h)) / (2 * h)  # noqa: E731
    assert float(psi(0.0)) == pytest.approx(0.0, abs=1e-15)
    assert float(psi(1.0)) == pytest.approx(1.0, abs=1e-15)
    assert float(psi(0.5)) == pytest.approx(0.5, abs=1e-15)
    assert float(dpsi(0.0)) == pytest.approx(0.0, abs=1e-9)
    assert float(dpsi(1.0)) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(PSI_COEFFS, [0, 0, 3, -2, 0], atol=1e-14)
    s = np.linspace(0, 1, 101)
    np.testing.assert_allclose(psi(s), 3 * s**2 - 2 * s**3, atol=1e-14)
    assert np.all(np.diff(psi(s)) > 0)  # monotone: the COP only moves forward


@pytest.mark.parametrize("mid", [0.3125, 0.4, 0.6, 0.6875])
def test_psi_mid_is_the_quartic_through_the_same_end_conditions(mid: float) -> None:
    """Foot.psi_mid replaces the fifth condition psi(1/2) = 1/2: the quartic 3s^2 - 2s^3 + c s^2 (1-s)^2
    with c = Foot.psi_quartic, monotone (the COP only moves forward) exactly within the parameter's bounds."""
    h = 1e-6
    a = psi_coeffs(mid)
    assert float(psi(0.0, mid)) == pytest.approx(0.0, abs=1e-15)
    assert float(psi(1.0, mid)) == pytest.approx(1.0, abs=1e-14)
    assert float(psi(0.5, mid)) == pytest.approx(mid, abs=1e-14)
    for s0 in (0.0, 1.0):
        assert float((psi(s0 + h, mid) - psi(s0 - h, mid)) / (2 * h)) == pytest.approx(0.0, abs=1e-9)
    c = Foot(psi_mid=mid).psi_quartic
    np.testing.assert_allclose(a, [0, 0, 3 + c, -2 - 2 * c, c], atol=1e-12)
    s = np.linspace(0, 1, 2001)
    assert np.all(np.diff(psi(s, mid)) >= -1e-15)
    beyond = 0.7 if mid > 0.5 else 0.3  # outside the bounds the COP runs backwards somewhere
    assert np.any(np.diff(psi(s, beyond)) < 0)
    with pytest.raises(ExoError, match="psi_mid"):
        ModelParams(foot=Foot(psi_mid=beyond))


def test_cop_abscissa_end_points() -> None:
    f = ModelParams().foot
    assert float(cop_abscissa(0.0, f.heel, f.cop_end)) == pytest.approx(-0.04, abs=1e-15)
    assert float(cop_abscissa(1.0, f.heel, f.cop_end)) == pytest.approx(0.07, abs=1e-15)
    assert float(cop_abscissa(0.5, f.heel, f.cop_end)) == pytest.approx(0.015, abs=1e-15)


# --- energy balance -----------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_passive_chain_conserves_energy(case: Case) -> None:
    dyn = dynamics(case)
    n = dyn.n
    p0, w0 = random_state(dyn, 1 if case is Case.ALONE else 2)
    y0 = np.concatenate([p0, w0, [0.0]])
    sol = solve_ivp(lambda t, y: dyn.rhs(t, y, 1.0, ankle_torque=False), (0.0, 1.0), y0, method="DOP853",
                    rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    E0 = energy(dyn, p0, w0)
    K0 = dyn.chain.kinetic_energy(p0, w0)
    assert K0 > 1.0  # something actually moves
    Es = [energy(dyn, *np.split(sol.sol(t)[: 2 * n], 2)) for t in np.linspace(0, 1, 21)]
    drift = max(abs(E - E0) for E in Es)
    assert drift <= 1e-8 * abs(E0), (drift, E0)
    # the motion is not trivial: the angles travel by a sizable amount
    assert np.abs(sol.y[:n, -1] - p0).max() > 0.1
    # without ankle torque the integrated |Gamma5 theta5_dot| stays exactly zero
    assert sol.y[2 * n, -1] == 0.0


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_energy_balance_with_ankle_torque(case: Case) -> None:
    """dE/dt = Gamma5 * theta5_dot with theta5 = q1: the ankle torque is the only working force."""
    dyn = dynamics(case)
    n = dyn.n
    p0, w0 = random_state(dyn, 3 if case is Case.ALONE else 4)
    T = 1.0

    def f(t: float, y: np.ndarray) -> np.ndarray:
        p, w = y[:n], y[n:2 * n]
        a, _, g5 = dyn.accel(t, p, w, T)
        return np.concatenate([w, a, [g5 * w[0], abs(g5 * w[0])]])

    y0 = np.concatenate([p0, w0, [0.0, 0.0]])
    sol = solve_ivp(f, (0.0, T), y0, method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success
    yT = sol.y[:, -1]
    dE = energy(dyn, yT[:n], yT[n:2 * n]) - energy(dyn, p0, w0)
    work = yT[2 * n]
    assert abs(work) > 1.0  # the torque does real work
    assert dE == pytest.approx(work, rel=1e-7, abs=1e-7 * abs(energy(dyn, p0, w0)))
    # dyn.rhs integrates |Gamma5 theta5_dot| (eq. 31): compare with our own quadrature
    sol2 = solve_ivp(lambda t, y: dyn.rhs(t, y, T), (0.0, T), np.concatenate([p0, w0, [0.0]]),
                     method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol2.y[2 * n, -1] == pytest.approx(yT[2 * n + 1], rel=1e-7)
    assert yT[2 * n + 1] >= abs(work) - 1e-9


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_ankle_torque_is_cop_moment(case: Case) -> None:
    """Gamma5 = l_x r_1y + l_y r_1x (eq. 17) with l_x from the COP law (eq. 15)."""
    dyn = dynamics(case)
    f = ModelParams().foot
    rng = np.random.default_rng(11)
    for _ in range(5):
        p, w = rng.uniform(-0.5, 0.5, dyn.n), rng.uniform(-2, 2, dyn.n)
        t = float(rng.uniform(0, 0.45))
        _, r, g5 = dyn.accel(t, p, w, 0.45)
        lx = float(cop_abscissa(t / 0.45, f.heel, f.cop_end))
        assert g5 == pytest.approx(lx * r[1] + f.ankle_height * r[0], rel=1e-10, abs=1e-9)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_ground_reaction_is_newton_for_the_whole_walker(case: Case) -> None:
    """r1 = m_total (a_CoM + g y): finite-difference the CoM of the pinned chain along the flow."""
    dyn = dynamics(case)
    ch = dyn.chain
    p, w = random_state(dyn, 5)
    T = 0.45
    t0 = 0.2

    def f(t: float, y: np.ndarray) -> np.ndarray:
        return dyn.rhs(t, y, T)

    h = 1e-3
    # integrate both ways from t0 to get the CoM at t0 +- h
    fw = solve_ivp(f, (t0, t0 + h), np.concatenate([p, w, [0.0]]), method="DOP853", rtol=1e-13, atol=1e-13)
    bw = solve_ivp(f, (t0, t0 - h), np.concatenate([p, w, [0.0]]), method="DOP853", rtol=1e-13, atol=1e-13)
    n = dyn.n
    c_p, c_0, c_m = ch.com(fw.y[:n, -1]), ch.com(p), ch.com(bw.y[:n, -1])
    a_com = (c_p - 2 * c_0 + c_m) / h**2
    _, r, _ = dyn.accel(t0, p, w, T)
    expected = ch.total_mass * (a_com + np.array([0.0, ch.g]))
    np.testing.assert_allclose(r, expected, rtol=1e-4, atol=1e-3)


# --- reduced model against the 7-DOF model --------------------------------------------------------


def hip_jacobian_fd(biped: Biped, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Z = d x / d q (7 x 5) by central differences of Biped.full_state (stance ankle fixed)."""
    Z = np.empty((7, 5))
    for j in range(5):
        dq = np.zeros(5)
        dq[j] = h
        xp, _ = biped.full_state(q + dq, np.zeros(5))
        xm, _ = biped.full_state(q - dq, np.zeros(5))
        Z[:, j] = (xp - xm) / (2 * h)
    return Z


@pytest.mark.parametrize("knee_locked", [False, True], ids=["knee-free", "knee-locked"])
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_reduced_mass_matrix_is_projection(case: Case, knee_locked: bool) -> None:
    biped = Biped(ModelParams(), case)
    chain = biped.stance_chain(knee_locked)
    S = biped.reduction(knee_locked)
    rng = np.random.default_rng(7)
    for _ in range(5):
        p = rng.uniform(-1.0, 1.0, S.shape[1])
        q = S @ p
        x, _ = biped.full_state(q, np.zeros(5))
        ZS = hip_jacobian_fd(biped, q) @ S
        expected = ZS.T @ biped.mass_matrix(x) @ ZS
        got = chain.mass_matrix(p)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-7 * np.abs(expected).max())
        # and the potential energy is the 7-DOF one up to the constant ankle-height term
        Vf = biped.potential_energy(x)
        Vr = chain.potential_energy(p)
        assert Vf - Vr == pytest.approx(biped.total_mass * biped.gravity * biped.model.foot.ankle_height,
                                        rel=1e-12)


def test_full_state_velocity_keeps_ankle_still() -> None:
    biped = Biped(ModelParams(), Case.ALONE)
    rng = np.random.default_rng(9)
    for _ in range(5):
        q, w = rng.uniform(-1, 1, 5), rng.uniform(-3, 3, 5)
        x, v = biped.full_state(q, w)
        np.testing.assert_allclose(biped.ankle(x, 1), [0.0, ModelParams().foot.ankle_height], atol=1e-15)
        np.testing.assert_allclose(biped.contact_jacobian(x, 1) @ v, 0.0, atol=1e-13)


# --- compiled flow --------------------------------------------------------------------------------


def consts(dyn: StanceDynamics) -> tuple:
    ch, f = dyn.chain, dyn.biped.model.foot
    return (ch.mu, ch.beta, ch.inertia, ch.g, ch.total_mass, f.heel, f.cop_end, f.ankle_height, f.psi_quartic)


@pytest.mark.parametrize("mid", [0.5, 0.6875], ids=["psi-printed", "psi-quartic"])
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_rk4_matches_dop853(case: Case, mid: float) -> None:
    solver = GaitSolver(ModelParams(foot=Foot(psi_mid=mid)), case)
    dyn = solver.dyn
    n = dyn.n
    _, p0, _ = solver.boundary(SPEC)
    w0 = solver.seeds(SPEC)[0]
    T = SPEC.step_duration
    nsteps = solver.nsteps(T)
    assert nsteps >= 20 and T / nsteps <= solver.options.max_step + 1e-15
    states = fastflow.integrate(p0, w0, T, nsteps, *consts(dyn), True, True)
    assert states.shape == (nsteps + 1, 2 * n + 1)
    ts = np.linspace(0, T, nsteps + 1)
    ref = solve_ivp(lambda t, y: dyn.rhs(t, y, T), (0.0, T), np.concatenate([p0, w0, [0.0]]),
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=ts[::50])
    assert ref.success
    got = states[::50]
    np.testing.assert_allclose(got[:, :n], ref.y[:n].T, rtol=0, atol=1e-6)
    np.testing.assert_allclose(got[:, n:2 * n], ref.y[n:2 * n].T, rtol=0, atol=1e-5)
    assert got[-1, 2 * n] == pytest.approx(ref.y[2 * n, -1], rel=1e-5)
    # the non-recording call gives the last recorded state
    last = fastflow.integrate(p0, w0, T, nsteps, *consts(dyn), True, False)
    np.testing.assert_array_equal(last[0], states[-1])
    # with ankle_torque=False the compiled flow is the passive one
    passive = fastflow.integrate(p0, w0, T, nsteps, *consts(dyn), False, False)[0]
    ref_p = solve_ivp(lambda t, y: dyn.rhs(t, y, T, ankle_torque=False), (0.0, T),
                      np.concatenate([p0, w0, [0.0]]), method="DOP853", rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(passive[:n], ref_p.y[:n, -1], rtol=0, atol=1e-6)
    assert passive[2 * n] == 0.0


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_shooting_jacobian_finite_difference_check(case: Case) -> None:
    """The Jacobian Newton receives vs a Richardson-extrapolated central difference (eps 1e-4, 5e-5)."""
    solver = GaitSolver(ModelParams(), case)
    dyn = solver.dyn
    n = dyn.n
    _, p0, _ = solver.boundary(SPEC)
    w0 = solver.seeds(SPEC)[0]
    T = SPEC.step_duration
    N = solver.nsteps(T)
    c = consts(dyn)
    final, J = fastflow.shoot_with_jacobian(p0, w0, T, N, *c, 1e-6)
    base = fastflow.integrate(p0, w0, T, N, *c, True, False)[0]
    np.testing.assert_array_equal(final, base)

    def pT(w: np.ndarray) -> np.ndarray:
        return fastflow.integrate(p0, w, T, N, *c, True, False)[0, :n]

    def central(eps: float) -> np.ndarray:
        out = np.empty((n, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = eps
            out[:, j] = (pT(w0 + e) - pT(w0 - e)) / (2 * eps)
        return out

    D1, D2 = central(1e-4), central(5e-5)
    ref = (4 * D2 - D1) / 3
    err = np.abs(J - ref).max() / np.abs(ref).max()
    assert err < 1e-4, err
    # column-wise too: no column is small enough to hide in the max-norm
    for j in range(n):
        assert np.linalg.norm(J[:, j] - ref[:, j]) <= 1e-4 * np.linalg.norm(ref[:, j]), j
    # and GaitSolver.residual_and_jacobian hands exactly this Jacobian to Newton
    res, J2 = solver.residual_and_jacobian(SPEC, w0)
    np.testing.assert_array_equal(J2, J)
    _, _, pTb = solver.boundary(SPEC)
    np.testing.assert_allclose(res, base[:n] - pTb, atol=0)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.value)
def test_swing_clearance_at_boundaries(case: Case) -> None:
    """Both boundary configurations have both ankles at height l_y, L apart."""
    solver = GaitSolver(ModelParams(), case)
    q0, _, _ = solver.boundary(SPEC)
    qT = q0.copy()
    qT[:4] = -q0[:4]
    for q in (q0, qT):
        assert swing_clearance(solver.dyn, q) == pytest.approx(0.0, abs=1e-14)
    assert solver.dyn.swing_ankle(q0)[0] == pytest.approx(-0.5, abs=1e-14)  # swing foot behind at t = 0
    assert solver.dyn.swing_ankle(qT)[0] == pytest.approx(0.5, abs=1e-14)
