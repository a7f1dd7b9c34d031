"""Compiled single-support flow: the hot path of the gait solver (numba, fixed-step RK4).

Same equations as :meth:`exo_core.dynamics.single_support.StanceDynamics.rhs` (closed-form planar-chain
dynamics ``M_ij = mu_ij cos(p_i - p_j) + I_i``, COP law, ankle torque folded into the left-hand
side), written as scalar loops so numba compiles them to machine code. A test checks this
against the numpy implementation integrated by scipy's DOP853 at tight tolerances.

Why numba (README, "Dependencies"): one gait solution needs ~10-30 shooting integrations of a
stiff-free 10-state ODE; in numpy each right-hand side costs ~35 us of interpreter overhead for
~1 us of arithmetic. Compiling the whole integrator removes that overhead without C sources or a
build step; ``cache=True`` keeps the compiled code between runs.

Pointed feet (``ModelParams.feet``): the kernels take the zero foot (heel = cop_end = ly = 0,
``ModelParams.contact_foot``). Then l_x = 0 and every COP-law term is a product with an exact 0.0,
so Gamma5 = 0 exactly and the flow is bit-for-bit the passive one (``ankle=False``): the kernels
without an ``ankle`` flag (``segments``, ``shoot_with_jacobian``, ``sample``) serve both models. A
test checks the bit-for-bit equality and the agreement with the NumPy flow.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from exo_core.model.biped import Array


@njit(cache=True)
def gauss_solve(A: Array, b: Array, x: Array, tiny: float) -> bool:
    """Solve A x = b (n x n) by Gaussian elimination with partial pivoting, overwriting A and b.

    Returns False (x untouched) when a pivot is at most ``tiny`` in magnitude (a singular system).
    Shared by the flow (5x5 mass matrices) and the double-support vertex enumeration (d x d).
    """
    n = b.shape[0]
    for c in range(n):
        piv = c
        big = abs(A[c, c])
        for r in range(c + 1, n):
            if abs(A[r, c]) > big:
                big = abs(A[r, c])
                piv = r
        if big <= tiny:
            return False
        if piv != c:
            for k in range(n):
                tmp = A[c, k]
                A[c, k] = A[piv, k]
                A[piv, k] = tmp
            tmp = b[c]
            b[c] = b[piv]
            b[piv] = tmp
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            for k in range(c, n):
                A[r, k] -= f * A[c, k]
            b[r] -= f * b[c]
    for r in range(n - 1, -1, -1):
        acc = b[r]
        for k in range(r + 1, n):
            acc -= A[r, k] * x[k]
        x[r] = acc / A[r, r]
    return True


@njit(cache=True, fastmath=False)
def _cop_x(s: float, heel: float, cop_end: float, c4: float) -> float:
    """l_x(s) of eq. (15) with psi(s) = 3 s^2 - 2 s^3 + c4 s^2 (1 - s)^2 (:attr:`Foot.psi_quartic`)."""
    return -heel + (3.0 * s * s - 2.0 * s * s * s + c4 * (s * s * (1.0 - s) * (1.0 - s))) * (cop_end + heel)


@njit(cache=True, fastmath=False)
def _accel(t: float, p: Array, w: Array, mu: Array, beta: Array, inertia: Array, g: float, mt: float,
           heel: float, cop_end: float, ly: float, c4: float, T: float, ankle: bool, out: Array, M: Array,
           rhs: Array,
           sq: Array, cq: Array) -> float:
    """Accelerations into ``out``; returns Gamma5. M (n, n), rhs, sq, cq (n,) are work arrays."""
    n = p.shape[0]
    for i in range(n):
        sq[i] = math.sin(p[i])
        cq[i] = math.cos(p[i])
    for i in range(n):
        acc = 0.0
        for j in range(n):
            # cos(p_i - p_j), sin(p_i - p_j) from the 2n sines and cosines
            M[i, j] = mu[i, j] * (cq[i] * cq[j] + sq[i] * sq[j])
            acc += mu[i, j] * (sq[i] * cq[j] - cq[i] * sq[j]) * w[j] * w[j]
        M[i, i] += inertia[i]
        rhs[i] = -(acc - g * beta[i] * sq[i])
    k0 = 0.0
    lx = _cop_x(t / T, heel, cop_end, c4) if ankle else 0.0
    if ankle:
        for j in range(n):
            kj = beta[j] * (-lx * sq[j] - ly * cq[j])
            M[0, j] -= kj
            k0 += beta[j] * w[j] * w[j] * (-lx * cq[j] + ly * sq[j])
        k0 += lx * mt * g
        rhs[0] += k0
    gauss_solve(M, rhs, out, 0.0)
    gamma5 = 0.0
    if ankle:
        for j in range(n):
            gamma5 += beta[j] * (-lx * sq[j] - ly * cq[j]) * out[j]
        gamma5 += k0
    return gamma5


@njit(cache=True)
def _deriv(t: float, y: Array, mu: Array, beta: Array, inertia: Array, g: float, mt: float, heel: float,
           cop_end: float, ly: float, c4: float, T: float, ankle: bool, dy: Array, work: Array) -> None:
    """Augmented state derivative into ``dy``; ``work`` (n + 4, n) is scratch space."""
    n = (y.shape[0] - 1) // 2
    a = work[n]
    gamma5 = _accel(t, y[:n], y[n:2 * n], mu, beta, inertia, g, mt, heel, cop_end, ly, c4, T, ankle, a,
                    work[:n], work[n + 1], work[n + 2], work[n + 3])
    for i in range(n):
        dy[i] = y[n + i]
        dy[n + i] = a[i]
    dy[2 * n] = abs(gamma5 * y[n])


@njit(cache=True)
def _rk4(y: Array, t0: float, t1: float, nsteps: int, mu: Array, beta: Array, inertia: Array, g: float,
         mt: float, heel: float, cop_end: float, ly: float, c4: float, T: float, ankle: bool,
         out: Array) -> None:
    """RK4 from t0 to t1 in nsteps, updating the augmented state ``y`` in place.

    ``out`` (nsteps+1, 2n+1) receives every state when it has nsteps+1 rows (else it is unused).
    """
    m = y.shape[0]
    record = out.shape[0] == nsteps + 1
    if record:
        out[0] = y
    h = (t1 - t0) / nsteps
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    tmp = np.empty(m)
    n = (m - 1) // 2
    work = np.empty((n + 4, n))
    for i in range(nsteps):
        t = t0 + i * h
        _deriv(t, y, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, T, ankle, k1, work)
        for j in range(m):
            tmp[j] = y[j] + 0.5 * h * k1[j]
        _deriv(t + 0.5 * h, tmp, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, T, ankle, k2, work)
        for j in range(m):
            tmp[j] = y[j] + 0.5 * h * k2[j]
        _deriv(t + 0.5 * h, tmp, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, T, ankle, k3, work)
        for j in range(m):
            tmp[j] = y[j] + h * k3[j]
        _deriv(t + h, tmp, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, T, ankle, k4, work)
        for j in range(m):
            y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        if record:
            out[i + 1] = y


@njit(cache=True)
def integrate(p0: Array, w0: Array, T: float, nsteps: int, mu: Array, beta: Array, inertia: Array, g: float,
              mt: float, heel: float, cop_end: float, ly: float, c4: float, ankle: bool,
              record: bool) -> Array:
    """RK4 over [0, T]; returns the states (nsteps+1, 2n+1) if ``record`` else the final one (1, 2n+1)."""
    n = p0.shape[0]
    y = np.zeros(2 * n + 1)
    y[:n] = p0
    y[n:2 * n] = w0
    out = np.empty((nsteps + 1 if record else 1, 2 * n + 1))
    _rk4(y, 0.0, T, nsteps, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, T, ankle, out)
    if not record:
        out[0] = y
    return out


@njit(cache=True)
def segments(Y0: Array, times: Array, steps: int, T: float, mu: Array, beta: Array, inertia: Array,
             g: float, mt: float, heel: float, cop_end: float, ly: float, c4: float, eps: float,
             jacobian: bool) -> tuple[Array, Array]:
    """Multiple shooting: flow each node state Y0[k] (M, 2n+1) over [times[k], times[k+1]].

    Returns the segment end states (M, 2n+1) and, if ``jacobian``, their forward-difference
    sensitivities to the node's (p, w) (M, 2n+1, 2n) (else an empty array). ``steps`` RK4 steps
    per segment; T is the step duration of the COP law.
    """
    M, m = Y0.shape
    n2 = m - 1
    ends = np.empty((M, m))
    sens = np.empty((M if jacobian else 0, m, n2))
    dummy = np.empty((1, m))
    for k in range(M):
        y = Y0[k].copy()
        _rk4(y, times[k], times[k + 1], steps, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, T, True,
             dummy)
        ends[k] = y
        if jacobian:
            for j in range(n2):
                yp = Y0[k].copy()
                yp[j] += eps
                _rk4(yp, times[k], times[k + 1], steps, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, T,
                     True, dummy)
                for i in range(m):
                    sens[k, i, j] = (yp[i] - y[i]) / eps
    return ends, sens


@njit(cache=True)
def shoot_with_jacobian(p0: Array, w0: Array, T: float, nsteps: int, mu: Array, beta: Array, inertia: Array,
                        g: float, mt: float, heel: float, cop_end: float, ly: float, c4: float,
                        eps: float) -> tuple[Array, Array]:
    """Final state (2n+1,) and d p(T) / d w0 (n, n) by central differences of whole integrations."""
    n = p0.shape[0]
    base = integrate(p0, w0, T, nsteps, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, True, False)[0]
    J = np.empty((n, n))
    wp = w0.copy()
    for j in range(n):
        wp[j] = w0[j] + eps
        fp = integrate(p0, wp, T, nsteps, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, True, False)[0]
        wp[j] = w0[j] - eps
        fm = integrate(p0, wp, T, nsteps, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, True, False)[0]
        wp[j] = w0[j]
        for i in range(n):
            J[i, j] = (fp[i] - fm[i]) / (2.0 * eps)
    return base, J


@njit(cache=True)
def sample(t: Array, P: Array, W: Array, T: float, mu: Array, beta: Array, inertia: Array, g: float,
           mt: float, heel: float, cop_end: float, ly: float, c4: float) -> tuple[Array, Array, Array]:
    """Accelerations (K, n), ground reaction r1 (K, 2) and Gamma5 (K,) at samples (t, P, W).

    Same formulas as :meth:`exo_core.dynamics.single_support.StanceDynamics.accel` (with the ankle torque).
    """
    K, n = P.shape
    A = np.empty((K, n))
    R = np.empty((K, 2))
    G5 = np.empty(K)
    a = np.empty(n)
    work = np.empty((n, n))
    v1 = np.empty(n)
    v2 = np.empty(n)
    v3 = np.empty(n)
    for k in range(K):
        p = P[k]
        w = W[k]
        G5[k] = _accel(t[k], p, w, mu, beta, inertia, g, mt, heel, cop_end, ly, c4, T, True, a, work, v1, v2,
                       v3)
        rx = 0.0
        ry = mt * g
        for j in range(n):
            sj = math.sin(p[j])
            cj = math.cos(p[j])
            w2 = w[j] * w[j]
            rx += beta[j] * (-cj * a[j] + w2 * sj)
            ry += beta[j] * (-sj * a[j] - w2 * cj)
            A[k, j] = a[j]
        R[k, 0] = rx
        R[k, 1] = ry
    return A, R, G5


def warmup() -> None:
    """Compile (or load from cache) the kernels for both reduction sizes."""
    for n in (4, 5):
        mu = np.eye(n)
        z = np.zeros(n)
        integrate(z, z, 0.1, 2, mu, np.ones(n), np.ones(n), 9.81, 1.0, 0.04, 0.07, 0.07, 0.0, True, False)
        shoot_with_jacobian(z, z, 0.1, 2, mu, np.ones(n), np.ones(n), 9.81, 1.0, 0.04, 0.07, 0.07, 0.0, 1e-6)
        Z = np.zeros((1, n))
        segments(np.zeros((2, 2 * n + 1)), np.array([0.0, 0.05, 0.1]), 2, 0.1, mu, np.ones(n), np.ones(n),
                 9.81, 1.0, 0.04, 0.07, 0.07, 0.0, 1e-7, True)
        sample(np.zeros(1), Z, Z, 0.1, mu, np.ones(n), np.ones(n), 9.81, 1.0, 0.04, 0.07, 0.07, 0.0)
