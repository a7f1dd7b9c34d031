"""Simulated-contact scenarios for the brake logic: YAML format, expansion, pure runner, checks.

A scenario is a script of per-foot contact messages plus the brake states and diagnostics
expected of the brake logic. The same scenario runs two ways: :func:`run_scenario` feeds
:func:`exo_core.brake.machine.step` directly (no ROS, deterministic, used by the tests), and the DDS
runner publishes :func:`expand`'s messages to a live node and checks what it observes with the
same :func:`check_expectations`.

Format (one YAML mapping; times in s from the scenario start, loads in N)::

    name: mid_swing_scuff                      # required, a word
    description: >                             # required: what it exercises and what must happen
      ...
    config: {min_swing_time: 0.2}              # optional BrakeConfig overrides (range-checked)
    policy: predictive                         # optional: contact (default) or predictive
    predictive: {lock_angle: 0.05}             # optional PredictiveSettings overrides (predictive only)
    plan: {step_length: 0.5, step_duration: 0.6}  # the planner's step (predictive: given at t = 0)
    tick_period: 0.01                          # optional: the pure runner's staleness-timer period
    duration: 4.0                              # optional: run until (default: last message/expectation)
    samples:                                   # applied in order; the result is sorted by t
      - stand: {start: 0.0, duration: 1.0, load: 700}        # both feet load/2 (split: left share)
      - walk: {start: 1.0, cadence: 100, steps: 4, first: left}
      - hold: {leg: right, start: 2.0, end: 2.5, load: 0}    # one foot, constant load or contact
      - {t: 1.5, leg: left, load: .nan}                      # one message (stamp: defaults to t)
      - {t: 1.6, leg: left, contact: true, stamp: 1.55}
      - joints: {t: 1.7, left_knee: .nan}                    # one encoder message (angles default 0 rad)
      - set: {leg: right, start: 1.6, end: 1.63, load: 150}  # change messages listed so far, [start, end)
      - drop: {leg: both, start: 3.0, end: 3.2}              # remove messages listed so far, [start, end)
                                                             # (leg: left, right, both, encoders or all)
      - restart: {t: 2.3}                                    # the brake logic restarts at t
    expect:
      - {t: 1.1, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 1.6}
      - {t: 2.0, within: 0.07, fault: stale}                 # a FAULT event of that kind in [t, t+within]
      - {t: 1.0, until: 4.0, fault: any, count: 0}           # exactly count such events in [t, until]
      - {t: 1.6, within: 0.1, event: scuff_rejected, leg: right}

Generators sample at ``rate_hz`` (default 200 Hz) on ``t = start + i / rate_hz`` over
``[start, end)``, left before right at equal times. ``walk`` (T = 60 / cadence, D =
double_support * T; step k = 0..steps-1 swings ``first``, then the other leg, alternately): the
swing foot of step k lifts off at ``start + D + k T`` and touches down at ``start + (k + 1) T``;
in each double support the load moves linearly from the old stance foot to the new one over D;
the walk starts and ends with both feet at load/2 and lasts ``steps T + D``. ``chatter`` (s)
makes every landing foot bounce for that long after touchdown: alternate half-periods of
``chatter_period`` at max(ramp, ``chatter_load``) and at 0. ``noise`` adds a seeded uniform
noise in [-noise, noise] N. With ``encoders: true`` a walk also gives the knee and hip encoders at
``encoder_rate_hz`` (straight legs scissoring: the hips swing the thighs from -a to +a over each swing,
the swing knee flexes by ``knee_flexion`` sin(pi u) at swing fraction u, both knees straight while
standing and in double support, where the ankles are ``step_length`` apart (sin a = L / 2 l, l the
policy's thigh + shin)).

Expectations: a *state* expectation (any of ``left``, ``right``, ``phase``) passes when the
commands match at some time in ``[t, t + within]`` (the state at a time is the latest output
at or before it; latency = first match - t) and, with ``until``, keep matching up to ``until``.
An *event* expectation (``event:`` an :class:`~exo_core.brake.machine.EventKind` value, or ``fault:`` a
:class:`~exo_core.brake.machine.Fault` value or ``any``; optional ``leg``) passes when such an event
happens in ``[t, t + within]`` (latency = first one - t), or, with ``count``, when exactly that
many happen in ``[t, until]`` (or ``[t, t + within]``).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import random
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, TypeAlias, TypeVar

from exo_core.brake.machine import (
    EPS,
    SAFE_COMMANDS,
    Brake,
    BrakeConfig,
    BrakeState,
    Commands,
    Event,
    EventKind,
    Fault,
    FootSample,
    Inputs,
    JointSample,
    Phase,
    StepPlan,
    check_config,
)
from exo_core.brake.policies import Policy, PolicyConfig, PolicyKind
from exo_core.common.config import from_mapping, param, read_yaml, spec_of
from exo_core.common.errors import ExoError, ParameterError
from exo_core.common.types import Leg


class ScenarioError(ExoError):
    """A scenario file cannot be read or does not describe a scenario (names the file and field)."""


# --- the items of `samples:` ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Single:
    """One message at scenario time ``t``."""

    t: float = param(0.0, "publication time", "s", 0.0, 1e5)
    leg: Leg = param(Leg.LEFT, "foot")
    stamp: float | None = param(None, "sensor stamp (default: t)", "s", -1e5, 1e5)
    load: float | None = param(None, "vertical load (NaN/inf allowed: fault injection)", "N")
    contact: bool | None = param(None, "boolean contact (instead of load)")


@dataclass(frozen=True)
class Stand:
    """Both feet loaded (standing) over ``[start, start + duration)``."""

    start: float = param(0.0, "first sample time", "s", 0.0, 1e5)
    duration: float = param(1.0, "how long", "s", 0.0, 1e4, lo_open=True)
    load: float = param(700.0, "total load on both feet", "N", 0.0, 5000.0)
    split: float = param(0.5, "share of the load on the left foot", "", 0.0, 1.0)
    rate_hz: float = param(200.0, "sample rate per foot", "Hz", 1.0, 2000.0)
    noise: float = param(0.0, "uniform noise amplitude", "N", 0.0, 500.0)
    seed: float = param(0, "noise seed", "", 0, 2**31)
    encoders: bool = param(False, "also the knee and hip encoders (all angles 0: straight, feet together)")
    encoder_rate_hz: float = param(1000.0, "encoder sample rate", "Hz", 1.0, 5000.0)


@dataclass(frozen=True)
class Walk:
    """A steady walk of ``steps`` steps (timeline: module docstring)."""

    start: float = param(0.0, "first sample time (both feet at load/2)", "s", 0.0, 1e5)
    cadence: float = param(100.0, "steps per minute", "steps/min", 30.0, 200.0)
    steps: float = param(4, "number of steps (whole number)", "", 1, 1000)
    first: Leg = param(Leg.LEFT, "swing leg of the first step")
    load: float = param(700.0, "total load (stance foot in single support)", "N", 0.0, 5000.0, lo_open=True)
    double_support: float = param(0.2, "double-support share of a step", "", 0.0, 0.5, lo_open=True,
                                  hi_open=True)
    rate_hz: float = param(200.0, "sample rate per foot", "Hz", 1.0, 2000.0)
    noise: float = param(0.0, "uniform noise amplitude", "N", 0.0, 500.0)
    seed: float = param(0, "noise seed", "", 0, 2**31)
    chatter: float = param(0.0, "heel-strike chatter after every touchdown", "s", 0.0, 0.2)
    chatter_load: float = param(300.0, "load of the chatter bounces", "N", 0.0, 5000.0)
    chatter_period: float = param(0.02, "period of the chatter bounces", "s", 0.001, 0.2)
    encoders: bool = param(False, "also the knee and hip encoders (module docstring)")
    encoder_rate_hz: float = param(1000.0, "encoder sample rate", "Hz", 1.0, 5000.0)
    step_length: float = param(0.5, "ankle-to-ankle distance at each touchdown (encoders)", "m", 0.05, 1.5)
    knee_flexion: float = param(0.6, "largest swing-knee flexion (encoders)", "rad", 0.0, 1.5)

    @property
    def period(self) -> float:
        """T: one step, s."""
        return 60.0 / self.cadence

    @property
    def ds(self) -> float:
        """D: one double support, s."""
        return self.double_support * self.period

    @property
    def end(self) -> float:
        """End of the walk (exclusive), s."""
        return self.start + int(self.steps) * self.period + self.ds

    def swing_leg(self, k: int) -> Leg:
        """The swing leg of step ``k``."""
        return self.first if k % 2 == 0 else self.first.other

    def liftoff(self, k: int) -> float:
        """Nominal liftoff of step ``k``'s swing foot, s."""
        return self.start + self.ds + k * self.period

    def touchdown(self, k: int) -> float:
        """Nominal touchdown of step ``k``'s swing foot, s."""
        return self.start + (k + 1) * self.period


