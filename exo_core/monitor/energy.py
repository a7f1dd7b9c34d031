"""The human's energy per step, recomputed online from the published data alone (no ROS).

What the energy monitor node runs (:mod:`exo_nodes.nodes.energy_monitor`). Inputs, in any interleaving:

* **joint-state samples** (``exo/joint_states``): time ``t`` (header.stamp), and per leg the
  ankle's effort (N*m) and velocity (rad/s), joint names ``<leg>_ankle``;
* **double supports** (``exo/double_support``, :class:`DoubleSupport`): the touchdown time, the
  wait until the push-off, the joint rates before/after each sub-phase and the human's joint
  impulses of T^- and T^+ (layout: ``exo_nodes.interfaces.walk.DS_POINTS``).

A step is the single support from the previous push-off (``t_start``) to the touchdown
(``t_end``), then the double support from the touchdown to the push-off (``t_push_off``; the same
instant when the human did not wait for the trailing knee's release). Energies, in J, as
:class:`exo_core.sim.plant.Plant` counts them:

* ``W_ss`` = integral of ``|Gamma_ankle * thetadot_ankle|`` of the stance ankle over the single
  support (eq. 31), by the trapezoid rule on the samples;
* ``W_ds`` = ``W_minus + W_wait + W_plus``: eqs. 34-38 (:func:`exo_core.dynamics.double_support.joint_energy`)
  on the human's impulses of T^- (rates before -> after T^-) and of T^+ (rates before -> after
  T^+), plus ``W_wait``, the stance ankle's work from the touchdown to the push-off (samples again);
* ``W = W_ss + W_ds``.

Which ankle is the stance one: the one that carries torque. A foot in the air is massless and
carries no ankle torque, and during the wait the trailing foot is unloaded, so in each segment
(single support, wait) exactly one ankle works; the meter integrates both and takes the larger.
Work on the other one (``swing_work``) above :data:`MIXED_FRACTION` of the segment's means the
stance changed inside it: a double-support message was missed (counted in
``MeterCounts.merged_steps``; that step is not reported). Foot loads are not needed.

Samples and events at the same instant. The plant publishes its state *at* an event before
applying it (the pre-impact state at the touchdown stamp, the waiting state at the push-off
stamp), so the first sample stamped at an event time belongs to the segment that ends there; a
further sample with the same stamp is the state after the event. A segment whose first (last)
sample is not at its start (end) is extended there by linear extrapolation from its two nearest
samples, so the integration error stays second order in the sample period at the jumps.

A step is reported once its double support has arrived and a sample at or after its push-off has
(samples come in order on one topic, so the step is then fully covered). The first step needs a
known start: the push-off of a double support *from rest* (``before`` rates all zero: the start from
standing, whose energy is not counted, as in the plant), or the walker seen standing (all joint
velocities zero) before it moved, in which case the start's wait (if any) is counted in the first
``W_ss``. A meter that joins a walk under way skips the step in progress (``skipped_steps``).

Missed messages: a gap between consecutive sample stamps longer than ``gap_factor`` periods counts
``round(gap / period) - 1`` missed samples (period from ``joint_state_rate``, or, when it is 0,
the median of the first intervals). Steps are numbered from 0 by the meter in the order it
completes them, skipped and merged steps included, so a gap in the reported numbers is a step lost.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from exo_core.brake.machine import Brake, BrakeConfig, FootSample, Inputs, initial_state
from exo_core.brake.machine import step as brake_step
from exo_core.common.config import check, param
from exo_core.common.types import JOINT_NAMES, Leg
from exo_core.dynamics.double_support import joint_energy
from exo_core.model.biped import Array
from exo_core.monitor.references import by_name
from exo_core.sim.lockstep import LockstepPlant, PlantRunConfig, sim_ns
from exo_core.sim.plant import AppliedDS, Plant, PlantEvent, PlantSample, StepRecord
from exo_core.sim.sensors import source

#: Work on the non-stance ankle above this fraction of a segment's work: the stance changed inside it.
MIXED_FRACTION = 1e-3
#: Stamps closer than this are the same instant, s (ROS stamps are whole nanoseconds; a stamp plus a
#: duration, each rounded to the nanosecond, may differ from the rounded sum by 1 ns).
TIME_EPS = 1e-8
#: Joint rates below this are "at rest", rad/s.
REST_SPEED = 1e-9
_INFER_INTERVALS = 20  # intervals whose median is the period when joint_state_rate is 0


@dataclass(frozen=True)
class MeterConfig:
    """Parameters of the energy recomputation."""

    joint_state_rate: float = param(0.0, "expected joint-state rate, for counting missed samples (0: the "
                                    "median interval of the first samples)", "Hz", 0.0, 100000.0)
    gap_factor: float = param(1.5, "an interval between joint-state stamps longer than this many periods is "
                              "a gap (missed samples)", "", 1.0, 100.0, lo_open=True)


@dataclass(frozen=True)
class MonitorConfig:
    """Parameters of the energy monitor node (``exo_nodes.nodes.energy_monitor``): the meter and the
    recorder."""

    meter: MeterConfig = param(MeterConfig(), "the energy recomputation")
    bag: str = param("", "bag directory to record every topic of the graph into ('': no recording); it "
                     "must not exist yet")
    chunk_size: int = param(4096, "MCAP chunk size of the recording: what a SIGKILL can lose at most",
                            "bytes", 64, 2**30)
    flush_period: float = param(0.5, "the open chunk is written when its first message is this old (wall "
                                "time): what a SIGKILL can lose at most", "s", 0.001, 60.0)
    discovery_period: float = param(0.25, "period of the recorder's look for new topics (wall time)", "s",
                                    0.01, 60.0)
    summary_period: float = param(1.0, "period of the /diagnostics summary (wall time)", "s", 0.05, 3600.0)


@dataclass(frozen=True)
class DoubleSupport:
    """One ``exo/double_support`` message: the double support as applied.

    ``t_touchdown`` (s) is header.stamp, ``wait`` (s) the time_from_start of the last points (the push-off
    is at ``t_touchdown + wait``); ``rates`` five (6,) vectors of joint velocities, rad/s (before T^-,
    after T^-, after the impact, before T^+, after T^+); ``impulses_minus`` / ``impulses_plus`` the
    human's joint impulses of T^- / T^+ (6,), N*m*s; every vector in the order of ``names``.
    """

    t_touchdown: float
    wait: float
    rates: tuple[Array, Array, Array, Array, Array]
    impulses_minus: Array
    impulses_plus: Array
    names: tuple[str, ...] = JOINT_NAMES

    @property
    def t_push_off(self) -> float:
        """Touchdown + wait, s."""
        return self.t_touchdown + self.wait

    @property
    def complete(self) -> bool:
        """Every number finite, six of each, wait >= 0."""
        vectors = (*self.rates, self.impulses_minus, self.impulses_plus)
        return (len(self.rates) == 5 and all(np.shape(v) == (len(self.names),) for v in vectors)
                and len(self.names) == 6 and math.isfinite(self.t_touchdown) and math.isfinite(self.wait)
                and self.wait >= 0.0 and all(bool(np.all(np.isfinite(v))) for v in vectors))

    @property
    def from_rest(self) -> bool:
        """True for the start from standing (every rate before T^- zero)."""
        return bool(np.all(np.abs(self.rates[0]) < REST_SPEED))

    def energies(self) -> tuple[float, float]:
        """(W_minus, W_plus), J: eqs. 34-38 on the impulses and the rates around T^- and T^+."""
        r = self.rates
        w_minus = float(np.sum(joint_energy(self.impulses_minus, r[0], r[1])))
        w_plus = float(np.sum(joint_energy(self.impulses_plus, r[3], r[4])))
        return w_minus, w_plus

    @classmethod
    def from_applied(cls, applied: AppliedDS, trailing: Leg) -> DoubleSupport:
        """The message for a plant's :class:`~exo_core.sim.plant.AppliedDS` (``trailing``: the stance leg of
        the
        step that ended, leg 1 of the touchdown labelling)."""
        def named(v: Array) -> Array:
            values = by_name(np.asarray(v, float), trailing)
            return np.array([values[n] for n in JOINT_NAMES], float)

        r = applied.rates
        return cls(applied.t_touchdown, applied.t_push_off - applied.t_touchdown,
                   (named(r[0]), named(r[1]), named(r[2]), named(r[3]), named(r[4])),
                   named(applied.impulses_minus), named(applied.impulses_plus))


@dataclass(frozen=True)
class StepEnergy:
    """One step as the meter measured it (times in s, energies in J)."""

    index: int
    stance: Leg | None  # the ankle that worked in the single support (None: neither did)
    t_start: float
    t_end: float  # touchdown
    t_push_off: float
    W_ss: float
    W_minus: float
    W_wait: float
    W_plus: float
    samples: int  # joint-state samples inside the step
    missed: int  # joint-state samples missing inside the step (gaps)
    swing_work: float  # work on the non-stance ankle (0 for a walker with massless feet)

    @property
    def W_ds(self) -> float:
        """W_minus + W_wait + W_plus, J."""
        return self.W_minus + self.W_wait + self.W_plus

    @property
    def W(self) -> float:
        """W_ss + W_ds, J."""
        return self.W_ss + self.W_ds


@dataclass
class MeterCounts:
    """What the meter received, rejected and missed (all counts)."""

    joint_states: int = 0
    double_supports: int = 0
    steps: int = 0  # reported
    missed_joint_states: int = 0  # from stamp gaps
    out_of_order: int = 0  # samples stamped before the previous one (dropped)
    bad_samples: int = 0  # no ankle entries, or non-finite values (dropped)
    incomplete_double_supports: int = 0  # non-finite or malformed (dropped)
    stale_double_supports: int = 0  # touchdown before the current step's start (dropped)
    skipped_steps: int = 0  # the step's start was not seen (the meter joined late)
    merged_steps: int = 0  # the stance changed inside a segment: a double support was missed

    def items(self) -> list[tuple[str, int]]:
        """(name, count) pairs in declaration order."""
        return list(vars(self).items())

    @property
    def missed(self) -> int:
        """Every message or step known to be lost."""
        return self.missed_joint_states + self.skipped_steps + self.merged_steps


@dataclass
class _Sample:
    t: float
    power: tuple[float, float]  # |effort * velocity| of the left, right ankle, W
    after: bool  # a second sample at the same stamp: the state after an event at that instant


@dataclass
class _Segment:
    work: tuple[float, float]  # per ankle (left, right), J
    samples: int
    missed: int

    @property
    def stance(self) -> Leg | None:
        left, right = self.work
        if left == right == 0.0:
            return None
        return Leg.LEFT if left >= right else Leg.RIGHT

    @property
    def stance_work(self) -> float:
        return max(self.work)

    @property
    def other_work(self) -> float:
        return min(self.work)

    @property
    def mixed(self) -> bool:
        return self.other_work > MIXED_FRACTION * self.stance_work + 1e-9


@dataclass
class EnergyMeter:
    """The online recomputation (module docstring). Feed :meth:`joint_state` and :meth:`double_support`;
    each returns the steps it completed."""

    config: MeterConfig = field(default_factory=MeterConfig)
    counts: MeterCounts = field(default_factory=MeterCounts)

    def __post_init__(self) -> None:
        check(self.config)
        self._samples: list[_Sample] = []
        self._pending: list[DoubleSupport] = []
        self._start: float | None = None  # start of the step in progress
        self._index = 0
        rate = self.config.joint_state_rate
        self._period: float | None = 1.0 / rate if rate else None
        self._first_intervals: list[float] = []
        self._last_t: float | None = None

    # -- inputs ---------------------------------------------------------------------------------
    def joint_state(self, t: float, names: Sequence[str], velocity: Sequence[float],
                    effort: Sequence[float]) -> list[StepEnergy]:
        """One sample (stamp ``t`` in s; the ``<leg>_ankle`` entries of the three sequences are used)."""
        c = self.counts
        c.joint_states += 1
        power = []
        for leg in (Leg.LEFT, Leg.RIGHT):
            try:
                i = list(names).index(f"{leg.value}_ankle")
                p = abs(float(effort[i]) * float(velocity[i]))
            except (ValueError, IndexError, TypeError):
                p = math.nan
            power.append(p)
        if not (math.isfinite(t) and all(math.isfinite(p) for p in power)):
            c.bad_samples += 1
            return []
        if self._last_t is not None and t < self._last_t - TIME_EPS:
            c.out_of_order += 1
            return []
        after = self._last_t is not None and abs(t - self._last_t) <= TIME_EPS
        if self._last_t is not None and not after:
            self._count_gap(t - self._last_t)
        self._last_t = t
        if self._start is None and not self._samples and all(abs(float(v)) < REST_SPEED for v in velocity):
            self._start = t  # seen standing: the walk starts after this sample
        self._samples.append(_Sample(t, (power[0], power[1]), after))
        return self._complete()

    def double_support(self, ds: DoubleSupport) -> list[StepEnergy]:
        """One double-support message."""
        c = self.counts
        c.double_supports += 1
        if not ds.complete:
            c.incomplete_double_supports += 1
            return []
        if self._start is not None and ds.t_touchdown < self._start - TIME_EPS:
            c.stale_double_supports += 1
            return []
        self._pending.append(ds)
        self._pending.sort(key=lambda d: d.t_touchdown)
        return self._complete()

    @property
    def period(self) -> float | None:
        """The joint-state period in use, s (None until inferred)."""
        return self._period

    @property
    def in_progress(self) -> tuple[float, float] | None:
        """(start, latest sample) of the step under way, or None."""
        if self._start is None or self._last_t is None or self._last_t <= self._start:
            return None
        return self._start, self._last_t

    # -- gaps -----------------------------------------------------------------------------------
    def _missed_in(self, gap: float) -> int:
        if self._period is None or gap <= self.config.gap_factor * self._period:
            return 0
        return max(0, round(gap / self._period) - 1)

    def _count_gap(self, gap: float) -> None:
        if self._period is None:
            self._first_intervals.append(gap)
            if len(self._first_intervals) >= _INFER_INTERVALS:
                self._period = statistics.median(self._first_intervals)
                for g in self._first_intervals:
                    self.counts.missed_joint_states += self._missed_in(g)
            return
        self.counts.missed_joint_states += self._missed_in(gap)

    # -- steps ----------------------------------------------------------------------------------
    def _complete(self) -> list[StepEnergy]:
        out: list[StepEnergy] = []
        while (self._pending and self._last_t is not None
               and self._last_t >= self._pending[0].t_push_off - TIME_EPS):
            ds = self._pending.pop(0)
            step = self._close(ds)
            if step is not None:
                out.append(step)
        return out

    def _close(self, ds: DoubleSupport) -> StepEnergy | None:
        c = self.counts
        start, self._start = self._start, ds.t_push_off
        if start is None or ds.from_rest:
            if start is None and not ds.from_rest:
                c.skipped_steps += 1
                self._index += 1
            self._prune(ds.t_push_off)
            return None
        ss = self._integrate(start, ds.t_touchdown)
        wait = self._integrate(ds.t_touchdown, ds.t_push_off)
        self._prune(ds.t_push_off)
        index = self._index
        self._index += 1
        if ss.mixed or wait.mixed:
            c.merged_steps += 1
            return None
        w_minus, w_plus = ds.energies()
        c.steps += 1
        return StepEnergy(index, ss.stance, start, ds.t_touchdown, ds.t_push_off, ss.stance_work, w_minus,
                          wait.stance_work, w_plus, ss.samples + wait.samples, ss.missed + wait.missed,
                          ss.other_work + wait.other_work)

    def _prune(self, t: float) -> None:
        """Drop the samples no later segment needs (those of segments ending at or before ``t``)."""
        keep = [s for s in self._samples if s.t > t + TIME_EPS or (abs(s.t - t) <= TIME_EPS and s.after)]
        # the pre-event sample at t stays: it bounds the gap before the next segment's first sample
        pre = [s for s in self._samples if abs(s.t - t) <= TIME_EPS and not s.after]
        self._samples = pre[-1:] + keep

    def _integrate(self, a: float, b: float) -> _Segment:
        """Trapezoid integral of each ankle's power over [a, b] (see the module docstring)."""
        inside = [s for s in self._samples
                  if (a + TIME_EPS < s.t < b - TIME_EPS) or (abs(s.t - a) <= TIME_EPS and s.after)
                  or (abs(s.t - b) <= TIME_EPS and not s.after and b > a + TIME_EPS)]
        if b <= a + TIME_EPS:
            return _Segment((0.0, 0.0), 0, 0)
        t = np.array([s.t for s in inside])
        missed = 0
        if len(t):
            edges = np.concatenate([[t[0] - a], np.diff(t), [b - t[-1]]])
            missed = sum(self._missed_in(float(g)) for g in edges)
        elif self._period is not None:
            missed = self._missed_in(b - a)
        work = tuple(_trapezoid(t, np.array([s.power[k] for s in inside]), a, b) for k in range(2))
        return _Segment((work[0], work[1]), len(inside), missed)


