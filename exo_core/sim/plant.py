"""The simulated plant: the walker's hybrid dynamics in simulated time, driven by knee-brake commands.

Hybrid pieces, named apart:

* **flow** (:meth:`Plant.flow_accel`): the single support on the stance foot, on the *free*
  5-angle pinned chain (both knees free) with a Lagrange multiplier per locked knee, so a brake
  may lock a knee at any angle, not only straight. The multiplier is the brake torque. The human's
  only torque is the stance ankle torque of the COP law (eqs. 15-17) of the plan's step duration.
  RK4 with the plan's step, so with the plan's brake pattern the plant retraces the plan.
  The NumPy methods here (:meth:`Plant.flow_accel`, ``_rk4``, ``_touching``, ``_locate``,
  ``_fall_reason``) are the definition; by default (``Plant(..., compiled=True)``) the plant runs
  the same arithmetic compiled (:mod:`exo_core.sim.fastplant`): every sub-step of one :meth:`Plant.advance`
  (RK4, guard, fall checks) is one call into machine code, and the events are handled here.
* **brakes** (:class:`~exo_core.devices.profiles.BrakeProfile`): a lock command takes effect
  ``engage_delay`` later, a release ``release_delay`` later, each varied by up to ``jitter`` of itself
  (seeded: ``seed``); a knee locked while it moves is stopped by an inelastic brake impulse
  (kinetic-energy metric projection, angular momentum about the stance ankle conserved); the energy
  it dissipates is reported, it is not the human's. A locked knee asked for more than
  ``holding_torque`` (checked at the end of every :meth:`Plant.advance`) slips: the plant reports
  ``BRAKE_SLIP`` and the knee is free until the next lock command (pessimistic: a slipping friction
  brake would still resist with its holding torque). Impulsive brake loads at impacts are not limited.
* **guard** (:meth:`Plant.touchdown_witness`): touchdown when the swing ankle reaches the plan's
  step length at ground height (``d >= L`` with ``y <= l_y``), or goes deeper than
  ``scuff_depth`` below its ground height anywhere (an early contact, a stumble). A shallower dip
  is *scuffing* (the sole slides over the floor) and is ignored: the paper's solution itself dips
  1.3-2.5 mm below the ground just before T (README, findings), so a pure height guard would end
  every step ~10 ms early. The crossing time is located by bisection within the RK4 step.
* **reset map** (:meth:`Plant.impact`): the instantaneous double support with the brakes then in
  force (:class:`~exo_core.dynamics.double_support.DSBrakes`). ``ADAPTIVE`` (default): the human re-solves
  the double support on the actual pre-impact state towards the plan's post-impact joint rates
  (made consistent with the new stance foot), so velocity errors do not accumulate. ``OPEN_LOOP``:
  the human applies the planned joint impulses whatever the state; the ground and brake impulses
  follow from the contacts; each step reports its distance from the planned orbit.
* **fall**: the plant stops and says why when the stance knee buckles beyond
  ``fall_knee_bend``, the hip drops below ``fall_hip_fraction`` of the leg length, the stance
  foot would leave the ground (r_y < 0), the trunk tips beyond 60 deg, no touchdown comes within
  ``max_step_factor`` T, or the human cannot produce the double support. It never keeps walking
  silently.

Coordinates are the stance frame of :mod:`exo_core.model.biped`: q = (stance shin, stance thigh, swing
thigh, swing shin, trunk), absolute angles from the upward vertical; the stance ankle sits at
(ankle_x, l_y) in the world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import ClassVar

import numpy as np

from exo_core.common.config import check, param
from exo_core.common.errors import ExoError, ParameterError
from exo_core.common.types import Leg
from exo_core.devices.profiles import BrakeProfile
from exo_core.dynamics.double_support import (
    FEASIBILITY_TOL,
    DSBrakes,
    DSOptions,
    DSResult,
    DSStatus,
    joint_energy,
    solve_double_support,
)
from exo_core.dynamics.single_support import StanceDynamics, psi_coeffs
from exo_core.gait.solver import SCUFF_DEPTH, BVPResult, GaitResult, GaitSolver
from exo_core.model.biped import D_MATRIX, Array, Biped, Case, swap_legs, up
from exo_core.sim import fastplant as fp

#: Rows C with C qdot = 0 for a locked knee: stance knee (theta1 = q2 - q1), swing knee (theta4 = q3 - q4).
#: They equal the columns of D for Gamma1 and Gamma4, so the multipliers are the brake torques.
KNEE_ROW = {"stance": D_MATRIX[:5, 0], "swing": D_MATRIX[:5, 3]}


class ImpulseMode(Enum):
    """How the simulated human chooses its double-support impulses at each touchdown."""

    #: re-plan the next single support from the actual configuration, then solve the double
    #: support on the actual pre-impact state towards that plan's initial rates (default)
    ADAPTIVE = "adaptive"
    #: solve the double support on the actual pre-impact state towards the *planned* initial rates
    #: (velocity errors are reset, configuration errors are not: they grow along the unstable orbit)
    RESOLVE = "resolve"
    #: apply the planned impulses, whatever the state
    OPEN_LOOP = "open_loop"


class PlantEventKind(Enum):
    """What :meth:`Plant.advance` reports."""

    TOUCHDOWN = "touchdown"  # the guard fired; the impact waits for the next advance() or impact()
    IMPACT = "impact"  # the double support was applied; the landing leg is the stance leg now
    KNEE_LOCKED = "knee_locked"
    KNEE_UNLOCKED = "knee_unlocked"
    BRAKE_IMPULSE = "brake_impulse"  # a locked knee was moving and the brake stopped it
    BRAKE_SLIP = "brake_slip"  # a locked knee needed more than the holding torque: the knee is free
    PUSH_OFF = "push_off"  # the delayed T^+ sub-phase after the trailing knee's release
    START = "start"  # end of the standing phase: weight on the first stance foot
    FALL = "fall"


@dataclass(frozen=True)
class PlantConfig:
    """Parameters of the simulated plant (angles in radians)."""

    #: Parameters of earlier versions, refused with the hint (``exo_nodes.runtime.parameters``).
    RENAMED: ClassVar[dict[str, tuple[str, float]]] = {"fall_knee_flexion": ("fall_knee_bend",
                                                                             math.pi / 180.0)}

    brakes: BrakeProfile = param(BrakeProfile(), "the knee brakes: delays, jitter, holding torque")
    seed: int = param(0, "seed of the brakes' delay jitter (and, in the plant node, of the sensors' noise)",
                      "", 0, 2**31 - 1)
    scuff_depth: float = param(SCUFF_DEPTH, "swing-ankle dip below its ground height ignored as scuffing",
                               "m", 0.0, 0.05)
    min_swing_fraction: float = param(0.5, "no touchdown before this fraction of the plan's T", "", 0.0, 1.0)
    max_step_factor: float = param(1.5, "no touchdown within this many times T is a fall", "", 1.0, 10.0)
    fall_knee_bend: float = param(math.radians(30.0), "a stance knee bent beyond this has buckled: a fall",
                                  "rad", math.radians(1.0), math.radians(120.0))
    fall_hip_fraction: float = param(0.7, "hip below this fraction of the leg length: a fall", "", 0.1, 1.0)
    impulses: ImpulseMode = param(ImpulseMode.ADAPTIVE, "the human's double-support impulses")
    stand_time: float = param(1.0, "standing still in double support before the first step (a brake "
                              "logic must see a consistent contact pattern before it frees a knee)", "s",
                              0.0, 600.0)
    max_release_wait: float = param(0.25, "after an impact, the longest wait for the trailing knee's release "
                                    "before it is a fall", "s", 0.0, 5.0)
    friction: float | None = param(None, "mu of the floor for the re-solved double support (None: no cone)",
                                   "", 0.0, 10.0)


@dataclass(frozen=True)
class PlantEvent:
    """Something that happened at simulated time ``time`` (s)."""

    time: float
    kind: PlantEventKind
    leg: Leg | None
    message: str


#: theta (joint vector of eq. 4) in the next step's labelling -> in the touchdown labelling (legs swapped)
SWAP_JOINTS = [3, 2, 1, 0, 5, 4]


@dataclass(frozen=True)
class AppliedDS:
    """The double support as the plant applied it, in the labelling at touchdown (leg 1 trailing,
    leg 2 landing; joints of eq. 4: knee1, hip1, hip2, knee2, ankle1, ankle2).

    ``rates`` the joint rates (6,) rad/s before T^-, after T^-, after the impact, before T^+ and after
    T^+ (before T^+ differs from after the impact when the human waited for the trailing knee's
    release); ``impulses_minus`` / ``impulses_plus`` the human's joint impulses (6,) N*m*s (brake
    impulses excluded); times in s; energies in J (W_wait: the stance ankle's work while waiting).
    """

    t_touchdown: float
    t_push_off: float
    rates: tuple[Array, Array, Array, Array, Array]
    impulses_minus: Array
    impulses_plus: Array
    W_minus: float
    W_wait: float
    W_plus: float


@dataclass(frozen=True)
class StepRecord:
    """One completed step: single support on ``stance`` from t_start to t_end (s), then the impact.

    Energies in J (the human's: W_ss of the ankle torque, eq. 31; W_ds of the double support);
    ``brake_loss`` is kinetic energy the brakes dissipated locking moving knees (J, not the
    human's); ``drift`` the distance of the step's initial state from the plan's (rad, rad/s, inf
    norm); ``step_length`` the ankle-to-ankle distance at touchdown (m).
    """

    index: int
    stance: Leg
    t_start: float
    t_end: float
    W_ss: float
    W_ds: float
    ds_status: DSStatus
    brake_loss: float
    drift: float
    step_length: float
    ds: DSResult | None = None
    applied: AppliedDS | None = None

    @property
    def W(self) -> float:
        """W_ss + W_ds, J."""
        return self.W_ss + self.W_ds


@dataclass
class PlantSample:
    """What the plant shows at one instant (for the node's messages).

    ``theta`` the six joint angles of eq. 4 per side (rad), ``theta_dot`` their rates (rad/s),
    ``effort`` their torques (N*m: brake torques on locked knees, the stance ankle torque, zero at
    the hips of a ballistic step); ``ground`` the ground reaction on each foot (fx, fy) in N;
    ``points`` the stick figure in the world (m).
    """

    time: float
    stance: Leg
    theta: dict[str, float]
    theta_dot: dict[str, float]
    effort: dict[str, float]
    ground: dict[Leg, tuple[float, float]]
    locked: dict[Leg, bool]
    points: dict[str, tuple[float, float]]
    fallen: str | None


@dataclass
class _State:
    t: float
    t_step: float
    stance: Leg
    q: Array
    w: Array
    ankle_x: float
    W_ss: float = 0.0
    brake_loss: float = 0.0
    locked: dict[Leg, bool] = field(default_factory=lambda: {Leg.LEFT: True, Leg.RIGHT: True})
    pending: dict[Leg, tuple[float, bool]] = field(default_factory=dict)  # leg -> (when, locked) in effect
    fallen: str | None = None
    step_start_time: float = 0.0
    drift: float = 0.0
    touchdown_pending: bool = False
    standing: bool = False
    awaiting_release: bool = False  # after an impact with the trailing knee still braked
    wait_since: float = 0.0
    W_wait: float = 0.0  # ankle work while waiting, J (the human's; added to the step's W_ds)
    locked_at_touchdown: dict[Leg, bool] = field(default_factory=dict)


class Plant:
    """The walker in simulated time (see module docstring).

    ``solver`` is the planner's :class:`GaitSolver` (model, case, integrator grid); ``plan`` the
    step it solved. The exoskeleton case obeys :meth:`command_brake`; the biped alone has no
    brakes (commands are ignored). The walk starts at the plan's initial state on the left foot
    with both brakes locked except the swing knee (as the brake logic holds them in single support).
    ``compiled`` False integrates with the NumPy definition instead of :mod:`exo_core.sim.fastplant`
    (the tests' reference and the benchmark's baseline).
    """

    def __init__(self, solver: GaitSolver, plan: GaitResult, config: PlantConfig | None = None,
                 compiled: bool = True) -> None:
        self.config = config or PlantConfig()
        check(self.config)
        if solver.model.pointed_feet:
            raise ParameterError("the plant simulates flat feet only (feet: flat); the pointed-feet model is "
                                 "for the gait solver and the studies.")
        self.solver = solver
        self.biped = solver.biped
        self.dyn = StanceDynamics.of(self.biped, knee_locked=False)
        self.compiled = compiled
        chain = self.dyn.chain
        self._mu = np.ascontiguousarray(chain.mu, dtype=float)
        psi = psi_coeffs(solver.model.contact_foot.psi_mid)
        self._con = np.ascontiguousarray(np.vstack([chain.beta, chain.inertia, psi]), dtype=float)
        self._C: dict[tuple[Leg, bool, bool], Array] = {}  # constraint rows per (stance, locked L, R)
        self._y = np.zeros(13)  # fastplant.run's state vector
        self._out = np.zeros(4)
        self.exo = solver.case is Case.EXO
        self.steps: list[StepRecord] = []
        self._ds_last: dict[DSBrakes, DSResult] = {}  # last double support per brake pattern (warm starts)
        self._events: list[PlantEvent] = []  # reported by the next advance()
        self._rng = np.random.default_rng(self.config.seed)  # the brakes' delay jitter
        self.set_plan(plan)
        # the push-off from standing (no energy counted; ``applied`` the double support "from rest")
        self.start: StepRecord | None = None
        q0, _, _ = solver.boundary(plan.spec)
        if self.config.stand_time > 0.0:
            # standing in the touchdown posture of a virtual step on the right foot: the right foot
            # behind, the left L in front; at stand_time the human pushes off into the plan's first
            # step on the left foot (the reset map from rest)
            q_stand = swap_legs(q0)
            self._s = _State(0.0, 0.0, Leg.RIGHT, q_stand, np.zeros(5), -plan.spec.step_length)
            self._s.standing = True
            self._s.locked = {Leg.LEFT: self.exo, Leg.RIGHT: self.exo}
        else:
            self._s = _State(0.0, 0.0, Leg.LEFT, q0.copy(), self._planned_w0(), 0.0)
            self._s.locked = {Leg.LEFT: self.exo, Leg.RIGHT: False}

    # -- plan ---------------------------------------------------------------------------------
    def set_plan(self, plan: GaitResult) -> None:
        """Follow ``plan`` from the next step on (the current step keeps its COP law)."""
        if not plan.success or plan.ds is None:
            raise ExoError(f"the plant needs a solved gait, got: {plan.message}")
        self._next_plan = plan
        self._replans: list[BVPResult] = []  # the last re-planned steps (warm starts of the next re-plans)
        if not hasattr(self, "plan"):
            self._adopt_plan()

    def _adopt_plan(self) -> None:
        self.plan = self._next_plan
        T = self.plan.spec.step_duration
        self.h = T / self.solver.nsteps(T)
        cfg, b = self.config, self.biped
        # the foot of the flow's COP law and of the stance ankle's height (the zero foot of a model with
        # pointed feet, where the model has one), as StanceDynamics and Biped.hip_from_stance take it
        foot = getattr(b.model, "contact_foot", b.model.foot)
        self._prm = fp.params(self.dyn.chain.g, self.dyn.chain.total_mass, foot.heel, foot.cop_end,
                              foot.ankle_height, T, b.l_shin, b.l_thigh, self.plan.spec.step_length,
                              cfg.scuff_depth, cfg.min_swing_fraction * T, math.degrees(cfg.fall_knee_bend),
                              cfg.fall_hip_fraction * b.leg_length, cfg.max_step_factor * T,
                              cfg.max_release_wait, b.model.foot.ankle_height)

    def _planned_w0(self) -> Array:
        return np.asarray(self.solver.dyn.S @ self.plan.bvp.w0, float)

    # -- brakes -------------------------------------------------------------------------------
    def command_brake(self, leg: Leg, locked: bool) -> None:
        """A brake command at the current simulated time: it takes effect ``engage_delay`` (a lock) or
        ``release_delay`` (a release) later, with the jitter; a command against one still in progress
        cancels it (the brake stays as it is)."""
        s = self._s
        if not self.exo:
            return
        pending = s.pending.get(leg)
        if pending is not None and pending[1] != locked:
            del s.pending[leg]  # the opposite command was still in progress
            return
        if pending is not None or s.locked[leg] == locked:
            return
        b = self.config.brakes
        delay = b.engage_delay if locked else b.release_delay
        if delay > 0.0 and b.jitter > 0.0:
            delay *= 1.0 + b.jitter * float(self._rng.uniform(-1.0, 1.0))
        if delay > 0.0:
            s.pending[leg] = (s.t + delay, locked)
        elif not locked:
            s.locked[leg] = False
            self._events.append(PlantEvent(s.t, PlantEventKind.KNEE_UNLOCKED, leg,
                                           f"{leg.value} knee released ({self._role(leg)} leg)"))
        else:
            s.pending[leg] = (s.t, True)

    def _role(self, leg: Leg) -> str:
        return "stance" if leg is self._s.stance else "swing"

    def _constraints(self) -> Array:
        rows = [KNEE_ROW[self._role(leg)] for leg in (Leg.LEFT, Leg.RIGHT) if self._s.locked[leg]]
        return np.array(rows).reshape(-1, 5)

    def _constraints_cached(self) -> Array:
        """:meth:`_constraints` (C-contiguous, shared: not to be modified)."""
        s = self._s
        key = (s.stance, s.locked[Leg.LEFT], s.locked[Leg.RIGHT])
        C = self._C.get(key)
        if C is None:
            C = self._C[key] = np.ascontiguousarray(self._constraints(), dtype=float)
        return C

    def _engage_due_brakes(self, events: list[PlantEvent]) -> None:
        """Mark the knees whose engagement time has come as locked (the impulse that stops them is
        applied by :meth:`_hold_locked` before the next flow step, or is part of the impact)."""
        s = self._s
        if not s.pending:
            return
        for leg, (when, locked) in sorted(s.pending.items(), key=lambda kv: kv[1][0]):
            if when <= s.t + 1e-12:
                del s.pending[leg]
                s.locked[leg] = locked
                kind, what = ((PlantEventKind.KNEE_LOCKED, "locked") if locked
                              else (PlantEventKind.KNEE_UNLOCKED, "released"))
                events.append(PlantEvent(s.t, kind, leg, f"{leg.value} knee {what} ({self._role(leg)} leg)"))

    def _hold_locked(self, events: list[PlantEvent]) -> None:
        """A locked knee that still moves is stopped by an inelastic brake impulse (loss reported)."""
        loss = self._lock_impulse()
        if loss > 0.0:
            self._s.brake_loss += loss
            events.append(PlantEvent(self._s.t, PlantEventKind.BRAKE_IMPULSE, None,
                                     f"the brakes stopped a moving knee: {loss:.3g} J dissipated"))

    def _lock_impulse(self) -> float:
        """Stop the locked knees' relative motion inelastically; returns the kinetic energy lost, J."""
        s = self._s
        C = self._constraints()
        if not len(C) or np.abs(C @ s.w).max() < 1e-12:
            return 0.0
        M = self.dyn.chain.mass_matrix(s.q)
        w_new = lock_projection(M, C, s.w)
        loss = 0.5 * float(s.w @ M @ s.w - w_new @ M @ w_new)
        s.w = w_new
        return loss

    # -- flow ---------------------------------------------------------------------------------
    def flow_accel(self, t_step: float, q: Array, w: Array, C: Array) -> tuple[Array, Array, Array, float]:
        """(accelerations (5,), brake torques of the rows of C, ground reaction (2,), Gamma5)."""
        M, rhs, k, k0 = self.dyn.folded(t_step, q, w, self.plan.spec.step_duration)
        m = len(C)
        if m:
            K = np.zeros((5 + m, 5 + m))
            K[:5, :5] = M
            K[:5, 5:] = -C.T
            K[5:, :5] = C
            sol = np.linalg.solve(K, np.concatenate([rhs, np.zeros(m)]))
            a, lam = sol[:5], sol[5:]
        else:
            a, lam = np.linalg.solve(M, rhs), np.zeros(0)
        return a, lam, self.dyn.ground_reaction(q, w, a), float(k @ a + k0)

    def _rk4(self, q: Array, w: Array, t: float, h: float, C: Array) -> tuple[Array, Array, float]:
        def f(tt: float, qq: Array, ww: Array) -> tuple[Array, Array, float]:
            a, _, _, g5 = self.flow_accel(tt, qq, ww, C)
            return ww, a, abs(g5 * ww[0])

        k1 = f(t, q, w)
        k2 = f(t + h / 2, q + h / 2 * k1[0], w + h / 2 * k1[1])
        k3 = f(t + h / 2, q + h / 2 * k2[0], w + h / 2 * k2[1])
        k4 = f(t + h, q + h * k3[0], w + h * k3[1])
        q_new = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        w_new = w + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return q_new, w_new, h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])

    # -- guard --------------------------------------------------------------------------------
    def touchdown_witness(self, q: Array) -> tuple[float, float]:
        """(height of the swing ankle above l_y, its distance ahead of the stance ankle), m."""
        x, y = self.dyn.swing_ankle(q)
        return float(y - self.biped.model.foot.ankle_height), float(x)

    def _touching(self, q: Array) -> bool:
        g, d = self.touchdown_witness(q)
        return (g <= -self.config.scuff_depth
                or (g <= fp.GROUND_TOL and d >= self.plan.spec.step_length - 1e-9))

    # -- fall ---------------------------------------------------------------------------------
    def _fall_reason(self, q: Array, r: Array) -> str | None:
        cfg = self.config
        flex = math.degrees(q[1] - q[0])
        if abs(flex) > math.degrees(cfg.fall_knee_bend):
            return self._fall_text(fp.FALL_KNEE, flex)
        hip_y = float(self.biped.hip_from_stance(q)[1])
        if hip_y < cfg.fall_hip_fraction * self.biped.leg_length:
            return self._fall_text(fp.FALL_HIP, hip_y)
        if r[1] < 0.0:
            return self._fall_text(fp.FALL_LIFT, float(r[1]))
        if abs(math.degrees(q[4])) > 60.0:
            return self._fall_text(fp.FALL_TRUNK, math.degrees(q[4]))
        if self._s.t_step > cfg.max_step_factor * self.plan.spec.step_duration:
            return self._fall_text(fp.FALL_NO_TOUCHDOWN, self._s.t_step)
        return None

    def _fall_text(self, code: int, value: float) -> str:
        """Why the walker fell, from a fall code of :mod:`exo_core.sim.fastplant` and the value that tripped
        it."""
        cfg = self.config
        stance = self._s.stance
        if code == fp.FALL_KNEE:
            return (f"the {stance.value} (stance) knee buckled: {value:.1f} deg "
                    f"(limit {math.degrees(cfg.fall_knee_bend):.3g} deg)")
        if code == fp.FALL_HIP:
            return f"the hip dropped to {value:.3f} m"
        if code == fp.FALL_LIFT:
            if self.exo and not self._s.locked[stance]:
                return (f"the {stance.value} (stance) knee is free under load and buckles: the "
                        f"stance foot would leave the ground (vertical reaction {value:.1f} N)")
            return f"the stance foot would leave the ground (vertical reaction {value:.1f} N)"
        if code == fp.FALL_TRUNK:
            return f"the trunk tipped over ({value:.1f} deg)"
        if code == fp.FALL_NO_TOUCHDOWN:
            return (f"no touchdown within {cfg.max_step_factor:g} T = "
                    f"{cfg.max_step_factor * self.plan.spec.step_duration:.3f} s")
        if code == fp.FALL_RELEASE:
            return (f"the {stance.other.value} knee was not released within "
                    f"{cfg.max_release_wait:g} s of the impact")
        raise ValueError(f"unknown fall code {code}")

    # -- stepping -----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time, s."""
        return self._s.t

    @property
    def fallen(self) -> str | None:
        """Why the walker fell, or None."""
        return self._s.fallen

    @property
    def stance(self) -> Leg:
        """The current stance leg."""
        return self._s.stance

    def locked(self, leg: Leg) -> bool:
        """Whether that knee's brake holds now."""
        return self._s.locked[leg]

    def held(self, leg: Leg) -> bool:
        """Whether that knee's brake holds now, counting a change due now that takes effect with the next
        :meth:`advance` (a brake without delay)."""
        s = self._s
        pending = s.pending.get(leg)
        if pending is not None and pending[0] <= s.t + 1e-12:
            return pending[1]
        return s.locked[leg]

    def advance(self, duration: float) -> list[PlantEvent]:
        """Integrate ``duration`` seconds of simulated time (stops early at a fall)."""
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ExoError(f"duration must be a finite number of seconds >= 0, got {duration!r}.")
        events, self._events = self._events, []
        s = self._s
        t_end = s.t + duration
        if s.touchdown_pending and s.fallen is None:
            events.extend(self.impact())
        if s.standing:
            s.t = min(t_end, self.config.stand_time)
            self._engage_due_brakes(events)
            if s.t < self.config.stand_time - 1e-12:
                return events
            # weight onto the front (left) foot; the rear foot's knee must be freed before the push-off
            s.standing = False
            s.stance, s.ankle_x = Leg.LEFT, 0.0
            s.q = self.solver.boundary(self.plan.spec)[0]
            s.awaiting_release, s.wait_since, s.step_start_time = True, s.t, s.t
            events.append(PlantEvent(s.t, PlantEventKind.START, Leg.LEFT,
                                     "weight on the left foot: the first step starts when the right knee "
                                     "is free"))
        while s.fallen is None and s.t < t_end - 1e-12:
            self._engage_due_brakes(events)
            if s.awaiting_release and not s.locked[s.stance.other]:
                events.extend(self._push_off())
                if s.fallen is not None:
                    break
            if self.compiled:
                if self._flow_compiled(t_end, events):
                    break
                continue
            self._hold_locked(events)
            h = min(self.h, t_end - s.t)
            nxt = [when for when, _ in s.pending.values() if when > s.t]
            if nxt:
                h = min(h, min(nxt) - s.t)
            C = self._constraints()
            q, w, dW = self._rk4(s.q, s.w, s.t_step, h, C)
            if s.awaiting_release:  # both knees braked on the new stance foot, COP at the heel
                s.q, s.w, s.t, s.W_wait = q, w, s.t + h, s.W_wait + dW
                _, _, r, _ = self.flow_accel(0.0, s.q, s.w, C)
                why = self._fall_reason(s.q, r)
                if why is None and s.t - s.wait_since > self.config.max_release_wait:
                    why = self._fall_text(fp.FALL_RELEASE, s.t - s.wait_since)
                if why is not None:
                    s.fallen = why
                    events.append(PlantEvent(s.t, PlantEventKind.FALL, s.stance, why))
                continue
            swing_long_enough = s.t_step + h >= self.config.min_swing_fraction * self.plan.spec.step_duration
            if swing_long_enough and self._touching(q):
                h = self._locate(h, C)
                q, w, dW = self._rk4(s.q, s.w, s.t_step, h, C)
                s.q, s.w, s.t, s.t_step, s.W_ss = q, w, s.t + h, s.t_step + h, s.W_ss + dW
                self._touchdown(events)
                break
            s.q, s.w, s.t, s.t_step, s.W_ss = q, w, s.t + h, s.t_step + h, s.W_ss + dW
            _, _, r, _ = self.flow_accel(s.t_step, s.q, s.w, C)
            why = self._fall_reason(s.q, r)
            if why is not None:
                s.fallen = why
                events.append(PlantEvent(s.t, PlantEventKind.FALL, s.stance, why))
        self._check_slip(events)
        return events

    def _check_slip(self, events: list[PlantEvent]) -> None:
        """A locked knee whose brake torque exceeds the holding torque slips: it is free from now on."""
        s = self._s
        limit = self.config.brakes.holding_torque
        if (not self.exo or limit >= 1.0e6 or s.fallen is not None or s.standing or s.touchdown_pending
                or not (s.locked[Leg.LEFT] or s.locked[Leg.RIGHT])):
            return
        C = self._constraints_cached()
        if self.compiled:
            lam = fp.accel(s.t_step, s.q, s.w, C, self._mu, self._con, self._prm)[1]
        else:
            lam = self.flow_accel(s.t_step, s.q, s.w, C)[1]
        rows = [leg for leg in (Leg.LEFT, Leg.RIGHT) if s.locked[leg]]
        for leg, tau in zip(rows, lam, strict=True):
            if abs(float(tau)) > limit:
                s.pending.pop(leg, None)
                s.locked[leg] = False
                events.append(PlantEvent(s.t, PlantEventKind.BRAKE_SLIP, leg,
                                         f"{leg.value} knee brake slips: {abs(float(tau)):.0f} N*m needed, "
                                         f"holding torque {limit:g} N*m ({self._role(leg)} leg)"))

    def _touchdown(self, events: list[PlantEvent]) -> None:
        s = self._s
        s.touchdown_pending = True
        s.locked_at_touchdown = dict(s.locked)
        g, d = self.touchdown_witness(s.q)
        swing = s.stance.other
        events.append(PlantEvent(s.t, PlantEventKind.TOUCHDOWN, swing,
                                 f"{swing.value} foot down at step length {d:.4f} m "
                                 f"(ankle {1e3 * g:+.2f} mm) after {s.t_step:.4f} s"))

    def _flow_compiled(self, t_end: float, events: list[PlantEvent]) -> bool:
        """The loop body of :meth:`advance` compiled: every sub-step up to ``t_end`` or the next brake
        engagement in one call of :func:`exo_core.sim.fastplant.run`, brake impulses applied here when it
        asks for one. True when the flow stopped at a touchdown or a fall."""
        s = self._s
        y = self._y
        check_first = True
        while True:
            t_stop = t_end
            if s.pending:
                for when, _ in s.pending.values():
                    if s.t < when < t_stop:
                        t_stop = when
            awaiting = s.awaiting_release
            y[:5] = s.q
            y[5:10] = s.w
            y[fp.Y_T], y[fp.Y_TSTEP], y[fp.Y_W] = s.t, s.t_step, s.W_wait if awaiting else s.W_ss
            status = fp.run(y, self._constraints_cached(), t_stop, self.h, awaiting, check_first,
                            s.wait_since, self._mu, self._con, self._prm, self._out)
            s.q, s.w = y[:5].copy(), y[5:10].copy()
            s.t, s.t_step = float(y[fp.Y_T]), float(y[fp.Y_TSTEP])
            if awaiting:
                s.W_wait = float(y[fp.Y_W])
            else:
                s.W_ss = float(y[fp.Y_W])
            if status != fp.IMPULSE:
                break
            self._hold_locked(events)
            check_first = False
        if status == fp.TOUCHDOWN:
            self._touchdown(events)
            return True
        if status == fp.FALL:
            s.fallen = self._fall_text(int(self._out[0]), float(self._out[1]))
            events.append(PlantEvent(s.t, PlantEventKind.FALL, s.stance, s.fallen))
            return True
        return False

    def _locate(self, h: float, C: Array) -> float:
        """Smallest sub-step (bisection, 1e-9 s) after which the guard holds."""
        s = self._s
        lo, hi = 0.0, h
        while hi - lo > 1e-9:
            mid = 0.5 * (lo + hi)
            if self._touching(self._rk4(s.q, s.w, s.t_step, mid, C)[0]):
                hi = mid
            else:
                lo = mid
        return hi

    # -- reset map ----------------------------------------------------------------------------
    @property
    def awaiting_release(self) -> bool:
        """True between an impact and the push-off that waits for the trailing knee's release."""
        return self._s.awaiting_release

    @property
    def touchdown_pending(self) -> bool:
        """True between a TOUCHDOWN and its impact (a node publishes the contact and waits for the
        brake logic's answer here: the impact uses the brakes in force when it is applied)."""
        return self._s.touchdown_pending

    def impact(self) -> list[PlantEvent]:
        """The double support at the touchdown state; the swing leg becomes the stance leg."""
        s = self._s
        if not s.touchdown_pending:
            raise ExoError("impact() needs a pending touchdown (advance() stops at one).")
        s.touchdown_pending = False
        pre: list[PlantEvent] = []
        self._engage_due_brakes(pre)
        b = self.biped
        x, v_b = b.full_state(s.q, s.w)
        _, d = self.touchdown_witness(s.q)
        swing = s.stance.other
        mode = self.config.impulses
        # A contact-based brake logic frees the trailing knee only after its foot is seen unloaded,
        # i.e. after the impact: the human then waits for the release before its T^+ push-off.
        # Brake states: those at the guard hold through T^-; those when the impact is applied (after
        # the brake logic had the touchdown) through the impact and T^+.
        wait = self.exo and s.locked[s.stance] and not s.standing and mode is not ImpulseMode.OPEN_LOOP
        knee1_minus = s.locked_at_touchdown.get(s.stance, s.locked[s.stance])
        # a landing knee whose brake already held at the guard (locked in terminal swing) is held in T^- too
        knee2_minus = s.locked_at_touchdown.get(swing, False) and s.locked[swing]
        brakes = DSBrakes(knee1_minus, s.locked[swing], s.locked[swing], knee1_impact=wait,
                          knee2_minus=knee2_minus) if self.exo else DSBrakes(False, False, False)
        plan = self.plan
        # post-impact joint rates: the plan's, or re-planned from here (ADAPTIVE); consistent with the
        # new stance foot at the actual configuration
        q_next = swap_legs(s.q)
        w_next, replan_note = self._next_rates(self._next_plan, q_next, swap_legs(plan.v_a[:5]))
        _, v_next = b.full_state(q_next, w_next)
        v_a = swap_legs(v_next)
        D = D_MATRIX
        nan6 = np.full(6, np.nan)
        applied: AppliedDS | None = None
        if s.standing:
            # the start: the walker is set going at the first step's initial rates; the push-off
            # from standing (both feet pushing) is not one of the paper's phases and is not modelled
            v_after, W_ds, status, ok, ds = v_a, 0.0, DSStatus.OPTIMAL, True, None
            replan_note += "; start from standing (push-off not modelled, no energy counted)"
        elif mode is not ImpulseMode.OPEN_LOOP:
            # warm: the previous step's local minima with the same brakes, re-optimised exactly where
            # the state is close to theirs (a periodic walk); otherwise the global search
            ds = solve_double_support(b, x, v_b, v_a, DSOptions(friction=self.config.friction, brakes=brakes),
                                      previous=self._ds_last.get(brakes))
            if ds.minima:
                self._ds_last[brakes] = ds
            ok = ds.status is not DSStatus.INFEASIBLE
            v_after = (ds.v_plus if wait else ds.v_after) if ok else v_b
            W_ds = (float(ds.energy_minus.sum()) if wait else ds.W_ds) if ok else float("nan")
            status = ds.status
            if ok:
                im = np.array(ds.impulses_minus, float)
                ip = np.array(ds.impulses_plus, float)
                if brakes.knee1_minus:
                    im[0] = 0.0
                if brakes.knee2_plus:
                    ip[3] = 0.0
                th_p = D.T @ ds.v_plus
                applied = AppliedDS(s.t, float("nan") if wait else s.t,
                                    (D.T @ v_b, D.T @ ds.v_minus, th_p, nan6 if wait else th_p,
                                     nan6 if wait else D.T @ ds.v_after),
                                    im, nan6 if wait else ip, float(ds.energy_minus.sum()), 0.0,
                                    float("nan") if wait else float(ds.energy_plus.sum()))
            if wait and ok:
                replan_note += (f"; T^+ waits for the release of the {s.stance.value} knee "
                                f"(T^- {W_ds:.2f} J so far)")
        else:
            assert plan.ds is not None
            v_m, v_p, v_after, im, ip, W_m, W_p, ok = apply_planned_impulses(b, x, v_b, plan.ds, brakes)
            W_ds, status, ds = W_m + W_p, (DSStatus.OPTIMAL if ok else DSStatus.INFEASIBLE), None
            applied = AppliedDS(s.t, s.t, (D.T @ v_b, D.T @ v_m, D.T @ v_p, D.T @ v_p, D.T @ v_after), im, ip,
                                W_m, 0.0, W_p)
        record = StepRecord(len(self.steps), s.stance, s.step_start_time, s.t, s.W_ss, W_ds, status,
                            s.brake_loss, s.drift, d, ds, applied)
        if s.standing:
            self.start = record
            s.standing = False
        else:
            self.steps.append(record)
        held = ", ".join(f"{leg.value} knee {'locked' if s.locked[leg] else 'free'}"
                         for leg in (Leg.LEFT, Leg.RIGHT))
        events = pre + [PlantEvent(s.t, PlantEventKind.IMPACT, swing,
                             f"step {len(self.steps)} on the {s.stance.value} foot: W_ss {s.W_ss:.2f} J, "
                             f"W_ds {W_ds:.2f} J ({held} at the impact){replan_note}")]
        if not ok:
            why = ds.message if ds is not None else "a ground impulse would pull"
            s.fallen = f"the human cannot produce the double support from this state ({why})"
            events.append(PlantEvent(s.t, PlantEventKind.FALL, swing, s.fallen))
            return events
        # relabel: the landing leg is the new stance leg
        s.ankle_x += d
        s.q = q_next
        s.w = np.asarray(swap_legs(v_after[:5]), float)
        s.stance = swing
        s.t_step = 0.0
        s.W_ss = 0.0
        s.brake_loss = 0.0  # a brake still holding a knee the impulses moved acts at the next advance()
        s.step_start_time = s.t
        s.awaiting_release = wait
        s.wait_since = s.t
        if self._next_plan is not self.plan:
            self._adopt_plan()
        q0, _, _ = self.solver.boundary(self.plan.spec)
        s.drift = float(max(np.abs(s.q - q0).max(), np.abs(s.w - self._planned_w0()).max()))
        return events

    def _next_rates(self, plan: GaitResult, q: Array, planned: Array) -> tuple[Array, str]:
        """Initial rates (5,) of the next step from configuration q: re-planned from q (ADAPTIVE) or
        ``planned``; and a note for the event when a re-plan failed."""
        if self.config.impulses is not ImpulseMode.ADAPTIVE:
            return planned, ""
        # warm start: the last re-plan from the nearest configuration (with the brake logic in the loop
        # the impact's and the delayed push-off's starts alternate; each is close to its previous one)
        p0 = self.solver.boundary(plan.spec, q)[1]
        same = [r for r in self._replans if r.spec == plan.spec and r.start.shape == p0.shape]
        warm = min(same, key=lambda r: float(np.abs(r.start - p0).max())) if same else plan.bvp
        replan = self.solver.replan_from(plan.spec, q, warm)
        if not replan.success:
            return planned, f"; {replan.message}, the planned rates are used"
        if replan is not warm:
            self._replans = (self._replans + [replan])[-2:]
        return np.asarray(self.solver.dyn.S @ replan.w0, float), ""

    def _push_off(self) -> list[PlantEvent]:
        """The delayed T^+ sub-phase, once the trailing knee is free: from the actual state to the
        next step re-planned from here (or the plan's rates), by the human's hip and swing-knee
        impulses and the stance ankle with its centre of pressure anywhere on the foot.

        A square linear system (7 equations: eq. 28 in the stance frame; unknowns I2, I3, I4, the
        brake impulse on the stance knee, the ankle impulse I5, the ground impulse (2)); the centre
        of pressure l = (I5 - l_y I_rx) / I_ry must lie in [-l_f, L_f] with I_ry >= 0.
        """
        s = self._s
        b = self.biped
        s.awaiting_release = False
        spec = self.plan.spec
        w_next, note = self._next_rates(self.plan, s.q, self._planned_w0())
        x, v = b.full_state(s.q, s.w)
        _, v_target = b.full_state(s.q, w_next)
        foot = b.model.foot
        A = b.mass_matrix(x)
        J1 = b.contact_jacobian(x, 1)
        D = D_MATRIX
        K = np.column_stack([D[:, 1], D[:, 2], D[:, 3], D[:, 0], D[:, 4], J1.T])
        z = np.linalg.solve(K, A @ (v_target - v))
        v_a = v_target
        cop = (z[4] - foot.ankle_height * z[5]) / z[6] if z[6] > FEASIBILITY_TOL else float("nan")
        if not (-foot.heel <= cop <= foot.cop_end) and self.steps:
            # the exact rates need the centre of pressure off the foot: the human gets as close to
            # them as it can (kinetic-energy metric) with the centre of pressure at the nearer edge
            cop = float(np.clip(cop if np.isfinite(cop) else foot.cop_end, -foot.heel, foot.cop_end))
            v_a, z = _closest_push_off(A, J1, v, v_target, cop, foot.ankle_height)
            note += f"; centre of pressure held at {cop:+.3f} m, the rates reached approximately"
        imp_h = np.asarray(z[:3], float)
        i5, iry = float(z[4]), float(z[6])
        th_b, th_a = D.T @ v, D.T @ v_a
        W_plus = float(np.sum(joint_energy(imp_h, th_b[1:4], th_a[1:4]))
                       + np.sum(joint_energy(np.array([i5]), th_b[4:5], th_a[4:5])))
        trailing = s.stance.other
        if self.steps:
            rec = self.steps[-1]
            W_ds = rec.W_ds + s.W_wait + W_plus
            applied = rec.applied
            if applied is not None:
                ip = np.zeros(6)
                ip[1:5] = [imp_h[0], imp_h[1], imp_h[2], i5]
                r = applied.rates
                applied = replace(applied, t_push_off=s.t, impulses_plus=ip[SWAP_JOINTS],
                                  rates=(r[0], r[1], r[2], th_b[SWAP_JOINTS], th_a[SWAP_JOINTS]),
                                  W_wait=s.W_wait, W_plus=W_plus)
            self.steps[-1] = replace(rec, W_ds=W_ds, applied=applied)
        else:  # the start from standing
            W_ds = s.W_wait + W_plus
            rec = StepRecord(-1, trailing, 0.0, s.wait_since, 0.0, W_ds, DSStatus.OPTIMAL, 0.0, 0.0,
                             self.plan.spec.step_length)
            self.start = rec
        events = [PlantEvent(s.t, PlantEventKind.PUSH_OFF, trailing,
                             f"{trailing.value} knee released {1e3 * (s.t - s.wait_since):.1f} ms after the "
                             f"impact: T^+ {W_plus:.2f} J, centre of pressure {cop:+.3f} m; step "
                             f"{rec.index + 1} W_ds {W_ds:.2f} J{note}")]
        if not self.steps:
            # the start from rest: no single impulse with the centre of pressure on the foot reaches the
            # walking rates (gait initiation takes a step of its own); the walker is set going at them
            events[0] = replace(events[0], message=f"{trailing.value} knee released: the walk starts at "
                                "the first step's initial rates (gait initiation is not modelled, no energy "
                                "counted)")
            # published as a double support "from rest" (rates before T^- zero, no impulses): a meter
            # starts the first step at its push-off, as the plant does, and counts nothing for it
            rest = np.zeros(6)
            start = AppliedDS(s.wait_since, s.t, (rest, rest, rest, th_b[SWAP_JOINTS], th_a[SWAP_JOINTS]),
                              rest, rest, 0.0, 0.0, 0.0)
            self.start = replace(rec, W_ds=0.0, applied=start)
        elif not (iry >= -FEASIBILITY_TOL and -foot.heel - 1e-9 <= cop <= foot.cop_end + 1e-9):
            s.fallen = (f"the push-off after the {trailing.value} knee's release needs the centre of "
                        f"pressure at {cop:+.3f} m, outside the foot [{-foot.heel:g}, {foot.cop_end:g}] m")
            events.append(PlantEvent(s.t, PlantEventKind.FALL, s.stance, s.fallen))
            return events
        s.w = np.asarray(v_a[:5], float)
        s.t_step, s.W_ss, s.W_wait = 0.0, 0.0, 0.0
        s.step_start_time = s.t
        q0, _, _ = self.solver.boundary(spec)
        s.drift = float(max(np.abs(s.q - q0).max(), np.abs(s.w - self._planned_w0()).max()))
        return events

    # -- output -------------------------------------------------------------------------------
    def sample(self) -> PlantSample:
        """The joint state, torques, ground reactions and stick figure now."""
        s = self._s
        lam, r, g5 = self._reactions()
        x, v = self.biped.full_state(s.q, s.w)
        th = D_MATRIX.T @ x
        thd = D_MATRIX.T @ v
        st, sw = s.stance, s.stance.other
        theta = {f"{st.value}_knee": th[0], f"{st.value}_hip": th[1], f"{sw.value}_hip": th[2],
                 f"{sw.value}_knee": th[3], f"{st.value}_ankle": th[4], f"{sw.value}_ankle": th[5]}
        theta_dot = {f"{st.value}_knee": thd[0], f"{st.value}_hip": thd[1], f"{sw.value}_hip": thd[2],
                     f"{sw.value}_knee": thd[3], f"{st.value}_ankle": thd[4], f"{sw.value}_ankle": thd[5]}
        effort = {name: 0.0 for name in theta}
        rows = [leg for leg in (Leg.LEFT, Leg.RIGHT) if s.locked[leg]]
        for leg, tau in zip(rows, lam, strict=True):
            effort[f"{leg.value}_knee"] = float(tau)
        effort[f"{st.value}_ankle"] = g5
        b = self.biped
        ankle = np.array([s.ankle_x, b.model.foot.ankle_height])
        hip = b.hip_from_stance(s.q, ankle)
        pts = {"hip": hip, f"{st.value}_ankle": ankle, f"{st.value}_knee": ankle + b.l_shin * up(s.q[0]),
               f"{sw.value}_knee": hip - b.l_thigh * up(s.q[2]),
               f"{sw.value}_ankle": hip - b.l_thigh * up(s.q[2]) - b.l_shin * up(s.q[3]),
               "trunk_top": hip + b.l_trunk * up(s.q[4])}
        return PlantSample(s.t, st, {k: float(v) for k, v in theta.items()},
                           {k: float(v) for k, v in theta_dot.items()}, effort,
                           {st: (float(r[0]), float(r[1])), sw: self._swing_ground(r)}, dict(s.locked),
                           {k: (float(p[0]), float(p[1])) for k, p in pts.items()}, s.fallen)

    def _reactions(self) -> tuple[Array, Array, float]:
        """The brake torques (per locked knee), the stance foot's ground force (x, y) and the stance ankle
        torque now; while standing (held still by the person) the weight on both feet and no torque."""
        s = self._s
        C = self._constraints()
        if self.compiled:
            _, lam, r, g5 = fp.accel(s.t_step, s.q, s.w, self._constraints_cached(), self._mu, self._con,
                                     self._prm)
        else:
            _, lam, r, g5 = self.flow_accel(s.t_step, s.q, s.w, C)
        if s.standing:
            lam, g5 = np.zeros(len(C)), 0.0
            r = np.array([0.0, 0.5 * self.biped.total_mass * self.biped.gravity])
        return lam, r, float(g5)

    def ground(self) -> dict[Leg, tuple[float, float]]:
        """The ground force (horizontal, vertical; N) on each foot now: ``sample().ground`` without the
        rest of the sample (what a lockstep loop sends first, before the slower rest)."""
        s = self._s
        _, r, _ = self._reactions()
        return {s.stance: (float(r[0]), float(r[1])), s.stance.other: self._swing_ground(r)}


    def foot_loads(self) -> dict[Leg, float]:
        """The vertical ground force on each foot now, N: ``sample().ground[leg][1]`` without the rest
        of the sample (what a contact-based brake logic reads)."""
        s = self._s
        if s.standing:
            half = 0.5 * self.biped.total_mass * self.biped.gravity
            return {s.stance: half, s.stance.other: half}
        if self.compiled:
            load = fp.stance_load(s.t_step, s.q, s.w, self._constraints_cached(), self._mu, self._con,
                                  self._prm)
        else:
            load = float(self.flow_accel(s.t_step, s.q, s.w, self._constraints())[2][1])
        swing = 0.5 * self.biped.total_mass * self.biped.gravity if s.touchdown_pending else 0.0
        return {s.stance: load, s.stance.other: swing}

    def _swing_ground(self, r: Array) -> tuple[float, float]:
        """Ground force on the swing foot: none in the air; while standing, or at a pending
        touchdown (the foot is on the floor, the impact not yet applied), half the weight."""
        s = self._s
        if s.standing or s.touchdown_pending:
            return 0.0, 0.5 * self.biped.total_mass * self.biped.gravity
        return 0.0, 0.0


def lock_projection(M: Array, C: Array, w: Array) -> Array:
    """The rates (5,) after an inelastic brake impulse that stops the relative motion of the locked knees
    (rows of C): the kinetic-energy-metric projection of ``w`` onto C w = 0 (M the mass matrix)."""
    Minv_Ct = np.linalg.solve(M, C.T)
    return np.asarray(w - Minv_Ct @ np.linalg.solve(C @ Minv_Ct, C @ w), float)


def _closest_push_off(A: Array, J1: Array, v: Array, v_target: Array, cop: float, ly: float
                      ) -> tuple[Array, Array]:
    """T^+ with the centre of pressure fixed at ``cop``: the velocity after it closest to v_target in
    the kinetic-energy metric, and the impulses (I2, I3, I4, brake I1, I5, I_rx, I_ry).

    Unknowns u = (xdot^a (7), impulses (6: I2, I3, I4, brake, I_rx, I_ry)); equations
    A (xdot^a - v) = D_h I_h + D1 brake + (D5 l_y + J1x^T) I_rx + (D5 cop + J1y^T) I_ry, J1 xdot^a = 0,
    knee 1 (stance) still: D1^T xdot^a = 0; minimise (xdot^a - v_target)^T A (xdot^a - v_target).
    """
    D = D_MATRIX
    G = np.column_stack([D[:, 1], D[:, 2], D[:, 3], D[:, 0], D[:, 4] * ly + J1[0], D[:, 4] * cop + J1[1]])
    E = np.zeros((10, 13))
    E[:7, :7] = A
    E[:7, 7:] = -G
    E[7:9, :7] = J1
    E[9, :7] = D[:, 0]
    f = np.concatenate([A @ v, np.zeros(3)])
    H = np.zeros((13, 13))
    H[:7, :7] = A
    H[7:, 7:] = 1e-9 * np.eye(6)  # regularise the impulses (unique minimiser)
    c = np.zeros(13)
    c[:7] = A @ v_target
    KKT = np.block([[H, E.T], [E, np.zeros((10, 10))]])
    sol = np.linalg.solve(KKT, np.concatenate([c, f]))
    u = sol[:13]
    imp = u[7:]
    z = np.array([imp[0], imp[1], imp[2], imp[3], cop * imp[5] + ly * imp[4], imp[4], imp[5]])
    return np.asarray(u[:7], float), z


def apply_planned_impulses(biped: Biped, x: Array, v_b: Array, plan: DSResult,
                           brakes: DSBrakes) -> tuple[Array, Array, Array, Array, Array, float, float, bool]:
    """Open loop: the plan's human joint impulses applied at state (x, v_b).

    Each sub-phase is a square linear system: the velocity after it, the ground impulse of the
    foot on the ground, the ankle impulse tied to it by the COP position (eqs. 22, 29) and the
    brake impulses of the locked knees, given the human's joint impulses. Returns (xdot^a, the
    human's energy J, status, feasible) where feasible is False when a ground impulse would pull.
    Returns (xdot^-, xdot^+, xdot^a, human impulses of T^- (6,), of T^+ (6,), W of T^-, W of T^+ (J),
    feasible).
    """
    b = biped
    foot = b.model.foot
    A = b.mass_matrix(x)
    D = D_MATRIX
    J1, J2 = b.contact_jacobian(x, 1), b.contact_jacobian(x, 2)

    def phase(v0: Array, human: Array, J: Array, ankle: int | None, lever: tuple[float, float],
              locked: list[int]) -> tuple[Array, Array, float]:
        # unknowns: v (7), I_r (2), ankle impulse (0/1), brake impulses (len(locked))
        na = 0 if ankle is None else 1
        n = 7 + 2 + na + len(locked)
        E = np.zeros((n, n))
        f = np.zeros(n)
        E[:7, :7] = A
        E[:7, 7:9] = -J.T
        if ankle is not None:
            E[:7, 9] = -D[:, ankle]
        for i, j in enumerate(locked):
            E[:7, 9 + na + i] = -D[:, j]
        f[:7] = A @ v0 + D @ human
        E[7:9, :7] = J
        row = 9
        if ankle is not None:  # ankle impulse = moment of the ground impulse about the ankle
            E[row, 9] = 1.0
            E[row, 8] = -lever[0]
            E[row, 7] = -lever[1]
            row += 1
        for j in locked:
            E[row, :7] = D[:, j]
            row += 1
        z = np.linalg.solve(E, f)
        ankle_impulse = float(z[9]) if ankle is not None else 0.0
        return np.asarray(z[:7], float), np.asarray(z[7:9], float), ankle_impulse

    Im = np.array(plan.impulses_minus, float)
    Ip = np.array(plan.impulses_plus, float)
    human_m = Im.copy()
    human_m[4] = 0.0  # ankle 1: from the ground impulse (eq. 22)
    if brakes.knee1_minus:
        human_m[0] = 0.0
    v_m, I1, human_m[4] = phase(v_b, human_m, J1, 4, (foot.cop_end, foot.ankle_height),
                                [0] if brakes.knee1_minus else [])
    v_p, I2, _ = phase(v_m, np.zeros(6), J2, None, (0.0, 0.0), [3] if brakes.knee2_impact else [])
    human_p = Ip.copy()
    human_p[5] = 0.0  # ankle 2: from the ground impulse (eq. 29)
    if brakes.knee2_plus:
        human_p[3] = 0.0
    v_a, I3, human_p[5] = phase(v_p, human_p, J2, 5, (-foot.heel, foot.ankle_height),
                                [3] if brakes.knee2_plus else [])
    th_b, th_m, th_p, th_a = (D.T @ v for v in (v_b, v_m, v_p, v_a))
    W_m = float(np.sum(joint_energy(human_m, th_b, th_m)))
    W_p = float(np.sum(joint_energy(human_p, th_p, th_a)))
    feasible = bool(min(I1[1], I2[1], I3[1]) >= -FEASIBILITY_TOL)
    return v_m, v_p, v_a, human_m, human_p, W_m, W_p, feasible
