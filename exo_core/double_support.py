"""Instantaneous double support (§3.4): the reset map as three impulsive sub-phases.

At the configuration x(T) the velocity jumps from xdot^b (end of the ballistic step on leg 1) to
xdot^a (start of the next step on leg 2, legs relabelled) through

1. sub-phase 1 (T^-): human impulses I1^-..I5^- (I1^- is the brake's in the exo case), ground
   impulse on foot 1 with its COP at L_f (eq. 22); foot 1 stays put (23); exo: knee 1 stays
   locked (24). Velocity -> xdot^-.
2. sub-phase 2 (T): passive inelastic impact of foot 2; exo: the brake locks knee 2 with an
   impulse I4 (26); foot 2 stops (27); foot 1 is released (no impulse). Velocity -> xdot^+.
3. sub-phase 3 (T^+): human impulses I1^+..I4^+, I6^+ (I4^+ is the brake's in the exo case),
   ground impulse on foot 2 with its COP at -l_f (eq. 29). Velocity -> xdot^a.

Equations (21)-(29) are linear in the 31 (exo) / 30 (alone) unknowns, so the solution set is an
affine space of dimension 2 (exo) / 3 (alone): ``z = z0 + N p``. We minimise the human's
energy (eq. 41 / 33, from eqs. 34-38) over ``p`` subject to the linear inequalities (43),
(44) for the biped alone, and, optionally, friction cones ``|I_x| <= mu I_y``.

Notes on the paper's text, decided here:

* Eq. (30) lists ``I_6^-`` and ``I_r1y^-`` twice; the unknowns that make 31 are I1^-..I5^-,
  I_r1^- (2), xdot^- (7), I4, I_r2 (2), xdot^+ (7), I1^+..I4^+, I6^+, I_r2^+ (2). We use those.
* Eq. (39) prints ``theta3^a = q5^- - q3^a`` and ``theta4^a = q3^+ - q4^a``; the superscripts
  are typos for ``a`` (the definition theta = D^T x of eq. 4 applied to xdot^a). We use D^T xdot^a.
* Eq. (35)/(38) as printed lose a bracket; the appendix (eq. 55) gives
  ``W = |I| (a^2 + b^2) / (2 |b - a|)`` for a sign change of the joint velocity from a to b.
* Brake impulses (I1^- and I4, I4^+ with the exoskeleton) cost the human nothing (eq. 40); I4 of
  the passive impact is a brake impulse and exists only with the exoskeleton.

Pointed feet (``ModelParams.feet``; §2.3: "in double-support for a biped with pointed feet it is
possible to apply torques only in the hip- and knee-joints of both legs"): the ankle impulses
I5^- and I6^+ are not unknowns and the equations that tie them to the COP, (22) and (29), are
dropped; the ground impulses act at the shins' end points. Everything else is the same: the three
sub-phases, (21), (23)-(28), the constraints (43)/(44), and the energy (33)/(41) without its ankle
terms. Unknowns and equations: 29 and 27 with the exoskeleton, 28 and 25 alone, so the solution
set keeps its dimension (2 / 3) and is minimised in the same way.

The energy is continuous but not smooth, and has local minima; the minimiser is a global grid
search over the feasible polytope followed by zooming and a local polish (see
:func:`solve_double_support`); tests compare it with a much denser independent search.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from scipy.optimize import linprog, minimize

from . import fastds
from .model import D_MATRIX, Array, Biped, Case

#: Constraint violation still called feasible (N*s, rad/s).
FEASIBILITY_TOL = 1e-9


class DSStatus(Enum):
    """Outcome of the double-support optimisation."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"  # constraints (43)/(44)/friction admit no impulses
    AT_SEARCH_BOUND = "at_search_bound"  # optimum lies on the artificial search box