def _trapezoid(t: Array, f: Array, a: float, b: float) -> float:
    """Integral over [a, b] of the samples (t, f), extended linearly to a and b when needed."""
    if len(t) == 0:
        return 0.0
    if len(t) == 1:
        return float(f[0] * (b - a))
    if t[0] > a + TIME_EPS and t[1] > t[0]:
        f0 = f[0] + (f[0] - f[1]) * (t[0] - a) / (t[1] - t[0])
        t, f = np.concatenate([[a], t]), np.concatenate([[max(f0, 0.0)], f])
    elif t[0] > a + TIME_EPS:
        t, f = np.concatenate([[a], t]), np.concatenate([[f[0]], f])
    if t[-1] < b - TIME_EPS and t[-1] > t[-2]:
        fn = f[-1] + (f[-1] - f[-2]) * (b - t[-1]) / (t[-1] - t[-2])
        t, f = np.concatenate([t, [b]]), np.concatenate([f, [max(fn, 0.0)]])
    elif t[-1] < b - TIME_EPS:
        t, f = np.concatenate([t, [b]]), np.concatenate([f, [f[-1]]])
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))



@dataclass
class PublishedWalk:
    """What a plant node publishes during a closed-loop walk, in publication order: one
    :class:`~exo_core.sim.plant.PlantSample` per tick (``exo/joint_states``), then the
    :class:`~exo_core.sim.plant.StepRecord` of each step completed in that tick (its double support goes out
    on
    ``exo/double_support``: :meth:`DoubleSupport.from_applied`), the start from standing first (index -1,
    a double support "from rest", in the tick of its push-off); the plant's events and step records (the
    reference energies)."""

    feed: list[PlantSample | StepRecord]
    events: list[PlantEvent]
    steps: list[StepRecord]
    fallen: str | None


def published_walk(plant: Plant, brakes: BrakeConfig, steps: int) -> PublishedWalk:
    """Walk ``plant`` for ``steps`` steps under the brake logic answering each sample at once (the loop of
    :func:`exo_core.sim.closed_loop.simulate`, ticked as the plant node ticks it:
    :mod:`exo_core.sim.lockstep`)."""
    sim = LockstepPlant(plant, PlantRunConfig(steps=steps))
    state = initial_state(0.0)
    feed: list[PlantSample | StepRecord] = []
    events: list[PlantEvent] = []
    while sim.running:
        tick = sim.tick()
        events.extend(tick.events)
        feed.append(plant.sample())
        feed.extend(tick.records)
        for r in tick.readings:
            assert isinstance(r.sample, FootSample)
            state, commands, _ = brake_step(state, Inputs(plant.time, (r.sample,)), brakes)
            sim.acknowledge(source(r.sample), sim_ns(r.sample.stamp),
                            {leg: commands.brake(leg) is Brake.LOCKED for leg in Leg}, 0.0)
    return PublishedWalk(feed, events, list(plant.steps), plant.fallen)
