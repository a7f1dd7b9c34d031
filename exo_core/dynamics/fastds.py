"""Compiled kernels of the double-support minimisation (numba): energy, its gradient, the bounds,
and the exact local minimiser (:func:`local_min`).

The double-support unknowns are ``z = z0 + N p`` with ``p`` the free parameters (dof,) of the
linear system (21)-(29). Every human joint term of eq. (33)/(41) is ``joint_energy(I, b, a)`` of
three affine functions of ``p``: the impulse ``I = cI + BI p``, the joint rate before the jump
``b = cb + Bb p`` and after it ``a = ca + Ba p`` (one of b, a is a constant of the step).
:class:`exo_core.dynamics.double_support.DoubleSupportProblem` builds those maps (``affine_terms``); a test
checks these kernels against its NumPy ``energy`` and against finite differences.

Why compiled: the global search evaluates ~10^4 grid points per double support, and the local
minimiser's active-set iterations are scalar loops over a few hyperplanes (7-30 us per descent);
in NumPy a single-point evaluation costs ~40 us of interpreter overhead for ~0.3 us of arithmetic.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from exo_core.dynamics.fastflow import gauss_solve
from exo_core.model.biped import Array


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
    """Compile (or load from cache) the kernels the double-support minimisation calls: these, and
    :func:`local_min` and :func:`edge_bounds` below (``exo_core.kernels``)."""
    for d in (2, 3):
        z = np.zeros((1, d))
        v = np.zeros(1)
        B = np.zeros((1, d))
        box = np.vstack([np.eye(d), -np.eye(d)])
        energy_points(z, v, B, v, B, v, B, B, v, 1e-9)
        energy_and_gradient(z[0], v, B, v, B, v, B)
        vertex_bounds(box, np.ones(2 * d), np.zeros((1, d), np.int64), 1e-9)
        local_min(z[0], v, B, v, B, v, B, box, np.ones(2 * d), np.zeros(0, np.int64), 1e-9, 5)
        edge_bounds(box, np.ones(2 * d), 1e-9)


# -- exact local minimisation (active set on the kinks and the constraints) -------------------------
#: status codes of :func:`local_min`
LOCAL_KKT = 0  # first- and second-order local-optimality conditions hold (a certified local minimum)
LOCAL_ITERATIONS = 1  # iteration limit (degenerate cycling): a descent point, not certified
LOCAL_INFEASIBLE = 2  # the start (projected on the start face) is not feasible


@njit(cache=True)
def _rate_factor(b: float, a: float) -> tuple[float, float, float, float, float, float]:
    """``joint_energy(I, b, a) = |I| g(b, a)``: g and its partial derivatives (g_b, g_a, g_bb, g_ab, g_aa).

    Same sign (b a >= 0): g = |b + a| / 2. Sign change: g = (a^2 + b^2) / (2 |a - b|), whose Hessian is
    (2 / |a - b|^3) [[a^2, -a b], [-a b, b^2]] in (b, a). At a = 0 (or b = 0) the two pieces meet with
    equal value and equal first derivatives (g is C^1): the only kinks of the energy are I = 0.
    """
    if b * a >= 0.0:
        s = b + a
        sg = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
        return 0.5 * abs(s), 0.5 * sg, 0.5 * sg, 0.0, 0.0, 0.0
    u = a - b
    d = abs(u)
    rho = 1.0 if u > 0.0 else -1.0
    n2 = a * a + b * b
    d2 = d * d
    d3 = d2 * d
    return (n2 / (2.0 * d), b / d + n2 * rho / (2.0 * d2), a / d - n2 * rho / (2.0 * d2),
            2.0 * a * a / d3, -2.0 * a * b / d3, 2.0 * b * b / d3)


@njit(cache=True)
def _piece(p: Array, cI: Array, BI: Array, cb: Array, Bb: Array, ca: Array, Ba: Array,
           onface: NDArray[np.bool_], side: Array, grad: Array, H: Array) -> tuple[float, float]:
    """Energy of the smooth piece at p: the terms off the face (``onface`` False) with |I_t| taken as
    ``side[t] I_t``; fills its gradient and Hessian. Returns (value, gradient scale): the scale is the
    sum of the magnitudes of the terms' gradients (for relative tolerances)."""
    d = p.shape[0]
    h = cI.shape[0]
    for j in range(d):
        grad[j] = 0.0
        for k in range(d):
            H[j, k] = 0.0
    f = 0.0
    scale = 0.0
    q = np.empty(d)
    for t in range(h):
        if onface[t]:
            continue
        imp, b, a = _affine(t, p, cI, BI, cb, Bb, ca, Ba)
        g, gb, ga, gbb, gab, gaa = _rate_factor(b, a)
        s = side[t]
        f += s * imp * g
        for j in range(d):
            q[j] = gb * Bb[t, j] + ga * Ba[t, j]
        for j in range(d):
            gj = s * (g * BI[t, j] + imp * q[j])
            grad[j] += gj
            scale += abs(gj)
            for k in range(d):
                cross = Ba[t, j] * Bb[t, k] + Bb[t, j] * Ba[t, k]
                H[j, k] += s * (BI[t, j] * q[k] + q[j] * BI[t, k]
                                + imp * (gbb * Bb[t, j] * Bb[t, k] + gab * cross + gaa * Ba[t, j] * Ba[t, k]))
    return f, scale


