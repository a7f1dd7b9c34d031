"""The periodic ballistic gait: boundary-value problem (§3.3), double support (§3.4), energy (§4).

:func:`solve_gait` solves one case (alone / exo) at one (L, T); :func:`compare` solves both and
reports the exoskeleton's economy ``(W_alone - W_exo) / W_alone``.

Boundary configurations (§3.1): both legs straight, trunk at ``trunk_angle`` (-3 deg), the stance
leg (leg 1) in front at t = 0 and behind at t = T (legs swapped), both ankles at the ankle height
``l_y`` (0 with pointed feet) and ``L`` apart. With straight legs of length l the leg angles are
+-alpha, sin(alpha) = L / (2 l).

The BVP (5 unknown initial rates alone, 4 with the locked stance knee) is solved by shooting with
a damped Newton method; the Jacobian is the central finite difference of whole compiled RK4
integrations (checked against a finer difference in the tests). The BVP has several solution
branches. We look for the *human-like* one deliberately: Newton is started from seeds built
from the physical picture of a step (the stance leg rotates forward as an inverted pendulum, the
swing thigh swings forward while the swing shin first rotates backward, i.e. the swing knee
flexes), expressed in units of alpha/T so they scale with the step, and every converged branch is
classified by its features (:class:`Features`). A warm start from a neighbouring solution is
tried first; it is accepted only if it stays human-like (so a sweep reports a fold instead of
silently jumping branches).

Warm starts and continuation, in one place: :meth:`GaitSolver.solve` / :meth:`GaitSolver.solve_bvp`
take the warm start and say what is tried when it fails (:class:`Fallback`); :meth:`GaitSolver.continue_to`
follows a solution to another (L, T) of the same walker, :func:`follow_path` along any path of walkers
and gaits (e.g. a changing payload); :meth:`GaitSolver.solve_from_reference` starts at the reference
point; :func:`chain_order` orders a chain of points so each is warm-started from a solved neighbour;
:meth:`GaitSolver.replan_from` re-plans a step from another start configuration (the plant).

Pointed feet (``ModelParams.feet``, §2.3): the same BVP with Gamma5 = 0 (the compiled flow gets
the zero foot, :attr:`ModelParams.contact_foot`, for which the COP-law torque vanishes exactly), the
same unknowns and equations (5 alone, 4 with the locked knee: the stance leg pivots on its point as
it pivoted on the fixed flat foot), the same admissibility checks with the ground at the shin's end
(the "COP inside the foot" check is reported as not applicable, passed), and W_ss = 0: no actuated
joint works in the single support. The double support drops the ankle impulses (see
:mod:`exo_core.dynamics.double_support`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from scipy.optimize import root

from exo_core.common.config import check, param
from exo_core.common.errors import ParameterError
from exo_core.dynamics import fastflow
from exo_core.dynamics.double_support import DSOptions, DSResult, DSStatus, solve_double_support
from exo_core.dynamics.single_support import StanceDynamics, cop_abscissa
from exo_core.model.biped import Array, Biped, Case, joint_angles, swap_legs
from exo_core.model.params import ModelParams

#: How far the swing ankle may dip below its ground height and still be scuffing, not a touchdown (m): the
#: plant's ``PlantConfig.scuff_depth`` default and the studies' ``--clearance-tolerance`` default.
SCUFF_DEPTH = 0.003


@dataclass(frozen=True)
class GaitSpec:
    """What gait is asked for: step length and duration, and the boundary trunk angle."""

    step_length: float = param(0.5, "L: step length (ankle to ankle in double support)", "m", 0.0, 2.0,
                               lo_open=True)
    step_duration: float = param(0.45, "T: duration of the single-support phase", "s", 0.0, 5.0, lo_open=True)
    trunk_angle: float = param(-3.0, "q5 at both boundary configurations (negative = leaning forward)",
                               "deg", -45.0, 45.0)

    def validate_for(self, model: ModelParams) -> None:
        """Raise :class:`ParameterError` if the step does not fit this walker."""
        check(self)
        lmax = 2.0 * model.leg_length
        if self.step_length >= lmax:
            raise ParameterError(
                f"step_length must be in (0, {lmax:g}) m: with straight legs of {model.leg_length:g} m the "
                f"ankles cannot be further apart, got {self.step_length:g}.")


@dataclass(frozen=True)
class SolverOptions:
    """Numerical options of the gait solver."""

    friction: float | None = param(None, "mu: friction cones |r_x| <= mu r_y, |I_x| <= mu I_y (None: off)",
                                   "", 0.0, 10.0)
    max_step: float = param(5e-4, "RK4 step of the single-support integration", "s", 1e-5, 0.01)
    newton_tol: float = param(1e-9, "shooting residual tolerance on the final angles", "rad", 1e-14, 1e-3)
    max_iterations: int = param(40, "Newton iterations per start", "", 1, 500)
    clearance_tolerance: float = param(0.0, "swing-foot penetration still called admissible", "m", 0.0, 0.05)
    shooting_segments: int = param(4, "multiple-shooting segments of a warm-started BVP (1: single shooting)",
                                   "", 1, 32)
    jacobian_coarsening: int = param(8, "ratio of the shooting Jacobian's RK4 step to the flow's", "", 1, 64)


#: Re-planning by Newton-chord (:meth:`GaitSolver.replan_from`): the largest change of the start
#: configuration (rad, inf norm) from a re-planned neighbour whose sensitivity is reused, and the
#: chord iterations (one integration each) before falling back to multiple shooting.
CHORD_RADIUS = 0.05
CHORD_ITERATIONS = 6

#: Where the seeds of :meth:`GaitSolver.seeds` are known to reach the human-like branch (the paper's
#: stick-figure point, §5.1); continuation starts here when no seed converges at the asked point.
REFERENCE_POINT = (0.5, 0.45)

#: :meth:`GaitSolver.solve_bvp`'s continuation from the reference point when no seed converges
#: (:meth:`GaitSolver.continue_to`, adaptive): the first (L, T) step (m and s) and the smallest one.
CONTINUATION_STEP = 0.01
CONTINUATION_MIN_STEP = 1e-3

#: :meth:`GaitSolver.solve_from_reference`: the largest (L, T) step (m and s) of its equal steps.
REFERENCE_STEP = 0.025

#: :meth:`GaitSolver.continue_to`: the adaptive step's growth after a converged step (it halves after a
#: failed one), and how many times more equal steps a refined continuation may take.
STEP_GROWTH = 1.5
MAX_REFINEMENT = 16


class BVPStatus(Enum):
    """Outcome of the single-support boundary-value problem."""

    CONVERGED = "converged"
    NOT_CONVERGED = "not_converged"
    NOT_HUMAN_LIKE = "not_human_like"  # converged, but only on a branch without human-like features


class GaitStatus(Enum):
    """Outcome of a whole gait solution."""

    OK = "ok"
    BVP_FAILED = "bvp_failed"
    DS_FAILED = "ds_failed"


class Fallback(Enum):
    """What :meth:`GaitSolver.solve_bvp` tries when the warm start does not reach the human-like branch."""

    NONE = "none"  # nothing: the failure is reported (a continuation step: it fails fast at a branch's end)
    SEEDS = "seeds"  # Newton from the warm start's rates, then from the cold seeds at the asked point
    CONTINUATION = "continuation"  # the seeds, then the continuation from the reference point (the default)


@dataclass(frozen=True)
class Features:
    """Shape of a single-support solution, used to tell the human-like branch from others (deg)."""

    swing_knee_max: float
    swing_knee_min: float
    stance_knee_min: float
    stance_knee_max: float
    trunk_excursion: float

    def human_like(self) -> tuple[bool, str]:
        """True (and why not, otherwise) for a human-like ballistic step (§3.3, §5.1)."""
        if not (15.0 <= self.swing_knee_max <= 120.0):
            return False, f"swing knee flexes {self.swing_knee_max:.1f} deg at most (human-like: 15..120)"
        if self.swing_knee_min < -5.0:
            return False, f"swing knee hyper-extends by {-self.swing_knee_min:.1f} deg"
        if max(abs(self.stance_knee_min), abs(self.stance_knee_max)) > 20.0:
            return False, "stance knee bends more than 20 deg"
        if self.trunk_excursion > 20.0:
            return False, f"trunk swings {self.trunk_excursion:.1f} deg from its boundary angle"
        return True, "human-like"


@dataclass(frozen=True)
class Check:
    """One a-posteriori admissibility check (§3.3) with the number behind it."""

    name: str
    value: float
    unit: str
    passed: bool
    requirement: str


@dataclass
class Trajectory:
    """Sampled single-support motion: t (K,), q (K, 5), qdot (K, 5), ground reaction r (K, 2),
    ankle torque (K,), brake torque (K,), swing-ankle clearance (K,), COP abscissa (K,)."""

    t: Array
    q: Array
    qdot: Array
    r: Array
    gamma5: Array
    gamma1: Array
    clearance: Array
    cop: Array


@dataclass
class BVPResult:
    """Solution of the single-support BVP for one case."""

    success: bool
    status: BVPStatus
    message: str
    w0: Array = field(default_factory=lambda: np.zeros(0))  # reduced initial rates
    residual: float = float("inf")
    iterations: int = 0
    features: Features | None = None
    branches_seen: int = 0
    spec: GaitSpec | None = None  # where it was solved
    nodes: Array = field(default_factory=lambda: np.zeros((0, 0)))  # (M+1, 2n) states at t = kT/M
    #: re-planned steps (:meth:`GaitSolver.replan_from`): the reduced start configuration p0 (n,), and
    #: the sensitivity d p(T) / d (p0, w0) (n, 2n) near the solution (the chained multiple-shooting
    #: segment sensitivities, :meth:`GaitSolver.sensitivity`), reused by the next re-plan
    start: Array = field(default_factory=lambda: np.zeros(0))
    sensitivity: Array = field(default_factory=lambda: np.zeros((0, 0)))


@dataclass
class GaitResult:
    """A complete gait for one case: BVP, checks, double support, energies (J per step)."""

    case: Case
    spec: GaitSpec
    success: bool
    status: GaitStatus
    message: str
    bvp: BVPResult
    W_ss: float = float("nan")
    W_ds: float = float("nan")
    W: float = float("nan")
    checks: list[Check] = field(default_factory=list)
    admissible: bool = False
    ds: DSResult | None = None
    trajectory: Trajectory | None = None
    x_T: Array = field(default_factory=lambda: np.zeros(7))
    v_b: Array = field(default_factory=lambda: np.zeros(7))
    v_a: Array = field(default_factory=lambda: np.zeros(7))
    friction_needed_ss: float = float("nan")
    max_brake_torque: float = 0.0


@dataclass
class Comparison:
    """Both cases at one (L, T) and the exoskeleton's economy."""

    alone: GaitResult
    exo: GaitResult

    @property
    def economy(self) -> float:
        """(W_alone - W_exo) / W_alone; NaN unless both solved."""
        if not (self.alone.success and self.exo.success):
            return float("nan")
        return (self.alone.W - self.exo.W) / self.alone.W