@dataclass(frozen=True)
class DSBrakes:
    """Which knee brakes hold during the double support.

    The paper's exoskeleton (:meth:`of` ``Case.EXO``): knee 1 (the stance knee) locked through
    T^- (eq. 24, I1^- is the brake's), knee 2 locked by the brake at the passive impact (I4,
    eq. 26) and through T^+ (I4^+ is the brake's). The biped alone: none. Other combinations
    model a brake that is late (the simulated plant with an engagement delay): a knee that is not
    braked is free at the passive impact (no impulse) and the human's in T^+.
    """

    knee1_minus: bool
    knee2_impact: bool
    knee2_plus: bool
    #: knee 1 also held through the passive impact (a brake logic frees it only once its foot is
    #: seen unloaded; the plant then applies T^+ after the release)
    knee1_impact: bool = False

    @classmethod
    def of(cls, case: Case) -> DSBrakes:
        """The paper's brakes for ``case``."""
        on = case is Case.EXO
        return cls(on, on, on)


@dataclass(frozen=True)
class DSOptions:
    """Options of the double-support problem."""

    friction: float | None = None  # mu: add |I_x| <= mu I_y for every ground impulse
    max_speed: float = 40.0  # search box on every velocity unknown, rad/s or m/s
    max_impulse: float = 800.0  # search box on every impulse unknown, N*s or N*m*s
    knee_constraints_exo: bool = False  # also apply the applicable parts of (44) with the exo
    brakes: DSBrakes | None = None  # None: the paper's brakes of the case (DSBrakes.of)


def joint_energy(impulse: Array, before: Array, after: Array) -> Array:
    """Energy of an impulsive joint torque, eqs. (34)-(35)/(37)-(38) (appendix eq. 51, 55), J.

    ``impulse`` N*m*s, joint velocity ``before`` and ``after`` the jump rad/s; broadcasts.
    """
    impulse, before, after = np.broadcast_arrays(np.asarray(impulse, float), np.asarray(before, float),
                                                 np.asarray(after, float))
    same = before * after >= 0.0
    denom = np.abs(after - before)
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = np.abs(impulse) * (before**2 + after**2) / (2.0 * denom)
    out = np.where(same, np.abs(impulse * (before + after) / 2.0), cross)
    return np.asarray(np.where(np.isfinite(out), out, 0.0))


class Layout:
    """Index layout of the unknown vector z for one case.

    ``ankles=False`` (pointed feet): no ankle impulses I5^-, I6^+ among the unknowns.
    ``joints_minus`` / ``joints_plus`` are the 0-based joints (columns of D) of the impulses
    ``Im`` / ``Ip``, in order.
    """

    def __init__(self, case: Case, brakes: DSBrakes | None = None, ankles: bool = True) -> None:
        brakes = brakes or DSBrakes.of(case)
        self.ankles = ankles
        self.joints_minus = [0, 1, 2, 3, 4] if ankles else [0, 1, 2, 3]
        self.joints_plus = [0, 1, 2, 3, 5] if ankles else [0, 1, 2, 3]
        names: list[str] = [f"v_minus[{i}]" for i in range(7)]
        names += [f"I{j + 1}m" for j in self.joints_minus] + ["Ir1x_m", "Ir1y_m"]
        names += [f"v_plus[{i}]" for i in range(7)]
        if brakes.knee2_impact:
            names += ["I4_impact"]
        if brakes.knee1_impact:
            names += ["I1_impact"]
        names += ["Ir2x", "Ir2y"]
        names += [f"I{j + 1}p" for j in self.joints_plus] + ["Ir2x_p", "Ir2y_p"]
        self.names = names
        self.index = {n: i for i, n in enumerate(names)}
        self.size = len(names)
        self.vm = slice(0, 7)
        self.Im = [self.index[f"I{j + 1}m"] for j in self.joints_minus]
        self.Irm = [self.index["Ir1x_m"], self.index["Ir1y_m"]]
        s = self.index["v_plus[0]"]
        self.vp = slice(s, s + 7)
        self.I4 = self.index.get("I4_impact")
        self.I1 = self.index.get("I1_impact")
        self.Ir2 = [self.index["Ir2x"], self.index["Ir2y"]]
        self.Ip = [self.index[f"I{j + 1}p"] for j in self.joints_plus]
        self.Irp = [self.index["Ir2x_p"], self.index["Ir2y_p"]]
        self.velocity = list(range(0, 7)) + list(range(s, s + 7))