@dataclass(frozen=True)
class JointsAt:
    """One encoder message at scenario time ``t`` (NaN/inf allowed: fault injection)."""

    t: float = param(0.0, "publication time", "s", 0.0, 1e5)
    stamp: float | None = param(None, "sensor stamp (default: t)", "s", -1e5, 1e5)
    left_knee: float = param(0.0, "left knee angle", "rad")
    right_knee: float = param(0.0, "right knee angle", "rad")
    left_hip: float = param(0.0, "left hip angle", "rad")
    right_hip: float = param(0.0, "right hip angle", "rad")


@dataclass(frozen=True)
class SetValues:
    """Give the messages of one foot listed so far in ``[start, end)`` another load or contact."""

    leg: Leg = param(Leg.LEFT, "foot")
    start: float = param(0.0, "from", "s", 0.0, 1e5)
    end: float = param(1.0, "to (exclusive)", "s", 0.0, 1e5)
    load: float | None = param(None, "vertical load (NaN/inf allowed)", "N")
    contact: bool | None = param(None, "boolean contact (instead of load)")


@dataclass(frozen=True)
class Hold(SetValues):
    """One foot at a constant load (or contact), sampled at ``rate_hz`` over ``[start, end)``."""

    rate_hz: float = param(200.0, "sample rate", "Hz", 1.0, 2000.0)


