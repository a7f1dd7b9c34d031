"""Single support: the ballistic flow on one foot (eqs. 11-18) and its COP law (eqs. 15-17).

The stance foot is flat and fixed, so the hip follows the stance-leg angles and the flow lives
in reduced coordinates ``p`` (5 angles for the biped alone, eq. 13; 4 with the stance knee
locked by the exoskeleton brake, eq. 14, with ``phi = q1 = q2``). The only human torque is the
stance ankle torque Gamma5 = l_x r_1y + l_y r_1x (eq. 17), whose COP abscissa l_x follows
``psi(t/T)`` from the heel (-l_f) to L_f (eq. 15).

Pointed feet (``ModelParams.feet``, the authors' earlier model, §2.3): the stance leg pivots freely
on the shin's end point; Gamma5 = 0, so there is no COP law (the COP is the contact point) and the
flow is the passive pinned chain. The reduced coordinates and so the BVP's unknowns are the same
(5 initial rates alone, 4 with the locked knee, for as many final angles): a flat foot fixed on the
ground already made the stance ankle a pivot, only one whose torque followed the COP law.

Naming: the *flow* is :func:`flow_rhs`; the touchdown *guard* (swing-ankle height witness) is
:func:`swing_clearance`; the *reset map* (impact) lives in :mod:`exo_core.dynamics.double_support`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from exo_core.model.biped import Array, Biped, PlanarChain, up


# psi(s) = a0 + a1 s + a2 s^2 + a3 s^3 + a4 s^4 with psi(0)=0, psi(1)=1, psi'(0)=psi'(1)=0,
# psi(1/2)=1/2 (§3.2). Solving the five conditions gives a = (0, 0, 3, -2, 0): the quartic
# coefficient vanishes and psi is the cubic "smoothstep" 3 s^2 - 2 s^3 (symmetric about 1/2,
# so the fifth condition adds nothing). See tests/core/dynamics/test_single_support.py.
def psi_coeffs(mid: float = 0.5) -> Array:
    """a0..a4 of eq. (16) from its five conditions, with psi(1/2) = ``mid`` (``Foot.psi_mid``)."""
    return np.asarray(np.linalg.solve(
        np.array([[1, 0, 0, 0, 0], [1, 1, 1, 1, 1], [0, 1, 0, 0, 0], [0, 1, 2, 3, 4],
                  [1, 0.5, 0.25, 0.125, 0.0625]], dtype=float),
        np.array([0, 1, 0, 0, mid], dtype=float)))


PSI_COEFFS: Array = psi_coeffs(0.5)


def psi(s: Array | float, mid: float = 0.5) -> Array:
    """COP progression psi(t/T) of eq. (16); s in [0, 1]; ``mid`` = psi(1/2)."""
    a = PSI_COEFFS if mid == 0.5 else psi_coeffs(mid)
    s = np.asarray(s, dtype=float)
    return np.asarray(a[0] + s * (a[1] + s * (a[2] + s * (a[3] + s * a[4]))))


def cop_abscissa(s: Array | float, heel: float, cop_end: float, mid: float = 0.5) -> Array:
    """l_x(t/T) of eq. (15), m (forward of the ankle's projection); ``mid`` = psi(1/2)."""
    return np.asarray(-heel + psi(s, mid) * (cop_end + heel))


@dataclass(frozen=True)
class StanceDynamics:
    """The single-support flow of one case: chain pinned at the stance ankle + COP law."""

    biped: Biped
    knee_locked: bool
    chain: PlanarChain
    S: Array  # q = S p

    @classmethod
    def of(cls, biped: Biped, knee_locked: bool) -> StanceDynamics:
        """Build it for ``biped``; the stance knee is locked when the exoskeleton is worn."""
        return cls(biped, knee_locked, biped.stance_chain(knee_locked), biped.reduction(knee_locked))

    @property
    def n(self) -> int:
        """Number of reduced coordinates (5 or 4)."""
        return self.chain.na

    @property
    def ankle_actuated(self) -> bool:
        """True when the stance ankle carries the COP-law torque (flat feet); False with pointed feet."""
        return not self.biped.model.pointed_feet

    def accel(self, t: float, p: Array, w: Array, T: float, ankle_torque: bool = True) \
            -> tuple[Array, Array, float]:
        """Accelerations, ground reaction r1 (2,) and ankle torque Gamma5 at time t.

        With ``ankle_torque=False`` Gamma5 = 0 (a passive pinned chain; used to check energy
        conservation). With pointed feet Gamma5 = 0 always (the point contact carries no torque).
        """
        if ankle_torque and self.ankle_actuated:
            M, rhs, k, k0 = self.folded(t, p, w, T)
            a = np.asarray(np.linalg.solve(M, rhs), dtype=float)
            gamma5 = float(k @ a + k0)
        else:
            ch = self.chain
            a = np.asarray(np.linalg.solve(ch.mass_matrix(p), -ch.bias(p, w)), dtype=float)
            gamma5 = 0.0
        return a, self.ground_reaction(p, w, a), gamma5

    def folded(self, t: float, p: Array, w: Array, T: float) -> tuple[Array, Array, Array, float]:
        """The flow's linear system ``M a = rhs`` with the COP-law ankle torque folded in.

        The ankle torque Gamma5 = l_x r_y + l_y r_x (eq. 17) is linear in the accelerations
        through the ground reaction: Gamma5 = k . a + k0. Returns (M (n, n), rhs (n,), k (n,), k0);
        M is not symmetric (row 0 carries -k). ``t / T`` is clipped to [0, 1].
        """
        ch = self.chain
        M = ch.mass_matrix(p).copy()
        rhs = -ch.bias(p, w)
        beta = ch.beta
        sq, cq = np.sin(p), np.cos(p)
        foot = self.biped.model.contact_foot  # the zero foot with pointed feet: k = 0, k0 = 0
        lx = float(cop_abscissa(min(max(t / T, 0.0), 1.0), foot.heel, foot.cop_end, foot.psi_mid))
        ly = foot.ankle_height
        # r = sum_j beta_j (pdd_j e_perp_j - w_j^2 e_j) + m g y
        k = beta * (-lx * sq - ly * cq)
        k0 = float(np.dot(beta * w * w, -lx * cq + ly * sq)) + lx * ch.total_mass * ch.g
        M[0, :] -= k
        rhs[0] += k0
        return M, rhs, k, k0

    def ground_reaction(self, p: Array, w: Array, a: Array) -> Array:
        """Ground reaction r1 (2,) on the stance foot from the accelerations, N."""
        beta = self.chain.beta
        sq, cq = np.sin(p), np.cos(p)
        w2 = w * w
        rx = float(np.dot(beta, -cq * a + w2 * sq))
        ry = float(np.dot(beta, -sq * a - w2 * cq)) + self.chain.total_mass * self.chain.g
        return np.array([rx, ry])

    def rhs(self, t: float, s: Array, T: float, ankle_torque: bool = True) -> Array:
        """Flow on the augmented state ``s = (p, w, W_ss)``; dW_ss/dt = |Gamma5 * theta5_dot|."""
        n = self.n
        p, w = s[:n], s[n:2 * n]
        a, _, gamma5 = self.accel(t, p, w, T, ankle_torque)
        out = np.empty_like(s)
        out[:n] = w
        out[n:2 * n] = a
        out[2 * n] = abs(gamma5 * w[0])  # theta5 = q1 = p[0] in both reductions
        return out

    def brake_torque(self, p: Array, w: Array, a: Array) -> float:
        """Brake torque Gamma1 keeping the stance knee locked (exo case), N*m.

        ``a`` are the reduced accelerations from :meth:`accel` at (p, w). Recovered from the
        unreduced (5-angle, pinned) equation of the stance thigh, on which Gamma1 acts with +1
        (column D1 of eq. 7). Zero for the biped alone.
        """
        if not self.knee_locked:
            return 0.0
        free = self.free_chain
        q, v, qa = self.S @ p, self.S @ w, self.S @ a
        return float((free.mass_matrix(q) @ qa + free.bias(q, v))[1])

    def brake_torques(self, P: Array, W: Array, A: Array) -> Array:
        """:meth:`brake_torque` at K samples: P, W, A (K, n) -> (K,), N*m (zeros alone)."""
        P = np.atleast_2d(P)
        if not self.knee_locked:
            return np.zeros(len(P))
        free = self.free_chain
        Q, V, QA = P @ self.S.T, W @ self.S.T, A @ self.S.T
        d1 = Q[:, 1:2] - Q  # (K, 5): q_thigh - q_j, row 1 of the free chain's equations
        row = free.mu[1] * np.cos(d1)
        row[:, 1] += free.inertia[1]
        return np.asarray((row * QA).sum(axis=1) + (free.mu[1] * np.sin(d1) * V**2).sum(axis=1)
                          - free.g * free.beta[1] * np.sin(Q[:, 1]))

    @cached_property
    def free_chain(self) -> PlanarChain:
        """The pinned chain with the stance knee free (5 angles), for recovering Gamma1."""
        return self.biped.stance_chain(knee_locked=False)

    def angles(self, p: Array) -> Array:
        """Five absolute angles q from reduced coordinates (last axis)."""
        return np.asarray(np.tensordot(p, self.S.T, axes=([-1], [0])))

    def swing_ankle(self, q: Array) -> Array:
        """Swing-ankle position (2,) + q.shape[1:] for q (5,) or (5, K), stance ankle at (0, l_y)
        ((0, 0) with pointed feet)."""
        b = self.biped
        hip = b.hip_from_stance(q)
        return np.asarray(hip - b.l_thigh * up(q[2]) - b.l_shin * up(q[3]))


def swing_clearance(dyn: StanceDynamics, q: Array) -> float:
    """Guard / touchdown witness: height of the swing ankle above its ground height l_y, m.

    The massless foot can be re-oriented instantly, so the sole clears the floor when this is
    positive. With pointed feet the ground height of the shin's end is 0: this is its height.
    """
    return float(dyn.swing_ankle(q)[1] - dyn.biped.model.contact_foot.ankle_height)