@dataclass
class DSResult:
    """Solution of the double support; velocities (7,), impulses in N*s / N*m*s, energies in J."""

    success: bool
    status: DSStatus
    message: str
    W_ds: float = float("nan")
    v_before: Array = field(default_factory=lambda: np.full(7, np.nan))
    v_minus: Array = field(default_factory=lambda: np.full(7, np.nan))
    v_plus: Array = field(default_factory=lambda: np.full(7, np.nan))
    v_after: Array = field(default_factory=lambda: np.full(7, np.nan))
    impulses_minus: Array = field(default_factory=lambda: np.full(6, np.nan))  # I1..I6 at T^- (I6 = 0;
    # I5 = 0 too with pointed feet)
    impulse_knee2_impact: float = 0.0  # I4 (brake) at the passive impact, exo only
    impulses_plus: Array = field(default_factory=lambda: np.full(6, np.nan))  # I1..I6 at T^+ (I5 = 0;
    # I6 = 0 too with pointed feet)
    ground_minus: Array = field(default_factory=lambda: np.full(2, np.nan))  # I_r1^- (x, y)
    ground_impact: Array = field(default_factory=lambda: np.full(2, np.nan))  # I_r2 (x, y)
    ground_plus: Array = field(default_factory=lambda: np.full(2, np.nan))  # I_r2^+ (x, y)
    energy_minus: Array = field(default_factory=lambda: np.zeros(6))  # per joint, human only
    energy_plus: Array = field(default_factory=lambda: np.zeros(6))
    friction_needed: tuple[float, float, float] = (float("nan"),) * 3  # per sub-phase
    free_params: Array = field(default_factory=lambda: np.zeros(0))
    z: Array = field(default_factory=lambda: np.zeros(0))
    evaluations: int = 0


def friction_ratio(ix: float, iy: float, tol: float = 1e-9) -> float:
    """|I_x| / I_y: the friction coefficient an impulse needs.

    A normal impulse below ``tol`` (N*s, numerically zero) with a tangential one above it needs an
    infinite coefficient; both below it need none.
    """
    if iy > tol:
        return abs(ix) / iy
    return 0.0 if abs(ix) <= tol else float("inf")