@dataclass(frozen=True)
class Drop:
    """Remove the messages of ``legs`` (and the encoders' with ``encoders``) listed so far in
    ``[start, end)`` (a sensor dropout)."""

    legs: tuple[Leg, ...]
    start: float
    end: float
    encoders: bool = False


@dataclass(frozen=True)
class RestartAt:
    """The brake logic restarts at ``t``."""

    t: float = param(0.0, "restart time", "s", 0.0, 1e5)


Item: TypeAlias = Single | JointsAt | Stand | Walk | SetValues | Drop | RestartAt  # Hold is a SetValues


# --- expanded messages ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Message:
    """A contact or encoder message to publish at scenario time ``t`` (its stamp is ``sample.stamp``)."""

    t: float
    sample: FootSample | JointSample

    @property
    def leg(self) -> Leg | None:
        """The foot of a contact message (None: the encoders)."""
        return self.sample.leg if isinstance(self.sample, FootSample) else None


@dataclass(frozen=True)
class Restart:
    """Restart the brake logic at scenario time ``t``."""

    t: float


Timed: TypeAlias = Message | Restart


def _times(start: float, end: float, rate_hz: float) -> list[float]:
    n = max(0, math.ceil((end - start) * rate_hz - 1e-6))
    return [round(start + i / rate_hz, 9) for i in range(n)]


def _sample(leg: Leg, t: float, load: float | None, contact: bool | None,
            stamp: float | None = None) -> FootSample:
    return FootSample(leg, t if stamp is None else stamp, load=load, contact=contact)


Values: TypeAlias = list[tuple[float, Leg, float]]  # (t, leg, load)


def _noisy(values: Values, noise: float, seed: float) -> Values:
    if noise <= 0.0:
        return values
    rng = random.Random(int(seed))
    return [(t, leg, v + rng.uniform(-noise, noise)) for t, leg, v in values]


def _stand(s: Stand) -> Values:
    shares = ((Leg.LEFT, s.split), (Leg.RIGHT, 1.0 - s.split))
    out = [(t, leg, s.load * share) for t in _times(s.start, s.start + s.duration, s.rate_hz)
           for leg, share in shares]
    return _noisy(out, s.noise, s.seed)


def _interp(points: Sequence[tuple[float, float]], t: float) -> float:
    times = [p[0] for p in points]
    i = bisect.bisect_right(times, t)
    if i == 0:
        return points[0][1]
    if i == len(points):
        return points[-1][1]
    (t0, v0), (t1, v1) = points[i - 1], points[i]
    return v0 if t1 <= t0 else v0 + (v1 - v0) * (t - t0) / (t1 - t0)


