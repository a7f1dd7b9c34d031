"""Compiled single-support flow: the hot path of the gait solver (numba, fixed-step RK4).

Same equations as :meth:`exo_core.single_support.StanceDynamics.rhs` (closed-form planar-chain
dynamics ``M_ij = mu_ij cos(p_i - p_j) + I_i``, COP law, ankle torque folded into the left-hand
side), written as scalar loops so numba compiles them to machine code. A test checks this
against the numpy implementation integrated by scipy's DOP853 at tight tolerances.

Why numba (README, "Dependencies"): one gait solution needs ~10-30 shooting integrations of a
stiff-free 10-state ODE; in numpy each right-hand side costs ~35 us of interpreter overhead for
~1 us of arithmetic. Compiling the whole integrator removes that overhead without C sources or a
build step; ``cache=True`` keeps the compiled code between runs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .model import Array


@njit(cache=True, fastmath=False)
def _accel(t: float, p: Array, w: Array, mu: Array, beta: Array, inertia: Array, g: float, mt: float,
           heel: float, cop_end: float, ly: float, T: float, ankle: bool, out: Array) -> float:
    """Accelerations into ``out``; returns Gamma5."""
    n = p.shape[0]
    M = np.empty((n, n))
    rhs = np.empty(n)
    sq = np.sin(p)
    cq = np.cos(p)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            d = p[i] - p[j]
            M[i, j] = mu[i, j] * math.cos(d)
            acc += mu[i, j] * math.sin(d) * w[j] * w[j]
        M[i, i] += inertia[i]
        rhs[i] = -(acc - g * beta[i] * sq[i])
    k0 = 0.0
    if ankle:
        s = t / T
        lx = -heel + (3.0 * s * s - 2.0 * s * s * s) * (cop_end + heel)
        for j in range(n):
            kj = beta[j] * (-lx * sq[j] - ly * cq[j])
            M[0, j] -= kj
            k0 += beta[j] * w[j] * w[j] * (-lx * cq[j] + ly * sq[j])
        k0 += lx * mt * g
        rhs[0] += k0
    # Gaussian elimination with partial pivoting
    for c in range(n):
        piv = c
        big = abs(M[c, c])
        for r in range(c + 1, n):
            if abs(M[r, c]) > big:
                big = abs(M[r, c])
                piv = r
        if piv != c:
            for k in range(n):
                tmp = M[c, k]
                M[c, k] = M[piv, k]
                M[piv, k] = tmp
            tmp = rhs[c]
            rhs[c] = rhs[piv]
            rhs[piv] = tmp
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            for k in range(c, n):
                M[r, k] -= f * M[c, k]
            rhs[r] -= f * rhs[c]
    for r in range(n - 1, -1, -1):
        acc = rhs[r]
        for k in range(r + 1, n):
            acc -= M[r, k] * out[k]
        out[r] = acc / M[r, r]
    gamma5 = 0.0
    if ankle:
        s = t / T
        lx = -heel + (3.0 * s * s - 2.0 * s * s * s) * (cop_end + heel)
        for j in range(n):
            gamma5 += beta[j] * (-lx * sq[j] - ly * cq[j]) * out[j]
        gamma5 += k0
    return gamma5


@njit(cache=True)
def _deriv(t: float, y: Array, mu: Array, beta: Array, inertia: Array, g: float, mt: float, heel: float,
           cop_end: float, ly: float, T: float, ankle: bool, dy: Array) -> None:
    n = (y.shape[0] - 1) // 2
    a = np.empty(n)
    gamma5 = _accel(t, y[:n], y[n:2 * n], mu, beta, inertia, g, mt, heel, cop_end, ly, T, ankle, a)
    for i in range(n):
        dy[i] = y[n + i]
        dy[n + i] = a[i]
    dy[2 * n] = abs(gamma5 * y[n])


@njit(cache=True)
def integrate(p0: Array, w0: Array, T: float, nsteps: int, mu: Array, beta: Array, inertia: Array, g: float,
              mt: float, heel: float, cop_end: float, ly: float, ankle: bool, record: bool) -> Array:
    """RK4 over [0, T]; returns the states (nsteps+1, 2n+1) if ``record`` else the final one (1, 2n+1)."""
    n = p0.shape[0]
    m = 2 * n + 1
    y = np.empty(m)
    y[:n] = p0
    y[n:2 * n] = w0
    y[2 * n] = 0.0
    out = np.empty((nsteps + 1 if record else 1, m))
    if record:
        out[0] = y
    h = T / nsteps
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    tmp = np.empty(m)
    for i in range(nsteps):
        t = i * h
        _deriv(t, y, mu, beta, inertia, g, mt, heel, cop_end, ly, T, ankle, k1)
        for j in range(m):
            tmp[j] = y[j] + 0.5 * h * k1[j]
        _deriv(t + 0.5 * h, tmp, mu, beta, inertia, g, mt, heel, cop_end, ly, T, ankle, k2)
        for j in range(m):
            tmp[j] = y[j] + 0.5 * h * k2[j]
        _deriv(t + 0.5 * h, tmp, mu, beta, inertia, g, mt, heel, cop_end, ly, T, ankle, k3)
        for j in range(m):
            tmp[j] = y[j] + h * k3[j]
        _deriv(t + h, tmp, mu, beta, inertia, g, mt, heel, cop_end, ly, T, ankle, k4)
        for j in range(m):
            y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        if record:
            out[i + 1] = y
    if not record:
        out[0] = y
    return out


@njit(cache=True)
def shoot_with_jacobian(p0: Array, w0: Array, T: float, nsteps: int, mu: Array, beta: Array, inertia: Array,
                        g: float, mt: float, heel: float, cop_end: float, ly: float,
                        eps: float) -> tuple[Array, Array]:
    """Final state (2n+1,) and d p(T) / d w0 (n, n) by central differences of whole integrations."""
    n = p0.shape[0]
    base = integrate(p0, w0, T, nsteps, mu, beta, inertia, g, mt, heel, cop_end, ly, True, False)[0]
    J = np.empty((n, n))
    wp = w0.copy()
    for j in range(n):
        wp[j] = w0[j] + eps
        fp = integrate(p0, wp, T, nsteps, mu, beta, inertia, g, mt, heel, cop_end, ly, True, False)[0]
        wp[j] = w0[j] - eps
        fm = integrate(p0, wp, T, nsteps, mu, beta, inertia, g, mt, heel, cop_end, ly, True, False)[0]
        wp[j] = w0[j]
        for i in range(n):
            J[i, j] = (fp[i] - fm[i]) / (2.0 * eps)
    return base, J


def warmup() -> None:
    """Compile (or load from cache) the kernels for both reduction sizes."""
    for n in (4, 5):
        mu = np.eye(n)
        z = np.zeros(n)
        integrate(z, z, 0.1, 2, mu, np.ones(n), np.ones(n), 9.81, 1.0, 0.04, 0.07, 0.07, True, False)
        shoot_with_jacobian(z, z, 0.1, 2, mu, np.ones(n), np.ones(n), 9.81, 1.0, 0.04, 0.07, 0.07, 1e-6)