class DoubleSupportProblem:
    """The linear system (21)-(29), its null space, energy and constraints for one state."""

    def __init__(self, biped: Biped, x: Array, v_before: Array, v_after: Array,
                 options: DSOptions | None = None) -> None:
        self.biped = biped
        self.case = biped.case
        self.options = options or DSOptions()
        self.brakes = brakes = self.options.brakes or DSBrakes.of(biped.case)
        self.ankles = ankles = not biped.model.pointed_feet
        self.layout = L = Layout(biped.case, brakes, ankles)
        self.x = np.asarray(x, float)
        self.vb = np.asarray(v_before, float)
        self.va = np.asarray(v_after, float)
        foot = biped.model.foot
        A = biped.mass_matrix(self.x)
        J1 = biped.contact_jacobian(self.x, 1)
        J2 = biped.contact_jacobian(self.x, 2)
        D = D_MATRIX
        rows: list[Array] = []
        rhs: list[Array] = []
        self.equation_of_row: list[str] = []

        def add(block: Array, r: Array, label: str) -> None:
            block = np.atleast_2d(block)
            rows.append(block)
            rhs.append(np.atleast_1d(r))
            self.equation_of_row += [label] * block.shape[0]

        n = L.size
        E = np.zeros((7, n))  # (21)
        E[:, L.vm] = A
        E[:, L.Im] = -D[:, L.joints_minus]
        E[:, L.Irm] = -J1.T
        add(E, A @ self.vb, "21")
        if ankles:  # (22); with pointed feet there is no ankle impulse to tie to the COP
            e = np.zeros(n)
            e[L.Im[4]] = 1.0
            e[L.Irm[1]] = -foot.cop_end
            e[L.Irm[0]] = -foot.ankle_height
            add(e, np.zeros(1), "22")
        E = np.zeros((2, n))  # (23)
        E[:, L.vm] = J1
        add(E, np.zeros(2), "23")
        if brakes.knee1_minus:  # (24)
            e = np.zeros(n)
            e[L.vm] = D[:, 0]
            add(e, np.zeros(1), "24")
        E = np.zeros((7, n))  # (25)
        E[:, L.vp] = A
        E[:, L.vm] = -A
        if brakes.knee2_impact:
            assert L.I4 is not None
            E[:, L.I4] = -D[:, 3]
        if brakes.knee1_impact:
            assert L.I1 is not None
            E[:, L.I1] = -D[:, 0]
        E[:, L.Ir2] = -J2.T
        add(E, np.zeros(7), "25")
        if brakes.knee2_impact:  # (26)
            e = np.zeros(n)
            e[L.vp] = D[:, 3]
            add(e, np.zeros(1), "26")
        if brakes.knee1_impact:  # (26) for knee 1, still braked
            e = np.zeros(n)
            e[L.vp] = D[:, 0]
            add(e, np.zeros(1), "26'")
        E = np.zeros((2, n))  # (27)
        E[:, L.vp] = J2
        add(E, np.zeros(2), "27")
        E = np.zeros((7, n))  # (28)
        E[:, L.vp] = -A
        E[:, L.Ip] = -D[:, L.joints_plus]
        E[:, L.Irp] = -J2.T
        add(E, -A @ self.va, "28")
        if ankles:  # (29)
            e = np.zeros(n)
            e[L.Ip[4]] = 1.0
            e[L.Irp[1]] = foot.heel
            e[L.Irp[0]] = -foot.ankle_height
            add(e, np.zeros(1), "29")
        self.E = np.vstack(rows)
        self.f = np.concatenate(rhs)
        U, sv, Vt = np.linalg.svd(self.E)
        tol = sv.max() * max(self.E.shape) * np.finfo(float).eps
        rank = int((sv > tol).sum())
        self.rank = rank
        self.z0 = Vt[:rank].T @ ((U[:, :rank].T @ self.f) / sv[:rank])
        self.N = Vt[rank:].T  # (n, dof)
        self.dof = self.N.shape[1]
        self.consistency = float(np.abs(self.E @ self.z0 - self.f).max())
        # Linear maps z -> quantities
        self._build_functionals(J1, J2)

    # -- linear functionals -------------------------------------------------------------------
    def _build_functionals(self, J1: Array, J2: Array) -> None:
        L, n, D = self.layout, self.layout.size, D_MATRIX
        th_minus = np.zeros((6, n))
        th_minus[:, L.vm] = D.T
        th_plus = np.zeros((6, n))
        th_plus[:, L.vp] = D.T
        self.theta_b = D.T @ self.vb
        self.theta_a = D.T @ self.va
        Im = np.zeros((6, n))
        for k, idx in zip(L.joints_minus, L.Im, strict=True):
            Im[k, idx] = 1.0
        Ip = np.zeros((6, n))
        for k, idx in zip(L.joints_plus, L.Ip, strict=True):
            Ip[k, idx] = 1.0
        self.F_theta_minus, self.F_theta_plus, self.F_Im, self.F_Ip = th_minus, th_plus, Im, Ip
        # Joints whose impulses are the human's (0-based joint index).
        b = self.brakes
        self.human_minus = [j for j in L.joints_minus if not (j == 0 and b.knee1_minus)]
        self.human_plus = [j for j in L.joints_plus if not (j == 3 and b.knee2_plus)]
        # Inequalities G z <= g
        G: list[Array] = []
        gv: list[float] = []
        self.constraint_names: list[str] = []

        def le(row: Array, bound: float, name: str) -> None:
            G.append(row)
            gv.append(bound)
            self.constraint_names.append(name)

        def unit(i: int, s: float = 1.0) -> Array:
            r = np.zeros(n)
            r[i] = s
            return r

        le(unit(L.Irm[1], -1.0), 0.0, "I_r1y^- >= 0")
        r = np.zeros(n)
        r[L.vm] = J2[1]
        le(r, 0.0, "V_2y^- <= 0")
        le(unit(L.Ir2[1], -1.0), 0.0, "I_r2y >= 0")
        r = np.zeros(n)
        r[L.vp] = -J1[1]
        le(r, 0.0, "V_1y >= 0")
        le(unit(L.Irp[1], -1.0), 0.0, "I_r2y^+ >= 0")
        # (44) for the biped alone; with the paper's exoskeleton only on request (the paper states
        # it for the biped alone); with late brakes (plant) for every knee that is free.
        if b != DSBrakes.of(Case.EXO) or self.options.knee_constraints_exo:
            for name, F, j, locked in (("theta1^- >= 0", th_minus, 0, b.knee1_minus),
                                       ("theta4^- >= 0", th_minus, 3, False),
                                       ("theta1^+ >= 0", th_plus, 0, b.knee1_impact),
                                       ("theta4^+ >= 0", th_plus, 3, b.knee2_impact)):
                if not locked:  # a locked knee's rate is identically zero
                    le(-F[j], 0.0, name)
        mu = self.options.friction
        if mu is not None:
            for (ix, iy), label in ((L.Irm, "1"), (L.Ir2, "2"), (L.Irp, "3")):
                for s in (1.0, -1.0):
                    row = np.zeros(n)
                    row[ix] = s
                    row[iy] = -mu
                    le(row, 0.0, f"friction cone sub-phase {label}")
        self.G = np.array(G)
        self.g = np.array(gv)
        # search box on z
        cap = np.full(n, self.options.max_impulse)
        cap[L.velocity] = self.options.max_speed
        self.cap = cap

    # -- evaluation ---------------------------------------------------------------------------
    def z_of(self, p: Array) -> Array:
        """Unknowns for free parameters p (dof,) or (K, dof) -> (n,) or (K, n)."""
        return np.asarray(self.z0 + np.asarray(p) @ self.N.T)

    def energy_terms(self, z: Array) -> tuple[Array, Array]:
        """Per-joint human energies (minus, plus), each (..., 6), J."""
        zt = np.asarray(z)
        th_m = zt @ self.F_theta_minus.T
        th_p = zt @ self.F_theta_plus.T
        Im = zt @ self.F_Im.T
        Ip = zt @ self.F_Ip.T
        em = joint_energy(Im, self.theta_b, th_m)
        ep = joint_energy(Ip, th_p, self.theta_a)
        mask_m = np.zeros(6)
        mask_m[self.human_minus] = 1.0
        mask_p = np.zeros(6)
        mask_p[self.human_plus] = 1.0
        return em * mask_m, ep * mask_p

    def energy(self, z: Array) -> Array:
        """Human energy W_ds of eq. (33) (alone) or (41) (exo) for z (..., n), J."""
        em, ep = self.energy_terms(z)
        return np.asarray(em.sum(axis=-1) + ep.sum(axis=-1))

    def violation(self, z: Array) -> Array:
        """Largest constraint violation (<= 0 when feasible), including the search box."""
        zt = np.asarray(z)
        v1 = (zt @ self.G.T - self.g).max(axis=-1) if len(self.g) else np.zeros(zt.shape[:-1])
        v2 = (np.abs(zt) - self.cap).max(axis=-1)
        return np.asarray(np.maximum(v1, v2))

    def affine_terms(self) -> tuple[Array, Array, Array, Array, Array, Array]:
        """The human terms of the energy as affine maps of the free parameters p (see fastds).

        Returns (cI, BI, cb, Bb, ca, Ba): impulse ``cI + BI p``, joint rate before the jump
        ``cb + Bb p`` and after it ``ca + Ba p``, one row per human joint term (h,) / (h, dof).
        """
        z0, N = self.z0, self.N
        hm, hp = self.human_minus, self.human_plus
        zero = np.zeros((len(hm), self.dof))
        F_I = np.vstack([self.F_Im[hm], self.F_Ip[hp]])
        cI, BI = F_I @ z0, F_I @ N
        # before: constant theta^b at T^-, affine theta^+ at T^+; after: affine theta^-, constant theta^a
        cb = np.concatenate([self.theta_b[hm], self.F_theta_plus[hp] @ z0])
        Bb = np.vstack([zero, self.F_theta_plus[hp] @ N])
        ca = np.concatenate([self.F_theta_minus[hm] @ z0, self.theta_a[hp]])
        Ba = np.vstack([self.F_theta_minus[hm] @ N, np.zeros((len(hp), self.dof))])
        return cI, BI, cb, Bb, ca, Ba

    def polytope(self) -> tuple[Array, Array]:
        """Feasible set in p as (Gp, gp) with Gp p <= gp (constraints and search box)."""
        n = self.layout.size
        eye = np.eye(n)
        G = np.vstack([self.G, eye, -eye])
        g = np.concatenate([self.g, self.cap, self.cap])
        return G @ self.N, g - G @ self.z0