@njit(cache=True)
def _true_energy(p: Array, cI: Array, BI: Array, cb: Array, Bb: Array, ca: Array, Ba: Array) -> float:
    w = 0.0
    for t in range(cI.shape[0]):
        imp, b, a = _affine(t, p, cI, BI, cb, Bb, ca, Ba)
        g = _rate_factor(b, a)[0]
        w += abs(imp) * g
    return w


@njit(cache=True)
def _face_basis(A: Array, k: int, d: int, Q: Array, Z: Array) -> int:
    """Orthonormal rows Q (k, d) spanning the first k rows of A, and an orthonormal basis Z (d, r) of
    their null space; returns r = d - rank (rows found dependent are dropped: returns -1)."""
    for i in range(k):
        for j in range(d):
            Q[i, j] = A[i, j]
        for i2 in range(i):
            dot = 0.0
            for j in range(d):
                dot += Q[i, j] * Q[i2, j]
            for j in range(d):
                Q[i, j] -= dot * Q[i2, j]
        nrm = 0.0
        for j in range(d):
            nrm += Q[i, j] * Q[i, j]
        nrm = math.sqrt(nrm)
        if nrm <= 1e-10:
            return -1
        for j in range(d):
            Q[i, j] /= nrm
    r = 0
    v = np.empty(d)
    for e in range(d):
        if r == d - k:
            break
        for j in range(d):
            v[j] = 1.0 if j == e else 0.0
        for i in range(k):
            dot = Q[i, e]
            for j in range(d):
                v[j] -= dot * Q[i, j]
        for c in range(r):
            dot = 0.0
            for j in range(d):
                dot += v[j] * Z[j, c]
            for j in range(d):
                v[j] -= dot * Z[j, c]
        nrm = 0.0
        for j in range(d):
            nrm += v[j] * v[j]
        nrm = math.sqrt(nrm)
        if nrm > 1e-6:
            for j in range(d):
                Z[j, r] = v[j] / nrm
            r += 1
    return r