def _walk(w: Walk) -> Values:
    n, full, half = int(w.steps), w.load, w.load / 2.0
    points: dict[Leg, list[tuple[float, float]]] = {leg: [(w.start, half)] for leg in Leg}
    for k in range(n):
        swing = w.swing_leg(k)
        td = w.touchdown(k)
        for t in (w.liftoff(k), td):
            points[swing].append((t, 0.0))
            points[swing.other].append((t, full))
        end_swing, end_stance = (full, 0.0) if k < n - 1 else (half, half)
        points[swing].append((td + w.ds, end_swing))
        points[swing.other].append((td + w.ds, end_stance))
    landings = [(w.touchdown(k), w.swing_leg(k)) for k in range(n)]
    out = []
    for t in _times(w.start, w.end, w.rate_hz):
        for leg in Leg:
            v = _interp(points[leg], t)
            for td, lander in landings:
                if lander is leg and td - EPS <= t < td + w.chatter - EPS:
                    bounce = int((t - td + EPS) // (w.chatter_period / 2.0)) % 2 == 0
                    v = max(v, w.chatter_load) if bounce else 0.0
            out.append((t, leg, v))
    return _noisy(out, w.noise, w.seed)


def _joints(w: Walk, leg_length: float) -> list[JointSample]:
    """The encoder readings of a walk (module docstring)."""
    a = math.asin(min(1.0, w.step_length / (2.0 * leg_length)))
    n = int(w.steps)
    out = []
    for t in _times(w.start, w.end, w.encoder_rate_hz):
        k = max(0, min(n - 1, int((t - w.start) // w.period)))
        swing, lo, td = w.swing_leg(k), w.liftoff(k), w.touchdown(k)
        if t < w.start + w.ds:  # standing, then the first double support: both straight, feet together
            thigh = {Leg.LEFT: 0.0, Leg.RIGHT: 0.0}
            knee = 0.0
        elif t < lo:  # double support after the previous step: the posture of its touchdown
            thigh = {swing: -a, swing.other: a}
            knee = 0.0
        else:
            u = min(1.0, (t - lo) / (td - lo))
            thigh = {swing: -a + 2.0 * a * u, swing.other: a - 2.0 * a * u}
            knee = w.knee_flexion * math.sin(math.pi * u)
        if t >= w.touchdown(n - 1):  # the end: the last step's touchdown posture
            last = w.swing_leg(n - 1)
            thigh, knee = {last: a, last.other: -a}, 0.0
        knees = {swing: knee, swing.other: 0.0}
        out.append(JointSample(t, (knees[Leg.LEFT], knees[Leg.RIGHT]), (-thigh[Leg.LEFT], -thigh[Leg.RIGHT])))
    return out


def _in(t: float, start: float, end: float) -> bool:
    return start - EPS <= t < end - EPS


def expand(scenario: Scenario) -> tuple[Timed, ...]:
    """The scenario's messages and restarts in publication order (by t; restarts first at a tie)."""
    msgs: list[Message] = []
    restarts: list[Restart] = []
    for item in scenario.items:
        if isinstance(item, Single):
            msgs.append(Message(item.t, _sample(item.leg, item.t, item.load, item.contact, item.stamp)))
        elif isinstance(item, JointsAt):
            stamp = item.t if item.stamp is None else item.stamp
            msgs.append(Message(item.t, JointSample(stamp, (item.left_knee, item.right_knee),
                                                    (item.left_hip, item.right_hip))))
        elif isinstance(item, Stand | Walk):
            values = _stand(item) if isinstance(item, Stand) else _walk(item)
            msgs.extend(Message(t, FootSample(leg, t, load=v)) for t, leg, v in values)
            if isinstance(item, Walk) and item.encoders:
                msgs.extend(Message(j.stamp, j) for j in _joints(item, scenario.leg_length))
            elif isinstance(item, Stand) and item.encoders:
                msgs.extend(Message(t, JointSample(t, (0.0, 0.0), (0.0, 0.0)))
                            for t in _times(item.start, item.start + item.duration, item.encoder_rate_hz))
        elif isinstance(item, Hold):
            msgs.extend(Message(t, _sample(item.leg, t, item.load, item.contact))
                        for t in _times(item.start, item.end, item.rate_hz))
        elif isinstance(item, SetValues):
            msgs = [Message(m.t, _sample(item.leg, m.t, item.load, item.contact, m.sample.stamp))
                    if m.leg is item.leg and _in(m.t, item.start, item.end) else m for m in msgs]
        elif isinstance(item, Drop):
            msgs = [m for m in msgs if not ((m.leg in item.legs or (m.leg is None and item.encoders))
                                            and _in(m.t, item.start, item.end))]
        else:
            restarts.append(Restart(item.t))
    keyed: list[tuple[float, int, int, Timed]] = [(r.t, 0, i, r) for i, r in enumerate(restarts)]
    keyed += [(m.t, 1, i, m) for i, m in enumerate(msgs)]
    keyed.sort(key=lambda k: k[:3])
    return tuple(k[3] for k in keyed)


# --- expectations -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Expectation:
    """One expected behaviour (semantics: module docstring); ``index`` is its place in ``expect:``."""

    index: int
    t: float
    within: float = 0.0
    until: float | None = None
    left: Brake | None = None
    right: Brake | None = None
    phase: Phase | None = None
    event: EventKind | None = None  # EventKind.FAULT with fault None: any fault
    fault: Fault | None = None
    leg: Leg | None = None
    count: int | None = None

    @property
    def is_state(self) -> bool:
        """True for a state expectation, False for an event expectation."""
        return self.event is None

    def matches_commands(self, c: Commands) -> bool:
        """True when ``c`` has every brake/phase value this expectation names."""
        return ((self.left is None or c.left is self.left) and (self.right is None or c.right is self.right)
                and (self.phase is None or c.phase is self.phase))

    def matches_event(self, e: Event) -> bool:
        """True when ``e`` is of the kind (and leg, fault) this expectation names."""
        return (e.kind is self.event and (self.leg is None or e.leg is self.leg)
                and (self.fault is None or e.fault is self.fault))

    def describe(self) -> str:
        """A short text, e.g. ``t=1.100+0.030 s: left unlocked, phase right_stance until 1.6 s``."""
        when = f"t={self.t:g}" + (f"+{self.within:g}" if self.within else "") + " s"
        if self.is_state:
            legs = (("left", self.left), ("right", self.right))
            parts = [f"{n} {v.value}" for n, v in legs if v is not None]
            if self.phase is not None:
                parts.append(f"phase {self.phase.value}")
            what = ", ".join(parts)
        else:
            assert self.event is not None
            what = (f"fault {self.fault.value if self.fault else 'any'}" if self.event is EventKind.FAULT
                    else f"event {self.event.value}")
            what += f" ({self.leg.value})" if self.leg else ""
            if self.count is not None:
                what += f" x{self.count}"
        return f"{when}: {what}" + (f" until {self.until:g} s" if self.until is not None else "")


@dataclass(frozen=True)
class Observation:
    """What the brake logic output at scenario time ``t``: its commands and the events of that step."""

    t: float
    commands: Commands
    events: tuple[Event, ...] = ()


@dataclass(frozen=True)
class ExpectationResult:
    """Verdict on one expectation; ``latency`` (s) for passed ``within`` checks, else None."""

    expectation: Expectation
    passed: bool
    latency: float | None
    detail: str  # one sentence


def _fmt(c: Commands) -> str:
    return f"left {c.left.value}, right {c.right.value}, phase {c.phase.value}"


def _check_state(e: Expectation, times: list[float], obs: Sequence[Observation],
                 initial: Commands) -> ExpectationResult:
    def at(tau: float) -> Commands:
        i = bisect.bisect_right(times, tau + EPS)
        return obs[i - 1].commands if i else initial

    lo = bisect.bisect_right(times, e.t + EPS)
    hi = bisect.bisect_right(times, e.t + e.within + EPS)
    candidates = [(e.t, at(e.t))] + [(obs[i].t, obs[i].commands) for i in range(lo, hi)]
    match = next((tau for tau, c in candidates if e.matches_commands(c)), None)
    if match is None:
        return ExpectationResult(e, False, None, f"never matched in [{e.t:g}, {e.t + e.within:g}] s: at "
                                 f"{e.t + e.within:g} s {_fmt(at(e.t + e.within))}.")
    if e.until is not None:
        start = bisect.bisect_right(times, match + EPS)
        stop = bisect.bisect_right(times, e.until + EPS)
        bad = next((o for o in obs[start:stop] if not e.matches_commands(o.commands)), None)
        if bad is not None:
            return ExpectationResult(e, False, match - e.t, f"matched at {match:g} s but at {bad.t:g} s "
                                     f"{_fmt(bad.commands)}.")
    return ExpectationResult(e, True, match - e.t, f"matched at {match:g} s.")


def _check_event(e: Expectation, events: Sequence[Event]) -> ExpectationResult:
    end = e.until if e.until is not None else e.t + e.within
    hits = [ev for ev in events if e.t - EPS <= ev.time <= end + EPS and e.matches_event(ev)]
    if e.count is not None:
        ok = len(hits) == e.count
        seen = "; ".join(f"{ev.time:g} s: {ev.reason}" for ev in hits[:3])
        return ExpectationResult(e, ok, None, f"{len(hits)} in [{e.t:g}, {end:g}] s" + (f" ({seen})." if seen
                                                                                       else "."))
    if not hits:
        return ExpectationResult(e, False, None, f"none in [{e.t:g}, {end:g}] s.")
    return ExpectationResult(e, True, hits[0].time - e.t, f"at {hits[0].time:g} s: {hits[0].reason}")


def check_expectations(expectations: Iterable[Expectation], observations: Sequence[Observation],
                       initial: Commands = SAFE_COMMANDS) -> tuple[ExpectationResult, ...]:
    """Judge every expectation against a timeline of observations sorted by time.

    ``initial`` is the state before the first observation. The pure runner records an
    observation at every command change or event; a DDS runner records the node's (latched)
    command messages and its diagnostics the same way, with times from the scenario start.
    """
    times = [o.t for o in observations]
    events = [ev for o in observations for ev in o.events]
    return tuple(_check_state(e, times, observations, initial) if e.is_state else _check_event(e, events)
                 for e in expectations)


# --- scenarios -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario (see the module docstring for the YAML)."""

    name: str
    description: str
    source: str  # the file it came from (or "<mapping>")
    overrides: Mapping[str, Any]  # the node's parameters: `config:` as given, `policy`, `predictive.*`
    config: BrakeConfig  # defaults + overrides
    tick_period: float  # s
    items: tuple[Item, ...]
    expectations: tuple[Expectation, ...]
    duration: float | None  # s; None: up to the last message or expectation
    policy: Policy = Policy.contact()  # the config's contact logic, or the predictive policy over it
    plan: StepPlan | None = None  # the planner's step (given to the policy at t = 0)

    @property
    def leg_length(self) -> float:
        """Thigh + shin of the policy's encoder geometry, m (the predictive defaults for ``contact``)."""
        own = PolicyConfig.of(self.policy).predictive
        return own.thigh_length + own.shin_length

    @property
    def end(self) -> float:
        """When a run of it ends, s."""
        if self.duration is not None:
            return self.duration
        last = max((m.t for m in expand(self)), default=0.0)
        for e in self.expectations:
            last = max(last, e.t + e.within, e.until if e.until is not None else 0.0)
        return last


@dataclass(frozen=True)
class ScenarioResult:
    """Outcome of :func:`run_scenario`: a verdict per expectation and the whole timeline."""

    scenario: Scenario
    results: tuple[ExpectationResult, ...]
    observations: tuple[Observation, ...]
    final_state: BrakeState
    steps: int  # calls of step

    @property
    def passed(self) -> bool:
        """True when every expectation passed."""
        return all(r.passed for r in self.results)

    @property
    def events(self) -> tuple[Event, ...]:
        """Every event of the run, in order."""
        return tuple(ev for o in self.observations for ev in o.events)

    def report(self) -> str:
        """A text report: a verdict line, then one line per expectation."""
        ok = sum(r.passed for r in self.results)
        lines = [f"{'PASS' if self.passed else 'FAIL'} {self.scenario.name}: {ok}/{len(self.results)} "
                 f"expectations ({self.scenario.source})"]
        for r in self.results:
            lat = f" latency {r.latency * 1e3:.1f} ms" if r.latency is not None else ""
            lines.append(f"  {'ok  ' if r.passed else 'FAIL'} #{r.expectation.index} "
                         f"{r.expectation.describe()}:{lat} {r.detail}")
        return "\n".join(lines)


def run_scenario(scenario: Scenario, config: BrakeConfig | None = None) -> ScenarioResult:
    """Run ``scenario`` through its pure brake policy and check its expectations.

    The policy starts (``initial``) at t = 0 with a timer tick (and the scenario's ``plan``); every
    message is one step at its time ``t`` (clock time = t, stamp as given); a staleness-timer tick runs
    every ``tick_period`` (after the messages of the same time); a restart starts the policy afresh,
    followed by a tick (with the plan again, as a restarted node reads it again). ``config`` defaults to
    the scenario's own (defaults + ``config:``).
    """
    policy = scenario.policy if config is None else scenario.policy.with_contact(config)
    policy.check()
    timed = expand(scenario)
    end = scenario.end
    ticks = [round(k * scenario.tick_period, 9) for k in range(int(end / scenario.tick_period + EPS) + 1)]
    schedule: list[tuple[float, int, int, Timed | None]] = [(x.t, 1, i, x) for i, x in enumerate(timed)
                                                            if x.t <= end + EPS]
    schedule += [(t, 2, i, None) for i, t in enumerate(ticks)]
    schedule.sort(key=lambda k: k[:3])
    state = policy.initial(0.0)
    observations: list[Observation] = []
    last = SAFE_COMMANDS
    steps = 0

    def record(t: float, inputs: Inputs) -> None:
        nonlocal state, last, steps
        state, commands, events = policy.step(state, inputs)
        steps += 1
        if events or commands != last:
            observations.append(Observation(t, commands, events))
            last = commands

    record(0.0, Inputs(0.0, plan=scenario.plan))
    for t, _, _, x in schedule:
        if isinstance(x, Restart):
            state = policy.initial(t)
            record(t, Inputs(t, plan=scenario.plan))
        elif isinstance(x, Message):
            smp = x.sample
            record(t, Inputs(t, (smp,)) if isinstance(smp, FootSample) else Inputs(t, joints=(smp,)))
        else:
            record(t, Inputs(t))
    obs = tuple(observations)
    return ScenarioResult(scenario, check_expectations(scenario.expectations, obs), obs, state, steps)


# --- loading ---------------------------------------------------------------------------------------------

_TOP = ("name", "description", "config", "policy", "predictive", "plan", "tick_period", "duration", "samples",
        "expect")
_OPS = ("stand", "walk", "hold", "set", "drop", "restart", "joints")
_EXPECT_KEYS = ("t", "within", "until", "left", "right", "phase", "event", "fault", "leg", "count")
_NAME = re.compile(r"[a-z][a-z0-9_]*")

C = TypeVar("C")


def _fail(where: str, message: str) -> ScenarioError:
    return ScenarioError(f"{where} {message}")


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _fail(where, f"must be a mapping, got {value!r}.")
    return value


def _number(value: Any, where: str, lo: float, hi: float, finite: bool = True) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if ok and finite:
        ok = math.isfinite(value) and lo <= value <= hi
    if not ok:
        what = f"a finite number in [{lo:g}, {hi:g}]" if finite else "a number (.nan and .inf allowed)"
        raise _fail(where, f"must be {what}, got {value!r}.")
    return float(value)


def _table(cls: type[C], data: dict[str, Any], where: str, required: tuple[str, ...] = ()) -> C:
    """A config-table dataclass from ``data`` (range-checked by exo_core.common.config)."""
    for key in required:
        if key not in data:
            raise _fail(f"{where}.{key}", "is required.")
    try:
        obj: C = from_mapping(cls, data, prefix=f"{where}.")
    except ParameterError as exc:
        raise ScenarioError(str(exc)) from None
    return obj


def _whole(obj: Any, name: str, where: str) -> None:
    value = getattr(obj, name)
    if value != int(value):
        raise _fail(f"{where}.{name}", f"must be a whole number in {spec_of(obj, name).range_text()}, "
                    f"got {value:g}.")


def _load_or_contact(data: dict[str, Any], where: str) -> tuple[float | None, bool | None]:
    if ("load" in data) == ("contact" in data):
        raise _fail(where, "needs exactly one of load (N) and contact (true/false).")
    if "contact" in data:
        if not isinstance(data["contact"], bool):
            raise _fail(f"{where}.contact", f"must be true or false, got {data['contact']!r}.")
        return None, data.pop("contact")
    return _number(data.pop("load"), f"{where}.load", -math.inf, math.inf, finite=False), None


def _interval(data: dict[str, Any], where: str) -> None:
    for key in ("start", "end"):
        if key not in data:
            raise _fail(f"{where}.{key}", "is required.")
    if _number(data["end"], f"{where}.end", 0.0, 1e5) <= _number(data["start"], f"{where}.start", 0.0, 1e5):
        raise _fail(f"{where}.end", f"must be after start ({data['start']:g} s), got {data['end']:g}.")


def _item(raw: Any, where: str) -> Item:
    data = dict(_mapping(raw, where))
    if "t" in data:
        load, contact = _load_or_contact(data, where)
        single = _table(Single, data, where, ("leg",))
        return dataclasses.replace(single, load=load, contact=contact)
    if len(data) != 1 or next(iter(data)) not in _OPS:
        raise _fail(where, f"must be a message {{t, leg, load|contact}} or one of {', '.join(_OPS)}, "
                    f"got keys {sorted(data)}.")
    op, body = next(iter(data.items()))
    where = f"{where}.{op}"
    body = dict(_mapping(body, where))
    if op == "stand":
        return _table(Stand, body, where, ("start", "duration"))
    if op == "walk":
        walk = _table(Walk, body, where, ("start", "cadence", "steps"))
        _whole(walk, "steps", where)
        _whole(walk, "seed", where)
        return walk
    if op == "restart":
        return _table(RestartAt, body, where, ("t",))
    if op == "joints":
        angles = {key: _number(body.pop(key), f"{where}.{key}", -math.inf, math.inf, finite=False)
                  for key in ("left_knee", "right_knee", "left_hip", "right_hip") if key in body}
        return dataclasses.replace(_table(JointsAt, body, where, ("t",)), **angles)
    _interval(body, where)
    if op == "drop":
        legs = body.pop("leg", None)
        allowed = {"left": (Leg.LEFT,), "right": (Leg.RIGHT,), "both": (Leg.LEFT, Leg.RIGHT), "encoders": (),
                   "all": (Leg.LEFT, Leg.RIGHT)}
        if legs not in allowed:
            raise _fail(f"{where}.leg", f"must be one of {', '.join(allowed)}, got {legs!r}.")
        rest = sorted(set(body) - {"start", "end"})
        if rest:
            raise _fail(f"{where}.{rest[0]}", "is not a known field (allowed here: end, leg, start).")
        return Drop(allowed[legs], float(body["start"]), float(body["end"]), legs in ("encoders", "all"))
    load, contact = _load_or_contact(body, where)
    cls = Hold if op == "hold" else SetValues
    return dataclasses.replace(_table(cls, body, where, ("leg",)), load=load, contact=contact)


def _enum(kind: Any, value: Any, where: str) -> Any:
    try:
        return kind(value)
    except ValueError:
        allowed = ", ".join(str(m.value) for m in kind)
        raise _fail(where, f"must be one of {allowed}, got {value!r}.") from None


def _expectation(raw: Any, index: int, where: str) -> Expectation:
    data = _mapping(raw, where)
    unknown = sorted(set(data) - set(_EXPECT_KEYS))
    if unknown:
        allowed = ", ".join(_EXPECT_KEYS)
        raise _fail(f"{where}.{unknown[0]}", f"is not a known field (allowed here: {allowed}).")
    if "t" not in data:
        raise _fail(f"{where}.t", "is required.")
    t = _number(data["t"], f"{where}.t", 0.0, 1e5)
    within = _number(data.get("within", 0.0), f"{where}.within", 0.0, 1e4)
    until = None if "until" not in data else _number(data["until"], f"{where}.until", t, 1e5)
    kw: dict[str, Any] = {}
    kinds = (("left", Brake), ("right", Brake), ("phase", Phase), ("leg", Leg), ("event", EventKind))
    for key, kind in kinds:
        if key in data:
            kw[key] = _enum(kind, data[key], f"{where}.{key}")
    if "fault" in data:
        if kw.setdefault("event", EventKind.FAULT) is not EventKind.FAULT:
            raise _fail(f"{where}.fault", "goes only with event: fault.")
        kw["fault"] = None if data["fault"] == "any" else _enum(Fault, data["fault"], f"{where}.fault")
    if "count" in data:
        count = _number(data["count"], f"{where}.count", 0, 1e6)
        if count != int(count):
            raise _fail(f"{where}.count", f"must be a whole number, got {count:g}.")
        kw["count"] = int(count)
    state_keys = [k for k in ("left", "right", "phase") if k in kw]
    if "event" in kw and state_keys:
        raise _fail(f"{where}.{state_keys[0]}", "cannot be combined with an event or fault expectation.")
    if "event" not in kw:
        if not state_keys:
            raise _fail(where, "needs left, right or phase (a state) or event/fault (an event).")
        for key in ("leg", "count"):
            if key in kw:
                raise _fail(f"{where}.{key}", "goes only with an event or fault expectation.")
    return Expectation(index=index, t=t, within=within, until=until, **kw)


def _list(value: Any, where: str) -> list[Any]:
    if not isinstance(value, list) or not value:
        raise _fail(where, f"must be a non-empty list, got {value!r}.")
    return value


def scenario_from_mapping(data: Any, source: str = "<mapping>") -> Scenario:
    """Parse a scenario mapping; errors are :class:`ScenarioError` naming ``source`` and the field."""
    top = _mapping(data, f"{source}:")
    unknown = sorted(set(top) - set(_TOP))
    if unknown:
        raise _fail(f"{source}: {unknown[0]}", f"is not a known field (allowed: {', '.join(_TOP)}).")
    for key in ("name", "description", "samples", "expect"):
        if key not in top:
            raise _fail(f"{source}: {key}", "is required.")
    name = top["name"]
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise _fail(f"{source}: name", f"must be a lower-case word (letters, digits, _), got {name!r}.")
    description = top["description"]
    if not isinstance(description, str) or not description.strip():
        raise _fail(f"{source}: description", "must be a non-empty text.")
    overrides = _mapping(top.get("config", {}) or {}, f"{source}: config")
    try:
        config = from_mapping(BrakeConfig, overrides, prefix="config.")
        check_config(config)
    except ParameterError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    try:
        chosen = from_mapping(PolicyConfig, {"policy": top.get("policy", "contact"),
                                             "predictive": _mapping(top.get("predictive", {}) or {},
                                                                    f"{source}: predictive")})
        policy = chosen.build(config)
        policy.check()
    except ParameterError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    if "predictive" in top and chosen.policy is PolicyKind.CONTACT:
        raise _fail(f"{source}: predictive", "goes only with policy: predictive.")
    plan = None
    if "plan" in top:
        data = _mapping(top["plan"], f"{source}: plan")
        if sorted(data) != ["step_duration", "step_length"]:
            raise _fail(f"{source}: plan", "needs exactly step_length (m) and step_duration (s), got "
                        f"{sorted(data)}.")
        plan = StepPlan(_number(data["step_length"], f"{source}: plan.step_length", 0.05, 1.5),
                        _number(data["step_duration"], f"{source}: plan.step_duration", 0.05, 5.0))
    node = dict(overrides)
    if chosen.policy is PolicyKind.PREDICTIVE:
        node["policy"] = chosen.policy.value
        node.update({f"predictive.{k}": v for k, v in (top.get("predictive") or {}).items()})
    tick = _number(top.get("tick_period", 0.01), f"{source}: tick_period", 1e-4, 1.0)
    duration = None if "duration" not in top else _number(top["duration"], f"{source}: duration", 0.0, 1e5)
    items = tuple(_item(raw, f"{source}: samples[{i}]") for i, raw in enumerate(_list(top["samples"],
                                                                                      f"{source}: samples")))
    expectations = tuple(_expectation(raw, i, f"{source}: expect[{i}]")
                         for i, raw in enumerate(_list(top["expect"], f"{source}: expect")))
    return Scenario(name, description.strip(), source, MappingProxyType(node), config, tick, items,
                    expectations, duration, policy, plan)


def load_scenario(path: str | Path) -> Scenario:
    """Read and parse one scenario YAML file (:class:`ScenarioError` on any problem)."""
    p = Path(path)
    data = read_yaml(p, ScenarioError, "scenario file")
    return scenario_from_mapping(data, str(p))