def solve_double_support(biped: Biped, x: Array, v_before: Array, v_after: Array,
                         options: DSOptions | None = None, warm: Array | None = None,
                         grid: int | None = None, zoom_rounds: int = 8) -> DSResult:
    """Minimise the human's double-support energy over the impulses satisfying (21)-(29).

    ``x`` configuration at T (7,), ``v_before`` = xdot^b, ``v_after`` = xdot^a in the same leg
    labelling (leg 2 in front, about to become the stance leg). ``warm`` are free parameters
    from a neighbouring solution, tried first. Returns a :class:`DSResult`.
    """
    prob = DoubleSupportProblem(biped, x, v_before, v_after, options)
    return minimise(prob, warm=warm, grid=grid, zoom_rounds=zoom_rounds)


def minimise(prob: DoubleSupportProblem, warm: Array | None = None, grid: int | None = None,
             zoom_rounds: int = 8) -> DSResult:
    """Global grid + zoom + polish minimisation of :meth:`DoubleSupportProblem.energy`."""
    d = prob.dof
    Gp, gp = prob.polytope()
    bounds = _bounds(Gp, gp)
    if bounds is None:
        return DSResult(False, DSStatus.INFEASIBLE,
                        "no impulses satisfy the double-support constraints "
                        f"({', '.join(sorted(set(prob.constraint_names)))})")
    lo, hi = bounds
    terms = prob.affine_terms()
    evals = 0

    def feval(P: Array) -> Array:
        nonlocal evals
        evals += len(P)
        return np.asarray(fastds.energy_points(np.ascontiguousarray(P, dtype=float), *terms, Gp, gp,
                                               FEASIBILITY_TOL))

    k = grid or (61 if d <= 2 else 23)
    axes = [np.linspace(lo[i], hi[i], k) for i in range(d)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
    if warm is not None and warm.shape == (d,):
        P = np.vstack([P, warm[None, :]])
    W = feval(P)
    if not np.isfinite(W).any():
        # feasible set thinner than the grid: use the LP's Chebyshev-like centre
        centre = _interior_point(Gp, gp)
        if centre is None:
            return DSResult(False, DSStatus.INFEASIBLE, "the feasible set of impulses is empty")
        P = centre[None, :]
        W = feval(P)
    order = np.argsort(W)
    starts: list[Array] = []
    for idx in order:
        if not np.isfinite(W[idx]):
            break
        cand = P[idx]
        if all(np.abs(cand - s).max() > 2 * (hi - lo).max() / k for s in starts):
            starts.append(cand)
        if len(starts) >= 4:
            break
    best_p, best_w = P[order[0]], W[order[0]]
    step = (hi - lo) / (k - 1)
    for s in starts:
        p, w = _zoom(feval, s, step, zoom_rounds, d)
        if w < best_w:
            best_p, best_w = p, w
    best_p, best_w = _polish(prob, terms, best_p, best_w, Gp, gp)
    z = prob.z_of(best_p)
    return _result(prob, best_p, z, evals, lo, hi)


def _zoom(f: Callable[[Array], Array], p: Array, step: Array, rounds: int, d: int) -> tuple[Array, float]:
    """Repeated local grids around the best point, shrinking by 3 each round."""
    best_p = p.copy()
    best_w = float(f(best_p[None, :])[0])
    span = step.copy()
    for _ in range(rounds):
        k = 9 if d <= 2 else 7
        axes = [np.linspace(best_p[i] - span[i], best_p[i] + span[i], k) for i in range(d)]
        P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
        W = f(P)
        j = int(np.argmin(W))
        if W[j] <= best_w:
            best_p, best_w = P[j], float(W[j])
        span = span / 3.0
    return best_p, best_w


def _polish(prob: DoubleSupportProblem, terms: tuple[Array, ...], p: Array, w: float, Gp: Array,
            gp: Array) -> tuple[Array, float]:
    """Local SLSQP from p on the (piecewise smooth) energy, with its analytic (sub)gradient; kept
    only if it improves and stays feasible."""
    cons = [{"type": "ineq", "fun": lambda q: gp - Gp @ q, "jac": lambda q: -Gp}]
    try:
        res = minimize(lambda q: fastds.energy_and_gradient(np.asarray(q, float), *terms), p, jac=True,
                       method="SLSQP", constraints=cons, options={"maxiter": 100, "ftol": 1e-12})
    except (ValueError, FloatingPointError):
        return p, w
    if res.x is not None and np.all(np.isfinite(res.x)):
        z = prob.z_of(res.x)
        wn = float(prob.energy(z))
        if prob.violation(z) <= FEASIBILITY_TOL and wn < w:
            return np.asarray(res.x), wn
    return p, w


@functools.lru_cache(maxsize=16)
def _combinations(m: int, d: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(m), d)), dtype=np.int64).reshape(-1, d)


