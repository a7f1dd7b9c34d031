"""Compiled kernels of the double-support minimisation (numba): energy, its gradient, the bounds.

The double-support unknowns are ``z = z0 + N p`` with ``p`` the free parameters (dof,) of the
linear system (21)-(29). Every human joint term of eq. (33)/(41) is ``joint_energy(I, b, a)`` of
three affine functions of ``p``: the impulse ``I = cI + BI p``, the joint rate before the jump
``b = cb + Bb p`` and after it ``a = ca + Ba p`` (one of b, a is a constant of the step).
:class:`exo_core.double_support.DoubleSupportProblem` builds those maps (``affine_terms``); a test
checks these kernels against its NumPy ``energy`` and against finite differences.

Why compiled: the minimiser evaluates ~10^4 grid points and a local polish per double support;
in NumPy a single-point evaluation costs ~40 us of interpreter overhead for ~0.3 us of arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .fastflow import gauss_solve
from .model import Array


@njit(cache=True)
def _term(imp: float, b: float, a: float) -> tuple[float, float, float, float]:
    """joint_energy(I, b, a) (eqs. 34-38) and its partial derivatives (dimp, db, da)."""
    if b * a >= 0.0:
        v = imp * (b + a) / 2.0
        s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        return abs(v), s * (b + a) / 2.0, s * imp / 2.0, s * imp / 2.0
    d = abs(a - b)
    n2 = b * b + a * a
    sa = 1.0 if a > b else -1.0
    sI = 1.0 if imp > 0.0 else (-1.0 if imp < 0.0 else 0.0)
    aI = abs(imp)
    e = aI * n2 / (2.0 * d)
    de_da = aI * (a / d - n2 * sa / (2.0 * d * d))
    de_db = aI * (b / d + n2 * sa / (2.0 * d * d))
    return e, sI * n2 / (2.0 * d), de_db, de_da


@njit(cache=True)
def _affine(t: int, p: Array, cI: Array, BI: Array, cb: Array, Bb: Array, ca: Array, Ba: Array
            ) -> tuple[float, float, float]:
    """(impulse, rate before, rate after) of human term t at free parameters p."""
    imp = cI[t]
    b = cb[t]
    a = ca[t]
    for j in range(p.shape[0]):
        imp += BI[t, j] * p[j]
        b += Bb[t, j] * p[j]
        a += Ba[t, j] * p[j]
    return imp, b, a


@njit(cache=True)
def energy_points(P: Array, cI: Array, BI: Array, cb: Array, Bb: Array, ca: Array, Ba: Array,
                  Gp: Array, gp: Array, tol: float) -> Array:
    """Human energy (J) at each row of P (K, dof); inf where ``Gp p <= gp + tol`` fails."""
    K, d = P.shape
    m = Gp.shape[0]
    h = cI.shape[0]
    out = np.empty(K)
    for k in range(K):
        feasible = True
        for r in range(m):
            acc = -gp[r]
            for j in range(d):
                acc += Gp[r, j] * P[k, j]
            if acc > tol:
                feasible = False
                break
        if not feasible:
            out[k] = np.inf
            continue
        w = 0.0
        for t in range(h):
            imp, b, a = _affine(t, P[k], cI, BI, cb, Bb, ca, Ba)
            e, _, _, _ = _term(imp, b, a)
            if math.isfinite(e):
                w += e
        out[k] = w
    return out


@njit(cache=True)
def energy_and_gradient(p: Array, cI: Array, BI: Array, cb: Array, Bb: Array, ca: Array,
                        Ba: Array) -> tuple[float, Array]:
    """Human energy (J) at p (dof,) and its gradient (dof,) (a subgradient on the kinks)."""
    d = p.shape[0]
    h = cI.shape[0]
    grad = np.zeros(d)
    w = 0.0
    for t in range(h):
        imp, b, a = _affine(t, p, cI, BI, cb, Bb, ca, Ba)
        e, dimp, db, da = _term(imp, b, a)
        if not math.isfinite(e):
            continue
        w += e
        for j in range(d):
            grad[j] += dimp * BI[t, j] + db * Bb[t, j] + da * Ba[t, j]
    return w, grad


@njit(cache=True)
def vertex_bounds(Gp: Array, gp: Array, combos: Array, tol: float) -> tuple[Array, Array, int]:
    """Bounding box (lo, hi) of the polytope ``Gp p <= gp`` (m, d) by enumerating its vertices.

    ``combos`` (C, d) lists the d-subsets of constraint rows to intersect; returns the number of
    feasible vertices found (0: empty or degenerate polytope, the caller falls back to an LP).
    """
    m, d = Gp.shape
    lo = np.full(d, np.inf)
    hi = np.full(d, -np.inf)
    A = np.empty((d, d))
    x = np.empty(d)
    rhs = np.empty(d)
    found = 0
    for c in range(combos.shape[0]):
        for i in range(d):
            r = combos[c, i]
            for j in range(d):
                A[i, j] = Gp[r, j]
            rhs[i] = gp[r]
        if not gauss_solve(A, rhs, x, 1e-12):  # a (near-)singular subset: no vertex
            continue
        ok = True
        for r in range(m):
            acc = -gp[r]
            for j in range(d):
                acc += Gp[r, j] * x[j]
            if acc > tol * (1.0 + abs(gp[r])):
                ok = False
                break
        if not ok:
            continue
        found += 1
        for j in range(d):
            if x[j] < lo[j]:
                lo[j] = x[j]
            if x[j] > hi[j]:
                hi[j] = x[j]
    return lo, hi, found


def warmup() -> None:
    """Compile (or load from cache) the kernels."""
    for d in (2, 3):
        z = np.zeros((1, d))
        v = np.zeros(1)
        B = np.zeros((1, d))
        energy_points(z, v, B, v, B, v, B, B, v, 1e-9)
        energy_and_gradient(z[0], v, B, v, B, v, B)
        vertex_bounds(np.vstack([np.eye(d), -np.eye(d)]), np.ones(2 * d), np.zeros((1, d), np.int64), 1e-9)