class GaitSolver:
    """Solver for one walker (model + case); reuse it across (L, T) to warm-start."""

    def __init__(self, model: ModelParams, case: Case, options: SolverOptions | None = None) -> None:
        self.model = model
        self.case = case
        self.options = options or SolverOptions()
        check(self.options)
        self.biped = Biped(model, case)
        self.dyn = StanceDynamics.of(self.biped, knee_locked=case is Case.EXO)
        ch = self.dyn.chain
        f = model.contact_foot  # pointed feet: the zero foot, so the compiled COP law gives Gamma5 = 0
        self._consts = (ch.mu, ch.beta, ch.inertia, ch.g, ch.total_mass, f.heel, f.cop_end, f.ankle_height,
                        f.psi_quartic)
        self._ankle = self.dyn.ankle_actuated  # False with pointed feet: the compiled flow skips the ankle
        self.last: BVPResult | None = None  # the last human-like solution (warm start of the next)
        self._recorded: tuple[tuple[GaitSpec, bytes], Array] | None = None

    # -- boundary configurations ---------------------------------------------------------------
    def boundary(self, spec: GaitSpec, start: Array | None = None) -> tuple[Array, Array, Array]:
        """(q(0), p(0), p(T)): 5 angles at t = 0 and the reduced start/end configurations.

        ``start`` (5 angles) replaces the boundary configuration at t = 0 (a step re-planned from
        where the walker actually is; with the exoskeleton its stance knee is taken as locked
        straight, q2 := q1)."""
        a = math.asin(spec.step_length / (2.0 * self.biped.leg_length))
        tr = math.radians(spec.trunk_angle)
        q0 = np.array([a, a, -a, -a, tr]) if start is None else np.array(start, float)
        if start is not None and self.case is Case.EXO:
            q0[1] = q0[0]
        qT = np.array([-a, -a, a, a, tr])
        sel = [0, 2, 3, 4] if self.case is Case.EXO else [0, 1, 2, 3, 4]
        return q0, q0[sel], qT[sel]

    def nsteps(self, T: float) -> int:
        """RK4 steps for a single support of duration T: a multiple of the shooting segments, so the
        segments of :meth:`multiple_shooting` lie on the same grid as one whole integration."""
        M = int(self.options.shooting_segments)
        return M * max(math.ceil(20 / M), math.ceil(T / (self.options.max_step * M)))

    def seeds(self, spec: GaitSpec) -> list[Array]:
        """Initial rates to start Newton from, most human-like first (units alpha/T, see module doc)."""
        a = math.asin(spec.step_length / (2.0 * self.biped.leg_length))
        u = a / spec.step_duration
        out: list[Array] = []
        for thigh, shin, stance_knee in ((5.5, -8.0, -1.5), (4.0, -6.0, -1.0), (7.0, -11.0, -2.0),
                                         (5.5, -12.0, -1.5), (3.0, -4.0, 0.0), (8.0, -8.0, -1.5)):
            stance, trunk = -2.5, 1.2
            if self.case is Case.EXO:
                out.append(np.array([stance, thigh, shin, trunk]) * u)
            else:
                # stance shin and thigh: the knee may move; seed a slight early extension
                out.append(np.array([stance - stance_knee, stance + stance_knee, thigh, shin, trunk]) * u)
        return out

    # -- flow ------------------------------------------------------------------------------------
    def integrate(self, spec: GaitSpec, w0: Array, record: bool = False, start: Array | None = None) -> Array:
        """Final (1, 2n+1) or every (nsteps+1, 2n+1) augmented state (p, pdot, W_ss) of the flow from
        the start of the step. The last recorded run is cached (features, trajectory and the
        energy of one solution share it)."""
        w0 = np.asarray(w0, float)
        key = (spec, w0.tobytes() + (b"" if start is None else np.asarray(start, float).tobytes()))
        if self._recorded is not None and self._recorded[0] == key:
            states = self._recorded[1]
            return states if record else states[-1:]
        _, p0, _ = self.boundary(spec, start)
        out = np.asarray(fastflow.integrate(p0, w0, spec.step_duration, self.nsteps(spec.step_duration),
                                            *self._consts, self._ankle, record))
        if record:
            self._recorded = (key, out)
        return out

    def residual_and_jacobian(self, spec: GaitSpec, w0: Array, eps: float = 1e-6) -> tuple[Array, Array]:
        """Shooting residual p(T) - p_T (n,) and its Jacobian d p(T) / d w0 (n, n)."""
        _, p0, pT = self.boundary(spec)
        final, J = fastflow.shoot_with_jacobian(p0, np.asarray(w0, float), spec.step_duration,
                                                self.nsteps(spec.step_duration), *self._consts, eps)
        n = self.dyn.n
        return np.asarray(final[:n] - pT), np.asarray(J)

    def residual(self, spec: GaitSpec, w0: Array, start: Array | None = None) -> Array:
        """Shooting residual p(T) - p_T (n,) only."""
        _, _, pT = self.boundary(spec, start)
        return np.asarray(self.integrate(spec, w0, start=start)[0, : self.dyn.n] - pT)

    def newton(self, spec: GaitSpec, w0: Array) -> tuple[Array, float, int]:
        """Trust-region (Powell hybrid, dogleg) Newton on the shooting residual from ``w0``.

        Returns (w0*, |residual|_inf, Jacobian evaluations). The Jacobian is
        :meth:`residual_and_jacobian`'s (variations of whole integrations).
        """
        w_start = np.array(w0, float)

        def fun(w: Array) -> Array:
            r = self.residual(spec, w)
            return np.where(np.isfinite(r), r, 1e6)

        def jac(w: Array) -> Array:
            return self.residual_and_jacobian(spec, w)[1]

        try:
            sol = root(fun, w_start, jac=jac, method="hybr",
                       options={"xtol": 1e-13, "maxfev": 60 * self.options.max_iterations})
        except (ValueError, FloatingPointError):
            return w_start, float("inf"), 0
        w = np.asarray(sol.x, float)
        res = float(np.abs(self.residual(spec, w)).max())
        return w, (res if np.isfinite(res) else float("inf")), int(getattr(sol, "njev", 0))

    # -- multiple shooting (warm starts) --------------------------------------------------------
    def node_states(self, spec: GaitSpec, w0: Array, start: Array | None = None) -> Array:
        """States (p, pdot) at the multiple-shooting nodes t = kT/M, k = 0..M, shape (M+1, 2n)."""
        states = self.integrate(spec, w0, record=True, start=start)
        k = self.nsteps(spec.step_duration) // self.options.shooting_segments
        return np.asarray(states[::k, : 2 * self.dyn.n])

    def warm_nodes(self, spec: GaitSpec, warm: BVPResult) -> Array:
        """Initial guess of the nodes at ``spec`` from a neighbouring solution: the same motion at the
        same fractions of the step, its rates rescaled by the ratio of the durations."""
        assert warm.spec is not None
        nodes = np.array(warm.nodes, float)
        nodes[:, self.dyn.n:] *= warm.spec.step_duration / spec.step_duration
        return nodes

    def _segments(self, spec: GaitSpec, X: Array, coarse: bool, start: Array | None = None
                  ) -> tuple[Array, Array, Array]:
        """(node states Y0 (M, 2n+1), segment ends (M, 2n+1), sensitivities (M, 2n+1, 2n) if coarse)."""
        n, M = self.dyn.n, self.options.shooting_segments
        T = spec.step_duration
        _, p0, _ = self.boundary(spec, start)
        steps = self.nsteps(T) // M
        Y0 = np.zeros((M, 2 * n + 1))
        Y0[0, :n] = p0
        Y0[0, n:2 * n] = X[:n]
        Y0[1:, :2 * n] = X[n:].reshape(M - 1, 2 * n)
        if coarse:
            steps = max(2, steps // self.options.jacobian_coarsening)
        ends, S = fastflow.segments(Y0, np.linspace(0.0, T, M + 1), steps, T, *self._consts, 1e-7, coarse)
        return Y0, ends, S

    def shooting_unknowns(self, nodes: Array) -> Array:
        """Multiple-shooting unknowns from node states (M+1, 2n): initial rates, interior nodes."""
        n, M = self.dyn.n, self.options.shooting_segments
        return np.concatenate([nodes[0, n:2 * n], nodes[1:M].ravel()])

    def shooting_residual(self, spec: GaitSpec, X: Array, start: Array | None = None) -> Array:
        """Continuity at the interior nodes (2n each) and the final angles (n), on the flow's grid."""
        n = self.dyn.n
        _, _, pT = self.boundary(spec, start)
        Y0, ends, _ = self._segments(spec, X, False, start)
        return np.concatenate([(ends[:-1, :2 * n] - Y0[1:, :2 * n]).ravel(), ends[-1, :n] - pT])

    def shooting_jacobian(self, spec: GaitSpec, X: Array, start: Array | None = None) -> tuple[Array, Array]:
        """Jacobian of :meth:`shooting_residual` (block bidiagonal, forward differences on the coarse
        grid) and the segment sensitivities S (M, 2n+1, 2n)."""
        n, M = self.dyn.n, self.options.shooting_segments
        m2 = 2 * n
        _, _, S = self._segments(spec, X, True, start)
        J = np.zeros((len(X), len(X)))
        first = m2 if M > 1 else n
        J[:first, :n] = S[0][:first, n:m2]
        for k in range(1, M):
            rows = m2 if k < M - 1 else n
            J[m2 * k: m2 * k + rows, n + m2 * (k - 1): n + m2 * k] = S[k][:rows, :m2]
            J[m2 * (k - 1): m2 * k, n + m2 * (k - 1): n + m2 * k] -= np.eye(m2)
        return J, S

    def multiple_shooting(self, spec: GaitSpec, nodes: Array, start: Array | None = None
                          ) -> tuple[Array, float, int]:
        """Damped Newton on the multiple-shooting residual from the node guess (M+1, 2n).

        Unknowns: the initial rates and the interior node states; equations: continuity at the
        interior nodes and the final angles (:meth:`shooting_residual`, on the flow's grid, so a
        root is exactly a root of the single-shooting problem). The Jacobian
        (:meth:`shooting_jacobian`) is computed on a grid ``jacobian_coarsening`` times coarser,
        which costs a little convergence rate and saves most of the time. A last single-shooting
        step (with the chained segment Jacobians) makes the whole-step residual, which is what is
        reported and checked, small. Returns (w0*, |single-shooting residual|_inf, iterations).
        """
        w, res, it, _ = self._multiple_shooting(spec, nodes, start)
        return w, res, it

    def _multiple_shooting(self, spec: GaitSpec, nodes: Array, start: Array | None = None
                           ) -> tuple[Array, float, int, Array]:
        """:meth:`multiple_shooting`, also returning the chained sensitivity d p(T) / d (p0, w0)
        (n, 2n) at the last Newton iterate (the re-planner's chord reuses it)."""
        n = self.dyn.n
        m2 = 2 * n
        X = self.shooting_unknowns(nodes)

        def residual(X: Array) -> Array:
            return self.shooting_residual(spec, X, start)

        R = residual(X)
        norm = float(np.abs(R).max()) if np.all(np.isfinite(R)) else np.inf
        it = 0
        S: Array | None = None
        tol = 1e-2 * self.options.newton_tol
        while it < self.options.max_iterations and tol < norm < np.inf:
            it += 1
            J, S = self.shooting_jacobian(spec, X, start)
            try:
                dX = np.linalg.solve(J, -R)
            except np.linalg.LinAlgError:
                break
            lam, improved = 1.0, False
            for _ in range(10):
                Rn = residual(X + lam * dX)
                nn = float(np.abs(Rn).max()) if np.all(np.isfinite(Rn)) else np.inf
                if nn < norm:
                    improved = True
                    break
                lam *= 0.5
            if not improved:
                break
            X, R, norm = X + lam * dX, Rn, nn
        w = X[:n].copy()
        if not np.isfinite(norm):
            return w, float("inf"), it, np.zeros((0, 0))
        if S is None:  # the guess was already a root
            S = self.shooting_jacobian(spec, X, start)[1]
        # single-shooting polish: d p(T) / d (p0, w0) is the product of the segment sensitivities
        K = self._chained(S)
        Jss = K[:, n:m2]
        res = self.residual(spec, w, start)
        for _ in range(3):
            if not np.all(np.isfinite(res)) or float(np.abs(res).max()) < tol:
                break
            w_new = w - np.linalg.solve(Jss, res)
            res_new = self.residual(spec, w_new, start)
            if not np.all(np.isfinite(res_new)) or np.abs(res_new).max() >= np.abs(res).max():
                break
            w, res = w_new, res_new
        r = float(np.abs(res).max())
        return w, (r if np.isfinite(r) else float("inf")), it, K

    def _chained(self, S: Array) -> Array:
        """d p(T) / d (p0, w0) (n, 2n): the product of the segment sensitivities S (M, 2n+1, 2n)."""
        n2 = 2 * self.dyn.n
        K = S[0][:n2, :n2]
        for k in range(1, len(S)):
            K = S[k][:n2, :n2] @ K
        return np.array(K[: self.dyn.n])

    def sensitivity(self, spec: GaitSpec, nodes: Array, start: Array | None = None) -> Array:
        """d p(T) / d (p0, w0) (n, 2n) of the step through the node states ``nodes`` (M+1, 2n; node 0
        the start, its angles those of ``start``): the segment sensitivities of
        :meth:`shooting_jacobian` (forward differences on the coarse grid), chained. Over a quarter of
        the step the differences are accurate where over the whole step (the biped alone's very
        sensitive map) a forward difference is off by tens of percent in some directions."""
        _, _, S = self._segments(spec, self.shooting_unknowns(nodes), True, start)
        return self._chained(S)

    def _chord_replan(self, spec: GaitSpec, start: Array, p0: Array, warm: BVPResult) -> BVPResult | None:
        """Newton-chord on the single-shooting residual with ``warm``'s sensitivity: the first-order
        prediction ``w = w_warm - (dp(T)/dw0)^-1 dp(T)/dp0 (p0 - p0_warm)``, then chord steps, one
        integration each, until the residual is below 1e-2 newton_tol (as multiple shooting's polish
        makes it). A solved plan as ``warm`` (no sensitivity yet, started at the boundary
        configuration) gets one of :meth:`sensitivity` through its nodes. None when ``warm``'s start
        is further than ``CHORD_RADIUS`` or the iteration does not contract by half per step."""
        n, M = self.dyn.n, self.options.shooting_segments
        if not (warm.success and warm.spec == spec and warm.w0.shape == (n,)):
            return None
        K, w_start = warm.sensitivity, warm.start
        if w_start.shape != (n,):  # a solved plan: from the boundary configuration
            w_start = self.boundary(spec)[1]
        dp = p0 - w_start
        if not float(np.abs(dp).max()) <= CHORD_RADIUS:
            return None
        try:
            if K.shape != (n, 2 * n):  # a plan has none yet: one sweep through its nodes
                if warm.nodes.shape != (M + 1, 2 * n):
                    return None
                K = self.sensitivity(spec, warm.nodes)
            w = warm.w0 - np.linalg.solve(K[:, n:], K[:, :n] @ dp)
            tol = 1e-2 * self.options.newton_tol
            prev = np.inf
            for it in range(1, CHORD_ITERATIONS + 1):
                r = self.residual(spec, w, start)
                norm = float(np.abs(r).max())
                if not np.isfinite(norm) or norm > 0.5 * prev:
                    return None
                if norm < tol:
                    return BVPResult(True, BVPStatus.CONVERGED, "re-planned from the actual configuration "
                                     "(Newton-chord)", w, norm, it, spec=spec, nodes=warm.nodes,
                                     start=p0.copy(), sensitivity=K)
                prev = norm
                w = w - np.linalg.solve(K[:, n:], r)
        except np.linalg.LinAlgError:
            return None
        return None

    def replan_from(self, spec: GaitSpec, start: Array, warm: BVPResult) -> BVPResult:
        """The step re-planned from the configuration ``start`` (5 angles, stance frame) to the
        boundary configuration at T, from the neighbouring solution ``warm``.

        What the simulated human does at each touchdown (the plant): plan the next single support
        from where it is, so configuration errors do not grow along the unstable ballistic orbit.
        The result is not checked for human-likeness (it is a correction of a human-like step).

        If ``warm`` is itself a re-plan from this configuration it is returned. If it is a re-plan
        from a start within ``CHORD_RADIUS``, its sensitivity drives a Newton-chord iteration
        (:meth:`_chord_replan`: typically one integration where multiple shooting needs five or
        more); otherwise, or if the chord does not converge fast, multiple shooting from ``warm``'s
        motion. Either way the single-shooting residual ends below 1e-2 ``newton_tol`` (the same root
        to that accuracy); the result carries its start and sensitivity for the next re-plan.
        """
        _, p0, _ = self.boundary(spec, start)
        if (warm.success and warm.spec == spec and warm.start.shape == p0.shape
                and np.array_equal(warm.start, p0)):
            return warm  # re-planned from this very configuration already
        chord = self._chord_replan(spec, start, p0, warm)
        if chord is not None:
            return chord
        nodes = self.warm_nodes(spec, warm)
        nodes[0, : self.dyn.n] = p0
        w, res, it, K = self._multiple_shooting(spec, nodes, start)
        if not (res < self.options.newton_tol and np.all(np.isfinite(w))):
            return BVPResult(False, BVPStatus.NOT_CONVERGED,
                             "the step could not be re-planned from the actual configuration "
                             f"(residual {res:.2g})",
                             w, res, it, spec=spec)
        return BVPResult(True, BVPStatus.CONVERGED, "re-planned from the actual configuration", w, res, it,
                         spec=spec, nodes=self.node_states(spec, w, start), start=p0.copy(), sensitivity=K)

    def features(self, spec: GaitSpec, w0: Array) -> Features:
        """Features of the motion from ``w0`` (see :class:`Features`)."""
        states = self.integrate(spec, w0, record=True)
        q = self.dyn.angles(states[:, : self.dyn.n])
        th = np.degrees(joint_angles(np.vstack([q.T, np.zeros((2, len(q)))])))
        return Features(float(th[3].max()), float(th[3].min()), float(th[0].min()), float(th[0].max()),
                        float(np.abs(np.degrees(q[:, 4]) - spec.trunk_angle).max()))

    # -- warm starts and continuation ------------------------------------------------------------
    def continue_to(self, spec: GaitSpec, start: BVPResult, max_step: float, *, min_step: float | None = None,
                    adaptive: bool = False) -> BVPResult:
        """The human-like solution at ``spec`` followed from the solution ``start`` (at another (L, T) of
        this walker) in (L, T) steps, each by multiple shooting from the previous solution only
        (:meth:`solve_bvp` with :attr:`Fallback.NONE`: no cold seeds, so the branch of ``start`` is kept
        and a point where it cannot be followed fails fast instead of jumping branches).

        Steps are measured as the larger of the changes of L (m) and of T (s), the trunk angle is
        ``spec``'s throughout. ``adaptive`` False: ``ceil(distance / max_step)`` equal steps (one with
        ``max_step`` = inf), the last at ``spec``; the first failure is returned (its ``spec`` where it
        failed). With ``min_step``, a failed continuation is started again from ``start`` in steps half as
        long, while they are at least ``min_step`` and at most :data:`MAX_REFINEMENT` times as many; if
        none gets through, the failure reported is the last one at ``spec`` itself, else the first.
        ``adaptive`` True (``min_step`` required): the first step ``max_step``, :data:`STEP_GROWTH` times
        longer after each converged step and half as long after each failed one, from the last point
        reached, until it is shorter than ``min_step``; the failures name the start and where the branch
        ends. The result is not remembered as the next warm start (:attr:`last`): :meth:`solve` re-solves
        it at ``spec``.
        """
        if start.spec is None:
            raise ParameterError("a continuation starts from a solution that knows its gait (its spec).")
        L0, T0 = start.spec.step_length, start.spec.step_duration
        dist = max(abs(spec.step_length - L0), abs(spec.step_duration - T0))
        if adaptive:
            if min_step is None:
                raise ParameterError("an adaptive continuation needs min_step.")
            return self._adaptive_continuation(spec, start, max_step, min_step, dist)
        n = max(1, math.ceil(dist / max_step))
        out = self._equal_steps(spec, start, n)
        if out.success or min_step is None:
            return out
        failure, pieces = out, 2 * n
        while dist / pieces >= min_step and pieces <= MAX_REFINEMENT * n:
            out = self._equal_steps(spec, start, pieces)
            if out.success:
                return out
            if out.spec is spec:  # it failed at the target itself, not on the way
                failure = out
            pieces *= 2
        return failure

    def _equal_steps(self, spec: GaitSpec, start: BVPResult, n: int) -> BVPResult:
        """:func:`follow_path` from ``start`` to ``spec`` in ``n`` equal (L, T) steps."""
        assert start.spec is not None
        L0, T0 = start.spec.step_length, start.spec.step_duration

        def path() -> Iterable[tuple[GaitSolver, GaitSpec]]:
            for k in range(1, n):
                s = k / n
                yield self, replace(spec, step_length=L0 + s * (spec.step_length - L0),
                                    step_duration=T0 + s * (spec.step_duration - T0))
            yield self, spec

        return follow_path(path(), start)

    def _adaptive_continuation(self, spec: GaitSpec, start: BVPResult, step: float, min_step: float,
                               dist: float) -> BVPResult:
        """:meth:`continue_to` with adaptive steps (see there)."""
        assert start.spec is not None
        L0, T0 = start.spec.step_length, start.spec.step_duration
        prev, s, ds = start, 0.0, step / dist if dist > 0 else math.inf
        res, it = start.residual, 0
        while s < 1.0:
            s_try = min(1.0, s + ds)
            sub = replace(spec, step_length=L0 + s_try * (spec.step_length - L0),
                          step_duration=T0 + s_try * (spec.step_duration - T0))
            b = self.solve_bvp(sub, prev, Fallback.NONE)
            it = b.iterations
            if b.success:
                prev, s, res = b, s_try, b.residual
                ds *= STEP_GROWTH
            elif b.status is BVPStatus.NOT_HUMAN_LIKE:
                assert b.features is not None
                why = b.features.human_like()[1]
                return BVPResult(False, BVPStatus.NOT_HUMAN_LIKE,
                                 f"the human-like branch followed from L = {L0:g} m, T = {T0:g} s stops "
                                 f"being human-like at L = {sub.step_length:.4f} m, "
                                 f"T = {sub.step_duration:.4f} s ({why})", b.w0, b.residual, it, b.features,
                                 1, sub)
            else:
                ds *= 0.5
                if ds < min_step / max(dist, 1e-9):
                    Ls, Ts = L0 + s * (spec.step_length - L0), T0 + s * (spec.step_duration - T0)
                    return BVPResult(False, BVPStatus.NOT_CONVERGED,
                                     f"the human-like branch from L = {L0:g} m, T = {T0:g} s cannot be "
                                     f"followed past L = {Ls:.4f} m, T = {Ts:.4f} s (a fold or a "
                                     "singular shooting Jacobian)", prev.w0, res, it, prev.features, 1, spec)
        assert prev.features is not None
        return BVPResult(True, BVPStatus.CONVERGED, "converged on the human-like branch (continuation from "
                         f"L = {L0:g} m, T = {T0:g} s)", prev.w0, res, it, prev.features, 1, spec,
                         self.node_states(spec, prev.w0))

    def _converged(self, spec: GaitSpec, w: Array, res: float, it: int, feat: Features, seen: int,
                   how: str) -> BVPResult:
        """The human-like solution as a result; remembered as the next warm start."""
        out = BVPResult(True, BVPStatus.CONVERGED, f"converged on the human-like branch{how}", w, res, it,
                        feat, seen, spec, self.node_states(spec, w))
        self.last = out
        return out

    def _warm_guess(self, spec: GaitSpec, warm: Array | BVPResult) -> Array | None:
        """Multiple-shooting nodes from a warm start (a neighbouring solution, or initial rates)."""
        M = self.options.shooting_segments
        if isinstance(warm, BVPResult):
            if warm.spec is not None and warm.nodes.shape == (M + 1, 2 * self.dyn.n):
                return self.warm_nodes(spec, warm)
            warm = warm.w0
        w = np.asarray(warm, float)
        if w.shape != (self.dyn.n,):
            raise ParameterError(f"warm must hold {self.dyn.n} initial rates for this case, "
                                 f"got shape {w.shape}.")
        nodes = self.node_states(spec, w)
        return nodes if np.all(np.isfinite(nodes)) else None

    def solve_bvp(self, spec: GaitSpec, warm: Array | BVPResult | None = None,
                  fallback: Fallback = Fallback.CONTINUATION) -> BVPResult:
        """Find the human-like solution of the single-support BVP (see module docstring).

        ``warm``: a neighbouring :class:`BVPResult` (best: its whole motion seeds multiple
        shooting) or initial rates (n,). A warm start is accepted only if it stays human-like; if it
        does not, ``fallback`` says what is tried next (:class:`Fallback`): with ``Fallback.NONE``
        (a warm start is then required) the failure is returned at once, NOT_CONVERGED or
        NOT_HUMAN_LIKE, and a success is not remembered as :attr:`last` (a step of a continuation).
        """
        spec.validate_for(self.model)
        if fallback is Fallback.NONE and warm is None:
            raise ParameterError("solve_bvp without a fallback needs a warm start.")
        starts: list[Array] = []
        if warm is not None:
            rates = np.asarray(warm.w0 if isinstance(warm, BVPResult) else warm, float)
            nodes = self._warm_guess(spec, warm)
            w, res, it = (rates, float("inf"), 0) if nodes is None else self.multiple_shooting(spec, nodes)
            if res < self.options.newton_tol and np.all(np.isfinite(w)):
                feat = self.features(spec, w)
                ok, why = feat.human_like()
                if ok and fallback is Fallback.NONE:  # a continuation step: not remembered
                    how = "converged on the human-like branch (multiple shooting, warm start)"
                    return BVPResult(True, BVPStatus.CONVERGED, how, w, res, it, feat, 1, spec,
                                     self.node_states(spec, w))
                if ok:
                    return self._converged(spec, w, res, it, feat, 1, " (multiple shooting, warm start)")
                if fallback is Fallback.NONE:
                    return BVPResult(False, BVPStatus.NOT_HUMAN_LIKE,
                                     f"the branch stops being human-like at L = {spec.step_length:.4f} m, "
                                     f"T = {spec.step_duration:.4f} s ({why})", w, res, it, feat, 1, spec)
            elif fallback is Fallback.NONE:
                return BVPResult(False, BVPStatus.NOT_CONVERGED,
                                 f"the human-like branch cannot be followed to L = {spec.step_length:.4f} m, "
                                 f"T = {spec.step_duration:.4f} s (shooting residual {res:.2g})", w, res, it,
                                 spec=spec)
            starts.append(rates)
        starts += self.seeds(spec)
        seen: list[Array] = []
        other: BVPResult | None = None
        for w_start in starts:
            w, res, it = self.newton(spec, w_start)
            if res >= self.options.newton_tol or not np.all(np.isfinite(w)):
                continue
            if any(np.abs(w - s).max() < 1e-5 for s in seen):
                continue
            seen.append(w)
            feat = self.features(spec, w)
            ok, why = feat.human_like()
            if ok:
                return self._converged(spec, w, res, it, feat, len(seen), "")
            if other is None:
                other = BVPResult(False, BVPStatus.NOT_HUMAN_LIKE,
                                  f"the boundary-value problem converged only on a branch that is not "
                                  f"human-like ({why})", w, res, it, feat, len(seen), spec)
        L0, T0 = REFERENCE_POINT
        if fallback is Fallback.CONTINUATION and (spec.step_length, spec.step_duration) != REFERENCE_POINT:
            ref = self.solve_bvp(replace(spec, step_length=L0, step_duration=T0), fallback=Fallback.SEEDS)
            if ref.success:
                cont = self.continue_to(spec, ref, CONTINUATION_STEP, min_step=CONTINUATION_MIN_STEP,
                                        adaptive=True)
                if cont.success:
                    self.last = cont
                if cont.success or other is None:
                    return cont
        if other is not None:
            other.branches_seen = len(seen)
            return other
        return BVPResult(False, BVPStatus.NOT_CONVERGED,
                         f"the boundary-value problem did not converge at L = {spec.step_length:g} m, "
                         f"T = {spec.step_duration:g} s from any of {len(starts)} starts", spec=spec)

    # -- a-posteriori quantities -------------------------------------------------------------
    def trajectory(self, spec: GaitSpec, w0: Array, samples: int = 201) -> Trajectory:
        """Sampled motion with ground reaction, ankle and brake torques and swing clearance."""
        states = self.integrate(spec, w0, record=True)
        n = self.dyn.n
        N = len(states) - 1
        idx = np.unique(np.linspace(0, N, min(samples, N + 1)).round().astype(int))
        T = spec.step_duration
        t = idx * (T / N)
        P, W = states[idx, :n], states[idx, n:2 * n]
        a, r, g5 = fastflow.sample(t, np.ascontiguousarray(P), np.ascontiguousarray(W), T, *self._consts)
        g1 = self.dyn.brake_torques(P, W, a)
        q = self.dyn.angles(P)
        qd = self.dyn.angles(W)
        foot = self.model.contact_foot
        clear = self.dyn.swing_ankle(q.T)[1] - foot.ankle_height
        cop = cop_abscissa(t / T, foot.heel, foot.cop_end, foot.psi_mid)  # identically 0 with pointed feet
        return Trajectory(t, q, qd, r, g5, g1, clear, np.asarray(cop))

    def checks(self, spec: GaitSpec, traj: Trajectory, feat: Features) -> list[Check]:
        """The admissibility checks of §3.3 plus the friction the step needs."""
        inner = slice(1, -1)
        ry_min = float(traj.r[:, 1].min())
        clear_min = float(traj.clearance[inner].min())
        tol = self.options.clearance_tolerance
        th4 = np.degrees(traj.q[:, 2] - traj.q[:, 3])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(traj.r[:, 1] > 0, np.abs(traj.r[:, 0]) / traj.r[:, 1], np.inf)
        mu_need = float(ratio.max())
        foot = self.model.foot
        if self.model.pointed_feet:  # no foot: the COP is the contact point, l_x = 0 throughout
            cop_check = Check("COP inside the foot", float(np.abs(traj.cop).max()), "m", True,
                              "not applicable: pointed feet, the COP is the contact point")
        else:
            inside = bool(traj.cop.min() >= -foot.heel - 1e-12 and traj.cop.max() <= foot.cop_end + 1e-12)
            cop_check = Check("COP inside the foot", float(traj.cop.max()), "m", inside,
                              f"in [-l_f, L_f] = [{-foot.heel:g}, {foot.cop_end:g}] "
                              "(by construction of eq. 15)")
        out = [
            Check("min vertical ground reaction", ry_min, "N", ry_min > 0.0, "> 0 (no take-off)"),
            Check("min swing-foot clearance", clear_min, "m", clear_min > -tol,
                  f"> {-tol:g} over 0 < t < T (swing foot above the ground)"),
            Check("swing knee bends forward", float(th4[inner].min()), "deg", bool(th4[inner].min() >= -0.5)
                  and feat.swing_knee_max > 0.0, "flexion >= 0 over 0 < t < T"),
            cop_check,
        ]
        mu = self.options.friction
        out.append(Check("friction coefficient needed (single support)", mu_need, "",
                         True if mu is None else mu_need <= mu,
                         "informative" if mu is None else f"<= mu = {mu:g}"))
        return out

    # -- whole gait ------------------------------------------------------------------------------
    def solve(self, spec: GaitSpec, warm: Array | BVPResult | None = None, *,
              fallback: Fallback = Fallback.CONTINUATION, max_step: float | None = None,
              min_step: float | None = None) -> GaitResult:
        """BVP + checks + double support + energy for this case at ``spec``.

        ``warm``: a neighbouring solution or initial rates (default: :attr:`last`, this solver's last
        solution). With the defaults the BVP is :meth:`solve_bvp`'s (the warm start, then the cold
        seeds, then the continuation from the reference point). With ``fallback`` NONE or a
        ``max_step``, the gait is first continued from ``warm`` (a :class:`BVPResult`) by
        :meth:`continue_to` (one step, or equal steps of at most ``max_step``; ``min_step``: refined on
        failure) and re-solved at ``spec`` from there; if that fails, ``Fallback.NONE`` returns the
        failure (BVP_FAILED), any other fallback :meth:`solve_bvp` from ``warm`` with it.
        """
        spec.validate_for(self.model)
        warm = warm if warm is not None else self.last
        if max_step is None and fallback is not Fallback.NONE:
            return self._gait(spec, self.solve_bvp(spec, warm, fallback))
        if not isinstance(warm, BVPResult):
            raise ParameterError("a continuation starts from a neighbouring solution (a BVPResult), got "
                                 f"{type(warm).__name__}.")
        reached = self.continue_to(spec, warm, math.inf if max_step is None else max_step, min_step=min_step)
        if reached.success:
            res = self._gait(spec, self.solve_bvp(spec, reached))
            if res.bvp.success or fallback is Fallback.NONE:
                return res
        elif fallback is Fallback.NONE:
            return GaitResult(self.case, spec, False, GaitStatus.BVP_FAILED, reached.message, reached)
        return self._gait(spec, self.solve_bvp(spec, warm, fallback))

    def solve_from_reference(self, spec: GaitSpec, max_step: float = REFERENCE_STEP) -> GaitResult:
        """The gait at ``spec`` followed from the reference point (:data:`REFERENCE_POINT`, where the
        seeds reach the human-like branch) in equal (L, T) steps of at most ``max_step`` (m, s) by
        :meth:`solve` (``max_step``), without cold seeds at ``spec``; if that fails, :meth:`solve`'s
        default path. The same branch a cold :meth:`solve` reports, usually faster (no seeds at ``spec``).
        """
        L0, T0 = REFERENCE_POINT
        ref_spec = replace(spec, step_length=L0, step_duration=T0)
        if ref_spec == spec:
            return self.solve(spec)
        ref = self.solve(ref_spec)
        if not ref.bvp.success:
            return self.solve(spec)
        return self.solve(spec, ref.bvp, max_step=max_step)

    def _gait(self, spec: GaitSpec, bvp: BVPResult) -> GaitResult:
        """The whole gait from the solved (or failed) BVP at ``spec``."""
        if not bvp.success:
            return GaitResult(self.case, spec, False, GaitStatus.BVP_FAILED, bvp.message, bvp)
        w0 = bvp.w0
        final = self.integrate(spec, w0)[0]
        n = self.dyn.n
        S = self.dyn.S
        q0, _, _ = self.boundary(spec)
        x_T, v_b = self.biped.full_state(S @ final[:n], S @ final[n:2 * n])
        _, v_next = self.biped.full_state(q0, S @ w0)
        v_a = swap_legs(v_next)
        traj = self.trajectory(spec, w0)
        assert bvp.features is not None
        checks = self.checks(spec, traj, bvp.features)
        ds = solve_double_support(self.biped, x_T, v_b, v_a, DSOptions(friction=self.options.friction))
        W_ss = float(final[2 * n])
        ok = ds.success
        result = GaitResult(
            self.case, spec, ok, GaitStatus.OK if ok else GaitStatus.DS_FAILED,
            "solved" if ok else ds.message, bvp, W_ss=W_ss, W_ds=ds.W_ds if ok else float("nan"),
            W=W_ss + ds.W_ds if ok else float("nan"), checks=checks, admissible=all(c.passed for c in checks),
            ds=ds, trajectory=traj, x_T=x_T, v_b=v_b, v_a=v_a,
            friction_needed_ss=checks[-1].value, max_brake_torque=float(np.abs(traj.gamma1).max()))
        if ds.status is DSStatus.INFEASIBLE:
            result.message = ds.message
        return result


@dataclass(frozen=True)
class Touchdown:
    """How a solved gait's swing ankle reaches the ground: the deepest dip below its ground height
    (``dip`` m, negative = below, at ``t_dip`` s: the vertex of the parabola through the lowest of the
    solver's samples and its neighbours when it lies between them, else that sample; > 0 for a foot that
    clears the ground: its lowest inner sample, next to t = 0 or T), how long it stays
    below (``below`` s), its vertical velocity at T (``v_T`` m/s, > 0 = rising: a dip is forced) and that
    velocity's two terms, the shins' and the thighs' (m/s; with straight legs sin(alpha) l_s (q1' + q4')
    and sin(alpha) l_t (q2' + q3')), and the swing knee's flexion rate at T (``knee_rate`` rad/s, < 0 =
    extending)."""

    dip: float
    t_dip: float
    below: float
    v_T: float
    v_shins: float
    v_thighs: float
    knee_rate: float


def touchdown(result: GaitResult, model: ModelParams) -> Touchdown | None:
    """The touchdown of a solved gait (None without a trajectory): with both legs straight at T its
    vertical velocity is sin(alpha) [l_s (q1' + q4') + l_t (q2' + q3')] (exo_core.studies.clearance)."""
    tr = result.trajectory
    if tr is None:
        return None
    c = tr.clearance
    inner = c[1:-1]
    k = int(inner.argmin()) + 1
    dt = float(tr.t[1] - tr.t[0])
    curv = c[k - 1] - 2.0 * c[k] + c[k + 1]  # the parabola through the lowest sample and its neighbours
    dip, t_dip = float(c[k]), float(tr.t[k])
    if curv > 0.0 and abs(c[k - 1] - c[k + 1]) <= 2.0 * curv:  # its vertex between the neighbours
        dip -= float((c[k - 1] - c[k + 1]) ** 2 / (8.0 * curv))
        t_dip += float(dt * (c[k - 1] - c[k + 1]) / (2.0 * curv))
    q, w = tr.q[-1], tr.qdot[-1]
    ls, lt = model.human.shin.length, model.human.thigh.length
    shins = ls * (math.sin(q[3]) * w[3] - math.sin(q[0]) * w[0])  # legs straight: sin(alpha) l_s (q1 + q4)
    thighs = lt * (math.sin(q[2]) * w[2] - math.sin(q[1]) * w[1])
    return Touchdown(dip, t_dip, float((inner < 0.0).sum() * dt), shins + thighs, shins, thighs,
                     float(w[2] - w[3]))


def knee_free_start(locked: BVPResult) -> Array:
    """Initial rates for the knee-free walker (``Case.ALONE``) from a solution of the locked-knee one
    (``Case.EXO``) at the same (L, T): the stance shin and thigh both at the locked leg's rate (the knee
    starts straight and stays so at first), the other rates as they are. A warm start like any other
    (:meth:`GaitSolver.solve`): kept only if it reaches the human-like branch, the seeds follow if not."""
    stance, thigh, shin, trunk = np.asarray(locked.w0, float)
    return np.array([stance, stance, thigh, shin, trunk])


def compare(model: ModelParams, spec: GaitSpec, options: SolverOptions | None = None) -> Comparison:
    """Solve both cases at ``spec``: the exoskeleton walker first, then the biped alone warm-started from
    its solution (:func:`knee_free_start`): the human-like solution the biped's cold seeds reach, in a
    fraction of their time (most seeds converge on another branch first)."""
    exo = GaitSolver(model, Case.EXO, options).solve(spec)
    alone = GaitSolver(model, Case.ALONE, options)
    return Comparison(alone.solve(spec, knee_free_start(exo.bvp) if exo.bvp.success else None), exo)


def follow_path(path: Iterable[tuple[GaitSolver, GaitSpec]], start: BVPResult, *,
                fallback: Fallback = Fallback.NONE, skip_failures: bool = False) -> BVPResult:
    """A solution followed along ``path``, points (walker, gait) each solved by
    :meth:`GaitSolver.solve_bvp` (with ``fallback``) warm-started from the previous point's solution.

    Returns the solution at the last point; the first failure (``skip_failures`` False); or, with
    ``skip_failures``, the last solution found, every point that fails (or whose solve raises) passed
    over, ``start`` if none solved. The walkers may differ along the path (e.g. a payload changing in
    steps): each solution seeds the next walker's multiple shooting.
    """
    prev = start
    for solver, spec in path:
        if not skip_failures:
            prev = solver.solve_bvp(spec, prev, fallback)
            if not prev.success:
                return prev
            continue
        try:
            out = solver.solve_bvp(spec, prev, fallback)
        except Exception:  # a numerical crash on the way: keep the last solution
            continue
        if out.success:
            prev = out
    return prev


def chain_order(points: Sequence[Sequence[float]], anchor: Sequence[float] = REFERENCE_POINT
                ) -> tuple[int, list[int], list[int]]:
    """The order in which a chain of points is solved, each warm-started from its solved neighbour:
    (start, upward indices, downward indices). The start is the point nearest ``anchor`` (the sum of
    the coordinates' absolute differences; the first of equals), default the reference point
    (L, T), where the seeds reach the human-like branch; then the points after it in order, and the
    points before it in reverse order."""
    start = min(range(len(points)),
                key=lambda i: (sum(abs(p - a) for p, a in zip(points[i], anchor, strict=True)), i))
    return start, list(range(start + 1, len(points))), list(range(start - 1, -1, -1))