def _bounds(Gp: Array, gp: Array) -> tuple[Array, Array] | None:
    """Bounding box of the feasible polytope in p; None when it is empty.

    Up to 4 free parameters by enumerating the vertices (compiled); otherwise, or when the
    enumeration finds no vertex (empty or degenerate set), by 2 dof linear programs.
    """
    m, d = Gp.shape
    if d <= 4:
        lo, hi, found = fastds.vertex_bounds(Gp, gp, _combinations(m, d), FEASIBILITY_TOL)
        if found:
            return np.asarray(lo), np.asarray(hi)
    lo = np.empty(d)
    hi = np.empty(d)
    for i in range(d):
        for sgn, arr in ((1.0, lo), (-1.0, hi)):
            c = np.zeros(d)
            c[i] = sgn
            res = linprog(c, A_ub=Gp, b_ub=gp, bounds=[(None, None)] * d, method="highs")
            if res.status != 0:
                return None
            arr[i] = res.x[i]
    return lo, hi


def _interior_point(Gp: Array, gp: Array) -> Array | None:
    d = Gp.shape[1]
    norms = np.linalg.norm(Gp, axis=1)
    c = np.zeros(d + 1)
    c[-1] = -1.0
    A = np.hstack([Gp, norms[:, None]])
    res = linprog(c, A_ub=A, b_ub=gp, bounds=[(None, None)] * d + [(0, None)], method="highs")
    if res.status != 0:
        return None
    return np.asarray(res.x[:d])