@njit(cache=True)
def _cholesky_solve(H: Array, g: Array, r: int, out: Array) -> bool:
    """out = -H^{-1} g for the r x r leading block of H by Cholesky; False if not positive definite."""
    L = np.zeros((r, r))
    for i in range(r):
        for j in range(i + 1):
            acc = H[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if acc <= 0.0:
                    return False
                L[i, i] = math.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    y = np.empty(r)
    for i in range(r):
        acc = -g[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(r - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, r):
            acc -= L[k, i] * out[k]
        out[i] = acc / L[i, i]
    return True


@njit(cache=True)
def local_min(p0: Array, cI: Array, BI: Array, cb: Array, Bb: Array, ca: Array, Ba: Array, Gp: Array,
              gp: Array, active0: NDArray[np.int64], tol: float, max_iter: int
              ) -> tuple[Array, float, int, NDArray[Any], Array, int]:
    """Exact local minimum of the double-support energy over ``Gp p <= gp``, by descent from p0.

    The energy is a sum of ``|I_t| g_t`` (see :func:`_rate_factor`) with I_t affine in p: smooth
    except on the hyperplanes I_t = 0 (the *kinks*), where it grows like |I_t| g_t. A local minimum
    therefore lies on a *face*: the intersection of some kink hyperplanes and some active
    constraints (a vertex when there are d of them), and it is a stationary point of the smooth
    energy restricted to that face. This is an active-set method on those hyperplanes (index k < m:
    constraint row k; k = m + t: kink t): Newton steps on the current face (the kinks on the face
    contribute nothing there), stopping at a hyperplane it reaches (added to the face), and at a
    stationary point the multipliers ``grad + sum_k lambda_k n_k = 0`` of the face's hyperplanes:
    a constraint needs lambda_k >= 0, a kink |lambda_t| <= g_t (its subgradient); the most
    violated one leaves the face (Bland's rule among ties). The end point satisfies the first-order
    conditions (every direction is non-descending to first order) and the second-order condition
    on the face (positive semi-definite reduced Hessian): status LOCAL_KKT.

    ``active0`` (k0,) hyperplanes of the start face (a warm start; p0 is projected onto it), ``tol``
    the feasibility tolerance. Returns (p, energy, status, face (d,) padded with -1, multipliers (d,),
    iterations).
    """
    d = p0.shape[0]
    m = Gp.shape[0]
    h = cI.shape[0]
    nh = m + h
    p = p0.copy()
    inW = np.zeros(nh, dtype=np.bool_)
    onface = np.zeros(h, dtype=np.bool_)
    W = np.full(d, -1, dtype=np.int64)
    nW = 0
    A = np.zeros((d, d))
    cvec = np.zeros(d)
    for i in range(active0.shape[0]):
        k = active0[i]
        if k < 0 or k >= nh or inW[k] or nW == d:
            continue
        W[nW] = k
        inW[k] = True
        if k >= m:
            onface[k - m] = True
        nW += 1
    Q = np.zeros((d, d))
    Z = np.zeros((d, d))
    lam = np.zeros(d)

    def normal(k: int, out: Array) -> float:  # row of hyperplane k, returns its level c (n . p = c)
        if k < m:
            for j in range(d):
                out[j] = Gp[k, j]
            return gp[k]
        for j in range(d):
            out[j] = BI[k - m, j]
        return -cI[k - m]

    nrm = np.empty(d)
    # project p0 onto the start face (least squares), drop dependent rows
    if nW:
        for i in range(nW):
            cvec[i] = normal(W[i], nrm)
            for j in range(d):
                A[i, j] = nrm[j]
        if _face_basis(A, nW, d, Q, Z) < 0:
            for i in range(nW):
                inW[W[i]] = False
                if W[i] >= m:
                    onface[W[i] - m] = False
                W[i] = -1
            nW = 0
        else:
            M = np.zeros((nW, nW))
            off = np.zeros(nW)
            for i in range(nW):
                acc = -cvec[i]
                for j in range(d):
                    acc += A[i, j] * p[j]
                off[i] = acc
                for i2 in range(nW):
                    acc3 = 0.0
                    for j in range(d):
                        acc3 += A[i, j] * A[i2, j]
                    M[i, i2] = acc3
            y = np.zeros(nW)
            if gauss_solve(M, off, y, 1e-300):
                for j in range(d):
                    for i in range(nW):
                        p[j] -= A[i, j] * y[i]
    for k in range(m):
        acc = -gp[k]
        for j in range(d):
            acc += Gp[k, j] * p[j]
        if acc > tol * (1.0 + abs(gp[k])):
            return p, np.inf, LOCAL_INFEASIBLE, W, lam, 0
    side = np.ones(h)
    for t in range(h):
        imp = cI[t]
        for j in range(d):
            imp += BI[t, j] * p[j]
        side[t] = -1.0 if imp < 0.0 else 1.0
    grad = np.zeros(d)
    H = np.zeros((d, d))
    gz = np.zeros(d)
    Hz = np.zeros((d, d))
    du = np.zeros(d)
    direc = np.zeros(d)
    trial = np.zeros(d)
    g2 = np.zeros(d)
    H2 = np.zeros((d, d))
    released = -1
    it = 0
    while it < max_iter:
        it += 1
        for i in range(nW):
            normal(W[i], nrm)
            for j in range(d):
                A[i, j] = nrm[j]
        r = _face_basis(A, nW, d, Q, Z)
        if r < 0:  # cannot happen with the ratio test's threshold; a safeguard
            return p, _true_energy(p, cI, BI, cb, Bb, ca, Ba), LOCAL_ITERATIONS, W, lam, it
        f, gscale = _piece(p, cI, BI, cb, Bb, ca, Ba, onface, side, grad, H)
        gtol = 1e-11 * (gscale + 1e-12)
        stationary = True
        if r > 0:
            gn = 0.0
            for c in range(r):
                acc = 0.0
                for j in range(d):
                    acc += Z[j, c] * grad[j]
                gz[c] = acc
                gn = max(gn, abs(acc))
                for c2 in range(r):
                    acc2 = 0.0
                    for j in range(d):
                        for j2 in range(d):
                            acc2 += Z[j, c] * H[j, j2] * Z[j2, c2]
                    Hz[c, c2] = acc2
            stationary = gn <= gtol
        if not stationary:
            # Newton on the face (Levenberg shift while the reduced Hessian is not positive definite)
            hmax = 0.0
            for c in range(r):
                hmax = max(hmax, abs(Hz[c, c]))
            shift = 0.0
            for _ in range(60):
                for c in range(r):
                    Hz[c, c] += shift
                ok = _cholesky_solve(Hz, gz, r, du)
                for c in range(r):
                    Hz[c, c] -= shift
                if ok:
                    break
                shift = max(2.0 * shift * 5.0, 1e-10 * (hmax + 1e-12))
            slope = 0.0
            for c in range(r):
                slope += gz[c] * du[c]
            for j in range(d):
                acc = 0.0
                for c in range(r):
                    acc += Z[j, c] * du[c]
                direc[j] = acc
            wrong_way = False
            if released >= 0:  # the step must leave the hyperplane just released on its descent side
                rn = 0.0
                normal(released, nrm)
                for j in range(d):
                    rn += nrm[j] * direc[j]
                if released < m:
                    wrong_way = rn >= 0.0
                else:
                    wrong_way = side[released - m] * rn <= 0.0
            if slope >= 0.0 or not ok or wrong_way:  # projected steepest descent
                slope = 0.0
                for j in range(d):
                    acc = 0.0
                    for c in range(r):
                        acc -= Z[j, c] * gz[c]
                    direc[j] = acc
                    slope -= acc * acc
                curv = 0.0
                for j in range(d):
                    for j2 in range(d):
                        curv += direc[j] * H[j, j2] * direc[j2]
                step0 = -slope / curv if curv > 0.0 else 1.0
                for j in range(d):
                    direc[j] *= step0
                slope *= step0
            released = -1
            # ratio test: constraints off the face, kinks off the face (the piece's boundary)
            amax = 1.0
            blk = -1
            dn = 0.0
            for j in range(d):
                dn += direc[j] * direc[j]
            dn = math.sqrt(dn)
            for k in range(m):
                if inW[k]:
                    continue
                rate = 0.0
                lhs = 0.0
                rn = 0.0
                for j in range(d):
                    rate += Gp[k, j] * direc[j]
                    lhs += Gp[k, j] * p[j]
                    rn += Gp[k, j] * Gp[k, j]
                if rate > 1e-9 * math.sqrt(rn) * dn:  # rows (numerically) parallel to the step never block
                    slack = max(gp[k] - lhs, 0.0)
                    a_k = slack / rate
                    if a_k < amax:
                        amax = a_k
                        blk = k
            for t in range(h):
                if onface[t]:
                    continue
                rate = 0.0
                imp = cI[t]
                for j in range(d):
                    rate += BI[t, j] * direc[j]
                    imp += BI[t, j] * p[j]
                rn = 0.0
                for j in range(d):
                    rn += BI[t, j] * BI[t, j]
                if side[t] * rate < -1e-9 * math.sqrt(rn) * dn:
                    a_t = max(side[t] * imp, 0.0) / (-side[t] * rate)
                    if a_t < amax:
                        amax = a_t
                        blk = m + t
            alpha = amax
            accepted = False
            for _ in range(60):
                for j in range(d):
                    trial[j] = p[j] + alpha * direc[j]
                ft, _ = _piece(trial, cI, BI, cb, Bb, ca, Ba, onface, side, g2, H2)
                if ft <= f + 1e-4 * alpha * slope or alpha * abs(slope) <= 1e-15 * (abs(f) + 1e-300):
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                stationary = True  # no decrease possible along the face at working precision
            else:
                for j in range(d):
                    p[j] = trial[j]
                if blk >= 0 and alpha == amax and nW < d:
                    W[nW] = blk
                    nW += 1
                    inW[blk] = True
                    if blk >= m:
                        onface[blk - m] = True
                    continue
                step = 0.0
                pn = 0.0
                for j in range(d):
                    step = max(step, abs(alpha * direc[j]))
                    pn = max(pn, abs(p[j]))
                if step > 1e-14 * (1.0 + pn):
                    continue
                stationary = True
        # stationary on the face: the multipliers of its hyperplanes
        f, gscale = _piece(p, cI, BI, cb, Bb, ca, Ba, onface, side, grad, H)
        worst = 0.0
        leave = -1
        if nW:
            M = np.zeros((nW, nW))
            rhs = np.zeros(nW)
            for i in range(nW):
                acc = 0.0
                for j in range(d):
                    acc -= A[i, j] * grad[j]
                rhs[i] = acc
                for i2 in range(nW):
                    acc3 = 0.0
                    for j in range(d):
                        acc3 += A[i, j] * A[i2, j]
                    M[i, i2] = acc3
            y = np.zeros(nW)
            if not gauss_solve(M, rhs, y, 1e-300):
                return p, _true_energy(p, cI, BI, cb, Bb, ca, Ba), LOCAL_ITERATIONS, W, lam, it
            for i in range(nW):
                lam[i] = y[i]
            order = np.argsort(W[:nW])
            for oi in range(nW):
                i = order[oi]
                k = W[i]
                an = 0.0
                for j in range(d):
                    an += A[i, j] * A[i, j]
                an = math.sqrt(an)
                ltol = 1e-9 * (gscale + 1e-12) / an
                if k < m:
                    viol = -y[i] - ltol
                else:
                    t = k - m
                    imp, b, a = _affine(t, p, cI, BI, cb, Bb, ca, Ba)
                    viol = abs(y[i]) - _rate_factor(b, a)[0] - ltol
                if viol > 0.0 and viol * an > worst:
                    worst = viol * an
                    leave = i
        if leave < 0:
            # first-order conditions hold; second order on the face
            if r > 0:
                for c in range(r):
                    for c2 in range(r):
                        acc2 = 0.0
                        for j in range(d):
                            for j2 in range(d):
                                acc2 += Z[j, c] * H[j, j2] * Z[j2, c2]
                        Hz[c, c2] = acc2
                hmax = 0.0
                for c in range(r):
                    hmax = max(hmax, abs(Hz[c, c]))
                for c in range(r):
                    Hz[c, c] += 1e-9 * (hmax + 1e-12)
                for c in range(r):
                    gz[c] = 0.0
                if not _cholesky_solve(Hz, gz, r, du):
                    return p, _true_energy(p, cI, BI, cb, Bb, ca, Ba), LOCAL_ITERATIONS, W, lam, it
            return p, _true_energy(p, cI, BI, cb, Bb, ca, Ba), LOCAL_KKT, W, lam, it
        k = W[leave]
        if k >= m:
            t = k - m
            onface[t] = False
            side[t] = 1.0 if lam[leave] > 0.0 else -1.0
        inW[k] = False
        for i in range(leave, nW - 1):
            W[i] = W[i + 1]
        W[nW - 1] = -1
        nW -= 1
        released = k
    return p, _true_energy(p, cI, BI, cb, Bb, ca, Ba), LOCAL_ITERATIONS, W, lam, it


@njit(cache=True)
def _clip_line(Gp: Array, gp: Array, x0: Array, u: Array, skip_a: int, skip_b: int, tol: float,
               lo: Array, hi: Array) -> int:
    """Clip the line x0 + s u by every row of ``Gp p <= gp`` (rows skip_a, skip_b hold on the line);
    widen (lo, hi) by the segment's end points. Returns 1 when the segment is not empty, else 0."""
    m, d = Gp.shape
    s_lo = -np.inf
    s_hi = np.inf
    un = 0.0
    for j in range(d):
        un += u[j] * u[j]
    un = math.sqrt(un)
    for k in range(m):
        if k == skip_a or k == skip_b:
            continue
        rate = 0.0
        lhs = 0.0
        rn = 0.0
        for j in range(d):
            rate += Gp[k, j] * u[j]
            lhs += Gp[k, j] * x0[j]
            rn += Gp[k, j] * Gp[k, j]
        slack = gp[k] - lhs
        if abs(rate) <= 1e-12 * math.sqrt(rn) * un:  # parallel: all of the line or none of it
            if slack < -tol * (1.0 + abs(gp[k])):
                return 0
            continue
        s = slack / rate
        if rate > 0.0:
            if s < s_hi:
                s_hi = s
        elif s > s_lo:
            s_lo = s
        if s_lo > s_hi and (s_lo - s_hi) * un > tol * (1.0 + abs(gp[k])):
            return 0
    if not (math.isfinite(s_lo) and math.isfinite(s_hi)):
        return 0  # an unbounded edge: the caller's polytope is bounded, so numerically degenerate
    for e in range(2):
        s = s_lo if e == 0 else s_hi
        for j in range(d):
            x = x0[j] + s * u[j]
            if x < lo[j]:
                lo[j] = x
            if x > hi[j]:
                hi[j] = x
    return 1


@njit(cache=True)
def edge_bounds(Gp: Array, gp: Array, tol: float) -> tuple[Array, Array, int]:
    """Bounding box (lo, hi) of the bounded polytope ``Gp p <= gp`` (m, d), d = 2 or 3, from its edges.

    The same box as :func:`vertex_bounds` (every vertex is an end of an edge) in O(m^d) instead of
    O(m^(d+1)) work: each line through d - 1 of the rows (a row for d = 2, a pair of rows for d = 3)
    is clipped by all the rows; the non-empty segments are the polytope's edges. Returns the number
    of edges found (0: empty or degenerate, the caller falls back to linear programs).
    """
    m, d = Gp.shape
    lo = np.full(d, np.inf)
    hi = np.full(d, -np.inf)
    found = 0
    x0 = np.zeros(d)
    u = np.zeros(d)
    if d == 2:
        for i in range(m):
            a, b = Gp[i, 0], Gp[i, 1]
            nn = a * a + b * b
            if nn <= 0.0:
                continue
            x0[0], x0[1] = a * gp[i] / nn, b * gp[i] / nn
            u[0], u[1] = -b, a
            found += _clip_line(Gp, gp, x0, u, i, i, tol, lo, hi)
        return lo, hi, found
    for i in range(m):
        for k in range(i + 1, m):
            # u = n_i x n_k; x0 in span(n_i, n_k) on both planes
            u[0] = Gp[i, 1] * Gp[k, 2] - Gp[i, 2] * Gp[k, 1]
            u[1] = Gp[i, 2] * Gp[k, 0] - Gp[i, 0] * Gp[k, 2]
            u[2] = Gp[i, 0] * Gp[k, 1] - Gp[i, 1] * Gp[k, 0]
            aa = Gp[i, 0] * Gp[i, 0] + Gp[i, 1] * Gp[i, 1] + Gp[i, 2] * Gp[i, 2]
            bb = Gp[k, 0] * Gp[k, 0] + Gp[k, 1] * Gp[k, 1] + Gp[k, 2] * Gp[k, 2]
            ab = Gp[i, 0] * Gp[k, 0] + Gp[i, 1] * Gp[k, 1] + Gp[i, 2] * Gp[k, 2]
            det = aa * bb - ab * ab
            if det <= 1e-12 * aa * bb:  # (nearly) parallel planes: no edge
                continue
            al = (gp[i] * bb - gp[k] * ab) / det
            be = (gp[k] * aa - gp[i] * ab) / det
            for j in range(3):
                x0[j] = al * Gp[i, j] + be * Gp[k, j]
            found += _clip_line(Gp, gp, x0, u, i, k, tol, lo, hi)
    return lo, hi, found