def _result(prob: DoubleSupportProblem, p: Array, z: Array, evals: int, lo: Array, hi: Array) -> DSResult:
    L = prob.layout
    em, ep = prob.energy_terms(z)
    Im = np.zeros(6)
    Im[L.joints_minus] = z[L.Im]
    Ip = np.zeros(6)
    Ip[L.joints_plus] = z[L.Ip]  # the ankle entries stay exactly 0 with pointed feet
    gm, gi, gpl = z[L.Irm], z[L.Ir2], z[L.Irp]
    at_box = np.flatnonzero(np.abs(z) > prob.cap * 0.999)
    near_box = bool(at_box.size)
    status = DSStatus.AT_SEARCH_BOUND if near_box else DSStatus.OPTIMAL
    if near_box:
        which = ", ".join(f"{L.names[i]} = {z[i]:.4g}" for i in at_box)
        msg = (f"the double-support energy keeps decreasing up to the search box ({which}): no interior "
               "optimum within DSOptions.max_speed / max_impulse")
    else:
        msg = "minimum of the human's double-support energy found"
    return DSResult(
        success=not near_box, status=status, message=msg, W_ds=float(em.sum() + ep.sum()),
        v_before=prob.vb.copy(), v_minus=z[L.vm].copy(), v_plus=z[L.vp].copy(), v_after=prob.va.copy(),
        impulses_minus=Im, impulse_knee2_impact=float(z[L.I4]) if L.I4 is not None else 0.0,
        impulses_plus=Ip, ground_minus=gm.copy(), ground_impact=gi.copy(), ground_plus=gpl.copy(),
        energy_minus=em, energy_plus=ep,
        friction_needed=(friction_ratio(gm[0], gm[1]), friction_ratio(gi[0], gi[1]),
                         friction_ratio(gpl[0], gpl[1])),
        free_params=np.asarray(p, float), z=np.asarray(z, float), evaluations=evals)
