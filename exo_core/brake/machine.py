"""Knee-brake logic: a pure, deterministic state machine from foot contact to brake commands.

:func:`step` ``(state, inputs, config) -> (state, commands, events)`` is the whole logic; it has no
ROS import, no clock and no randomness: time comes in with the inputs (``Inputs.now``, the clock
time at which the samples were received, and ``FootSample.stamp``, the sensor's own time).
Same inputs, same outputs. A node calls it once per contact message and once per staleness-timer
tick (``Inputs(now, ())``), publishes the returned :class:`Commands` (latched) and every
:class:`Event` (on ``/diagnostics``).

Contact per foot (:class:`FootState`)
    Every valid sample has a raw *level*: ``LOADED`` (load >= ``load_on``, or ``contact: true``),
    ``UNLOADED`` (load < ``load_off``, or ``contact: false``) or ``BAND`` (in between). The
    debounced contact becomes true after an uninterrupted run of ``LOADED`` samples spanning
    ``debounce`` seconds of sample time (``stamp``), false after such a run of ``UNLOADED``
    samples; a ``BAND`` sample keeps the debounced state (hysteresis) and breaks any run.
    Unknown (``None``) after a (re)start and after every invalid sample or stale period of that
    foot. A foot is *clear* when its latest sample is ``UNLOADED`` and the current unloaded run
    spans at least ``debounce``: only a clear foot's knee may be unlocked.

Normal gait (paper §3.4)
    ``DOUBLE_SUPPORT`` (both knees locked) -> the foot that leaves the ground (debounced off:
    ``LIFTOFF``) becomes the swing leg: ``X_STANCE``, the stance knee X locked, the swing knee
    unlocked once the swing foot is clear. The swing foot's debounced contact, at least
    ``min_swing_time`` after its liftoff (the start of the unloaded run that last made its contact
    false), is a ``TOUCHDOWN``: ``DOUBLE_SUPPORT`` again. The previous stance knee unlocks when its
    own foot has lifted off and is clear.

Invariant (checked after every step by the property tests)
    A knee is commanded ``UNLOCKED`` only in ``X_STANCE``, only the swing knee, only while its foot
    is clear (latest valid sample unloaded, for at least ``debounce``), fresh (no STALE), and only
    while the stance foot's latest sample is not unloaded (so a "both feet off" reading locks both
    at once, before any debounce or flight timeout). Everything else is ``LOCKED``. Hence at most
    one knee is unlocked, and never a loaded one or one whose contact is unknown.

Scuff rejection (choice: "lock now, decide later")
    Any raw load at or above ``load_off`` on the swing foot locks its knee at once (the invariant
    says a loaded foot's knee is never free; a knee locked for a few tens of milliseconds
    mid-swing is the lesser risk than a free knee under load). Whether that load is a touchdown is
    decided separately: it must reach ``load_on``, persist ``debounce`` and come at least
    ``min_swing_time`` after the liftoff. If the foot becomes clear again first, the phase never
    changed, a ``SCUFF_REJECTED`` event says why, and the knee unlocks (it has been clear for the
    debounce by then). An early contact that persists past ``min_swing_time`` (a stumble: the
    user catches themselves on the swing foot) *is* a touchdown, at that moment; and if the stance
    foot lifts off while the swing foot is in debounced contact, the dwell is waived: the swing
    foot is clearly carrying the user.

Fail-safe (``Phase.SAFE``: both knees locked)
    Entered with a ``FAULT`` event (reason, counter + 1) on: no valid sample of a foot for more than
    ``stale_timeout`` of clock time (``STALE``, checked on every step, timer ticks included; a foot
    never heard from since the start counts from the start; a sample stamped more than
    ``stale_timeout`` before the clock is rejected as stale on arrival, named late, frozen or unset);
    a NaN/inf load, stamp or clock
    (``NON_FINITE``); a load outside ``[load_min, load_max]`` (``OUT_OF_RANGE``); a stamp older than
    the foot's previous one, or a clock going backwards (``TIME_BACKWARDS``); both feet unloaded
    for ``max_flight_time`` of sample time (``FLIGHT``); the stance foot lifting off while the
    swing foot is not in contact (``IMPOSSIBLE``); and every (re)start (``RESTART``: the state of
    :func:`initial_state`, announced by the first step). An invalid sample is discarded and resets
    that foot's contact to unknown. A fault kind is counted (and gets a ``FAULT`` event) when it
    joins the active set; the set is cleared on recovery.

Recovery (choice)
    ``SAFE`` is left (``RECOVERED``) only after the contact pattern has been consistent for
    ``recovery_time`` of clock time without any fault: both feet fresh and finite, both debounced
    contacts known, at least one foot in contact. It goes to ``DOUBLE_SUPPORT`` if both feet are
    in contact, else to the stance phase of the loaded foot; the other knee unlocks only when that
    foot is clear (by construction: it was seen unloaded for the debounce).

Default thresholds (documented on :class:`BrakeConfig`)
    ``load_off`` 40 N / ``load_on`` 100 N: above an insole's swing-phase preload from the shoe and
    strap (typically 10-20 N), far below the stance load of a person with an exoskeleton and payload
    (700-1300 N). ``debounce`` 20 ms: four samples at 200 Hz, short against the 90-150 ms double
    support of 80-125 steps/min. ``min_swing_time`` 0.2 s: about half the swing at 125 steps/min
    (0.38 s), where a mid-swing scuff happens. ``stale_timeout`` 50 ms: ten samples at 200 Hz.
    ``max_flight_time`` 0.1 s. ``recovery_time`` 0.5 s: about one step.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

from exo_core.common.config import check, param, validate
from exo_core.common.errors import ParameterError
from exo_core.common.types import Leg

EPS = 1e-9  # s: tolerance of time comparisons (sample times are sums of float periods)

# The enums below (and ``Leg``) hash by identity (``__hash__ = object.__hash__``): Enum's own ``__hash__`` is
# a Python function, and step() looks members up in dicts and sets many times per message (bench_brake,
# bench/README.md). Members are singletons compared by identity, so every dict and set behaves the same.


class Brake(Enum):
    """Command to one knee brake."""

    __hash__ = object.__hash__

    LOCKED = "locked"
    UNLOCKED = "unlocked"


class Phase(Enum):
    """State of the state machine, published by the node as its value string."""

    __hash__ = object.__hash__

    SAFE = "safe"  # fail-safe: both locked, waiting for a consistent contact pattern
    DOUBLE_SUPPORT = "double_support"  # both feet loaded, both locked
    LEFT_STANCE = "left_stance"  # left foot loaded, left knee locked, right (swing) knee free when clear
    RIGHT_STANCE = "right_stance"

    @property
    def stance_leg(self) -> Leg | None:
        """The stance leg of a single-support phase, else None."""
        return _STANCE_LEG.get(self)


_STANCE_LEG = {Phase.LEFT_STANCE: Leg.LEFT, Phase.RIGHT_STANCE: Leg.RIGHT}
_STANCE_PHASE = {Leg.LEFT: Phase.LEFT_STANCE, Leg.RIGHT: Phase.RIGHT_STANCE}


#: s: a sample stamped this long before the clock was never stamped (ROS time 0, or another clock's epoch).
STAMP_UNSET = 3600.0


class Fault(Enum):
    """Why the logic is in the fail-safe state."""

    __hash__ = object.__hash__

    STALE = "stale"  # no valid sample of a foot for longer than stale_timeout
    NON_FINITE = "non_finite"  # NaN/inf load, stamp or clock
    OUT_OF_RANGE = "out_of_range"  # load outside [load_min, load_max]
    TIME_BACKWARDS = "time_backwards"  # a foot's stamp older than its previous one, or the clock going back
    FLIGHT = "flight"  # both feet unloaded for max_flight_time
    IMPOSSIBLE = "impossible_sequence"  # the stance foot lifted off while the swing foot is not in contact
    RESTART = "restart"  # the logic (re)started


class Level(Enum):
    """Raw level of one valid sample against the hysteresis thresholds."""

    __hash__ = object.__hash__

    LOADED = "loaded"  # load >= load_on, or contact true
    BAND = "band"  # load_off <= load < load_on
    UNLOADED = "unloaded"  # load < load_off, or contact false


class EventKind(Enum):
    """What an :class:`Event` reports."""

    __hash__ = object.__hash__

    TOUCHDOWN = "touchdown"  # swing foot accepted as a stance foot
    LIFTOFF = "liftoff"  # a stance foot left the ground in double support: it is the swing foot now
    LOCK = "lock"  # a knee brake command changed to LOCKED
    UNLOCK = "unlock"  # ... to UNLOCKED
    FAULT = "fault"  # a fault kind became active (fail-safe)
    RECOVERED = "recovered"  # the fail-safe state was left
    SCUFF_REJECTED = "scuff_rejected"  # a load on the swing foot was not a touchdown


@dataclass(frozen=True)
class BrakeConfig:
    """Parameters of the brake logic (defaults and their reasons: module docstring)."""

    load_on: float = param(100.0, "vertical foot load at or above which a foot is in contact (upper "
                           "hysteresis threshold)", "N", 0.0, 5000.0, lo_open=True)
    load_off: float = param(40.0, "vertical foot load below which a foot is clear (lower hysteresis "
                            "threshold); at or above it the knee is always locked", "N", 0.0, 5000.0)
    debounce: float = param(0.02, "sample time a new contact state must persist before it is accepted",
                            "s", 0.0, 0.2)
    min_swing_time: float = param(0.2, "minimum swing dwell: contact earlier than this after liftoff is not "
                                  "a touchdown (scuff)", "s", 0.0, 2.0)
    stale_timeout: float = param(0.05, "clock time without a valid sample of a foot before it is stale "
                                 "(fail-safe)", "s", 0.001, 2.0)
    max_flight_time: float = param(0.1, "sample time both feet may be unloaded before it is a fault (a "
                                   "walker has no flight phase)", "s", 0.0, 2.0, lo_open=True)
    recovery_time: float = param(0.5, "clock time the contact pattern must stay consistent before the "
                                 "fail-safe state is left", "s", 0.0, 10.0)
    load_min: float = param(-100.0, "lowest plausible load reading (below: rejected as out of range)",
                            "N", -5000.0, 0.0)
    load_max: float = param(5000.0, "highest plausible load reading (above: rejected as out of range)",
                            "N", 0.0, 20000.0, lo_open=True)


#: The brake node's defaults (its parameters, ``msgs_doc/brake_logic.md``): the table's, with the debounce of
#: two samples of the graph's default insoles (the plant's, noise-free at 1 kHz), so that nodes started
#: with their defaults walk; with the table's 20 ms the trailing knee is freed too late and the walker
#: falls (docs/devices.md). A device with slower insoles sets two of its sample periods.
NODE_DEFAULTS = BrakeConfig(debounce=0.002)


def validate_config(config: BrakeConfig) -> list[str]:
    """Every problem of ``config``, one sentence each (empty: valid): ranges, then cross-field checks."""
    problems = validate(config)
    if problems:
        return problems
    c = config
    if not c.load_off < c.load_on:
        problems.append(f"load_off must be below load_on ({c.load_on:g} N) for the hysteresis, "
                        f"got {c.load_off:g} N.")
    if not c.load_min < c.load_off:
        problems.append(f"load_min must be below load_off ({c.load_off:g} N) so a clear foot can be read, "
                        f"got {c.load_min:g} N.")
    if not c.load_on <= c.load_max:
        problems.append(f"load_max must be at least load_on ({c.load_on:g} N) so a loaded foot can be read, "
                        f"got {c.load_max:g} N.")
    return problems


def check_config(config: BrakeConfig) -> None:
    """Raise :class:`~exo_core.common.errors.ParameterError` with the first problem of ``config``."""
    check(config)
    problems = validate_config(config)
    if problems:
        raise ParameterError(problems[0])


@dataclass(frozen=True, slots=True)
class FootSample:
    """One contact reading of one foot: a vertical load (N) or a boolean contact, never both."""

    leg: Leg
    stamp: float  # s, sensor/header time
    load: float | None = None  # N, vertical load (WrenchStamped force.z)
    contact: bool | None = None  # from a boolean contact topic

    def __post_init__(self) -> None:
        if (self.load is None) == (self.contact is None):
            raise ParameterError("a FootSample needs exactly one of load (N) and contact (bool).")


@dataclass(frozen=True, slots=True)
class JointSample:
    """One reading of the exoskeleton's encoders: the knee and hip angle of each leg, rad (theta of eq. 4:
    knee = thigh - shin, hip = trunk - thigh, absolute angles from the upward vertical)."""

    stamp: float  # s, sensor/header time
    knee: tuple[float, float]  # (left, right)
    hip: tuple[float, float]  # (left, right)


@dataclass(frozen=True, slots=True)
class StepPlan:
    """The planner's step: length (m, ankle to ankle at touchdown) and single-support duration (s)."""

    step_length: float
    step_duration: float


@dataclass(frozen=True, slots=True)
class Inputs:
    """What one step sees: the clock time of receipt and the samples received (empty: a timer tick).

    ``joints`` (encoder readings) and ``plan`` (the planner's latest step) are read by the policies
    that use them (:mod:`exo_core.brake.predictive`); the contact logic here ignores them."""

    now: float  # s, receive/clock time
    samples: tuple[FootSample, ...] = ()
    joints: tuple[JointSample, ...] = ()
    plan: StepPlan | None = None


@dataclass(frozen=True, slots=True)
class Commands:
    """The brake command per knee and the state machine state."""

    left: Brake
    right: Brake
    phase: Phase

    def brake(self, leg: Leg) -> Brake:
        """The command of ``leg``'s knee."""
        return self.left if leg is Leg.LEFT else self.right


def _commands_table() -> dict[tuple[Phase, Brake, Brake], Commands]:
    return {(p, a, b): Commands(a, b, p) for p in Phase for a in Brake for b in Brake}


_COMMANDS = _commands_table()
SAFE_COMMANDS = _COMMANDS[Phase.SAFE, Brake.LOCKED, Brake.LOCKED]


@dataclass(frozen=True, slots=True)
class Event:
    """Something the node reports: a transition, a brake change, a fault or a recovery."""

    time: float  # s, clock time (Inputs.now) of the step that produced it
    kind: EventKind
    leg: Leg | None
    fault: Fault | None
    reason: str  # one sentence, for /diagnostics


_FAULTS = tuple(Fault)
_FAULT_INDEX = {f: i for i, f in enumerate(_FAULTS)}


@dataclass(frozen=True, slots=True)
class FaultCounts(Mapping[Fault, int]):
    """Immutable mapping fault -> number of times it became active (every fault kind is a key)."""

    table: tuple[int, ...] = (0,) * len(_FAULTS)  # counts in Fault declaration order

    def __getitem__(self, fault: Fault) -> int:
        return self.table[_FAULT_INDEX[fault]]

    def __iter__(self) -> Iterator[Fault]:
        return iter(_FAULTS)

    def __len__(self) -> int:
        return len(_FAULTS)

    def bumped(self, fault: Fault) -> FaultCounts:
        """A copy with ``fault`` counted once more."""
        i = _FAULT_INDEX[fault]
        v = self.table
        return FaultCounts(v[:i] + (v[i] + 1,) + v[i + 1:])


@dataclass(frozen=True, slots=True)
class FootState:
    """Contact filter of one foot (hysteresis + debounce) and its time anchors."""

    contact: bool | None = None  # debounced contact; None: unknown
    level: Level | None = None  # raw level of the latest valid sample; None: none since the last reset
    run_since: float = 0.0  # s (stamp): first sample of the current uninterrupted run of `level`
    last_stamp: float | None = None  # s: the latest finite stamp (reference for TIME_BACKWARDS)
    last_rx: float | None = None  # s (clock): receipt of the latest valid sample
    off_since: float | None = None  # s (stamp): start of the unloaded run that last made contact false
    value: float = math.nan  # the latest valid load, N (contact samples: 1.0 / 0.0)
    by_load: bool = True  # the latest valid sample was a load (else a boolean contact)

    def clear(self, debounce: float) -> bool:
        """True when the latest sample is unloaded and the unloaded run spans ``debounce`` (s)."""
        return (self.level is Level.UNLOADED and self.last_stamp is not None
                and self.last_stamp - self.run_since >= debounce - EPS)

    def reset(self) -> FootState:
        """Contact unknown again; the time anchors are kept."""
        return FootState(last_stamp=self.last_stamp, last_rx=self.last_rx)


@dataclass(frozen=True, slots=True)
class Scuff:
    """A load episode on the swing foot that is not (yet) a touchdown."""

    leg: Leg
    since: float  # s (stamp): first sample at or above load_off
    peak: float  # N (contact samples: 1.0)
    reached_contact: bool  # the debounced contact became true during the episode


@dataclass(frozen=True, slots=True)
class BrakeState:
    """Everything :func:`step` remembers."""

    phase: Phase
    left: FootState
    right: FootState
    active: frozenset[Fault]  # faults since the last recovery; non-empty exactly in Phase.SAFE
    counts: FaultCounts
    commands: Commands  # the latest commands (LOCK/UNLOCK events are their changes)
    started: float | None  # s (clock): (re)start time; None until the first step
    clock: float | None  # s: Inputs.now of the latest step with a finite clock
    calm_since: float | None  # s (clock): since when the pattern has been consistent (in SAFE)
    scuff: Scuff | None
    announce: bool  # the RESTART fault event is still to be emitted
    reason: str  # the latest fault reason
    rejected: int  # samples discarded as invalid
    memory: Any = None  # what a policy built on this logic remembers besides (exo_core.brake.predictive)

    def foot(self, leg: Leg) -> FootState:
        """The contact filter of ``leg``'s foot."""
        return self.left if leg is Leg.LEFT else self.right


RESTART_REASON = "brake logic (re)started: both knees locked until a consistent contact pattern is seen."


def initial_state(now: float | None = None) -> BrakeState:
    """The state after a (re)start at clock time ``now`` (s; None: the first step's time).

    Phase SAFE, both knees locked, the RESTART fault active and counted; the first :func:`step`
    emits its FAULT event. A foot not heard from within ``stale_timeout`` of the start is stale.
    """
    return BrakeState(phase=Phase.SAFE, left=FootState(), right=FootState(),
                      active=frozenset({Fault.RESTART}), counts=FaultCounts().bumped(Fault.RESTART),
                      commands=SAFE_COMMANDS, started=now, clock=None, calm_since=None, scuff=None,
                      announce=True, reason=RESTART_REASON, rejected=0)


def _fmt_load(value: float, is_load: bool) -> str:
    if is_load:
        return f"load {value:.0f} N"
    return "contact true" if value else "contact false"


class _Step:
    """The mutable working copy of one :func:`step` (never escapes it)."""

    def __init__(self, state: BrakeState, now: float, config: BrakeConfig) -> None:
        self.c = config
        self.now = now
        self.started: float | None = state.started if state.started is not None else now
        self.phase = state.phase
        self.feet = {Leg.LEFT: state.left, Leg.RIGHT: state.right}
        self.active = state.active
        self.counts = state.counts
        self.calm_since = state.calm_since
        self.scuff = state.scuff
        self.reason = state.reason
        self.rejected = state.rejected
        self.faulted = False
        self.events: list[Event] = []

    def emit(self, kind: EventKind, leg: Leg | None, reason: str, fault: Fault | None = None) -> None:
        self.events.append(Event(self.now, kind, leg, fault, reason))

    def fault(self, fault: Fault, reason: str, leg: Leg | None = None) -> None:
        """Go to (or stay in) SAFE; count and report ``fault`` if it is not active yet."""
        self.faulted = True
        self.phase = Phase.SAFE
        self.scuff = None
        self.calm_since = None
        self.reason = reason
        if fault not in self.active:
            self.active = self.active | {fault}
            self.counts = self.counts.bumped(fault)
            self.emit(EventKind.FAULT, leg, reason, fault)

    def reject(self, leg: Leg, fault: Fault, reason: str, stamp: float | None) -> None:
        """Discard an invalid sample: fault, and the foot's contact becomes unknown."""
        self.rejected += 1
        old = self.feet[leg]
        self.feet[leg] = FootState(last_stamp=old.last_stamp if stamp is None else stamp, last_rx=old.last_rx)
        self.fault(fault, reason, leg)

    def check_stale(self) -> None:
        timeout = self.c.stale_timeout
        stale = []
        for leg, fs in self.feet.items():
            ref = fs.last_rx if fs.last_rx is not None else self.started
            gap = self.now - (self.now if ref is None else ref)
            if gap > timeout + EPS:
                since = "since the start" if fs.last_rx is None else f"for {gap:.3f} s"
                stale.append((leg, f"{leg.value} foot: no valid contact data {since}"))
                self.feet[leg] = fs.reset()
        if stale:
            self.fault(Fault.STALE, "; ".join(text for _, text in stale) + f" (stale_timeout {timeout:g} s).",
                       stale[0][0] if len(stale) == 1 else None)

    def sample(self, s: FootSample) -> None:
        """Validate one sample, update its foot's filter, then the phase."""
        leg, stamp, c = s.leg, s.stamp, self.c
        fs = self.feet[leg]
        if not math.isfinite(stamp):
            self.reject(leg, Fault.NON_FINITE, f"{leg.value} foot: sample stamp is {stamp!r}.", None)
            return
        age = self.now - stamp
        if age > STAMP_UNSET:  # never stamped (ROS time 0) or stamped on another clock
            self.reject(leg, Fault.STALE, f"{leg.value} foot: sample stamped {age:.6g} s before the clock "
                        "(a zero or unset stamp?).", None)
            return
        if fs.last_stamp is not None and stamp < fs.last_stamp:
            self.reject(leg, Fault.TIME_BACKWARDS, f"{leg.value} foot: sample stamp {stamp:.6f} s is older "
                        f"than the previous one ({fs.last_stamp:.6f} s).", stamp)
            return
        if age > c.stale_timeout + EPS:  # stale on arrival: late, or a stamp that no longer advances
            what = "the stamp repeats the previous one: frozen" if stamp == fs.last_stamp else "late"
            self.reject(leg, Fault.STALE, f"{leg.value} foot: sample stamped {age:.6g} s before the clock "
                        f"(stale_timeout {c.stale_timeout:g} s; {what}).", None)
            return
        load = s.load
        if load is None:
            value = 1.0 if s.contact else 0.0
            level = Level.LOADED if s.contact else Level.UNLOADED
        else:
            value = load
            if not math.isfinite(load):
                self.reject(leg, Fault.NON_FINITE, f"{leg.value} foot: load is {load!r}.", stamp)
                return
            if not c.load_min <= load <= c.load_max:
                self.reject(leg, Fault.OUT_OF_RANGE, f"{leg.value} foot: load {load:g} N is outside the "
                            f"plausible range [{c.load_min:g}, {c.load_max:g}] N.", stamp)
                return
            level = (Level.LOADED if load >= c.load_on else Level.UNLOADED if load < c.load_off
                     else Level.BAND)
        run_since = fs.run_since if level is fs.level else stamp
        contact, off_since = fs.contact, fs.off_since
        if stamp - run_since >= c.debounce - EPS:
            if level is Level.LOADED:
                contact = True
            elif level is Level.UNLOADED and contact is not False:
                contact, off_since = False, run_since
        fs = FootState(contact, level, run_since, stamp, self.now, off_since, value, load is not None)
        self.feet[leg] = fs
        self.check_flight()
        if self.phase is not Phase.SAFE:
            self.advance(leg, fs)

    def check_flight(self) -> None:
        left, right = self.feet[Leg.LEFT], self.feet[Leg.RIGHT]
        if left.level is Level.UNLOADED and right.level is Level.UNLOADED:
            assert left.last_stamp is not None and right.last_stamp is not None
            both = min(left.last_stamp - left.run_since, right.last_stamp - right.run_since)
            if both >= self.c.max_flight_time - EPS:
                self.fault(Fault.FLIGHT, f"both feet unloaded for {both:.3f} s (max_flight_time "
                           f"{self.c.max_flight_time:g} s).")

    def touchdown(self, leg: Leg, why: str) -> None:
        self.phase = Phase.DOUBLE_SUPPORT
        self.scuff = None
        self.emit(EventKind.TOUCHDOWN, leg, f"{leg.value} foot touchdown{why}: double support.")

    def liftoff(self, leg: Leg) -> None:
        self.phase = _STANCE_PHASE[leg.other]
        self.emit(EventKind.LIFTOFF, leg, f"{leg.value} foot lifted off: {leg.other.value} stance, "
                  f"{leg.value} swing.")

    def advance(self, leg: Leg, fs: FootState) -> None:
        """Phase transitions after a valid sample of ``leg`` (not in SAFE)."""
        c = self.c
        if self.phase is Phase.DOUBLE_SUPPORT:
            if fs.contact is False:
                self.liftoff(leg)
            return
        other = self.feet[leg.other]
        if leg is self.phase.stance_leg:
            if fs.contact is False:
                if other.contact is True:
                    self.touchdown(leg.other, f" (dwell waived: the {leg.value} stance foot lifted off)")
                    self.liftoff(leg)
                else:
                    self.fault(Fault.IMPOSSIBLE, f"{leg.value} stance foot lifted off while the "
                               f"{leg.other.value} swing foot is not in contact.", leg)
            return
        # a sample of the swing foot
        sc = self.scuff
        if fs.level is not Level.UNLOADED:
            if sc is None:
                sc = Scuff(leg, fs.run_since, fs.value, False)
            sc = Scuff(leg, sc.since, max(sc.peak, fs.value), sc.reached_contact or fs.contact is True)
            self.scuff = sc
        assert fs.last_stamp is not None
        if (fs.contact is True and fs.off_since is not None
                and fs.last_stamp - fs.off_since >= c.min_swing_time - EPS):
            self.touchdown(leg, "")
        elif sc is not None and fs.clear(c.debounce):
            if sc.reached_contact:
                why = f"before min_swing_time {c.min_swing_time:g} s after liftoff"
            elif sc.peak >= (c.load_on if fs.by_load else 1.0):
                why = f"shorter than the debounce {c.debounce:g} s"
            else:
                why = f"below load_on {c.load_on:g} N"
            what = f"{_fmt_load(sc.peak, fs.by_load)} for {fs.run_since - sc.since:.3f} s"
            self.emit(EventKind.SCUFF_REJECTED, leg, f"{leg.value} foot: {what} mid-swing is not a touchdown "
                      f"({why}).")
            self.scuff = None

    def try_recover(self) -> None:
        """In SAFE: leave it once the pattern has been consistent for recovery_time."""
        c, now = self.c, self.now
        left, right = self.feet[Leg.LEFT], self.feet[Leg.RIGHT]
        consistent = (not self.faulted
                      and left.last_rx is not None and now - left.last_rx <= c.stale_timeout + EPS
                      and right.last_rx is not None and now - right.last_rx <= c.stale_timeout + EPS
                      and left.contact is not None and right.contact is not None
                      and (left.contact or right.contact))
        if not consistent:
            self.calm_since = None
            return
        if self.calm_since is None:
            self.calm_since = now
        if now - self.calm_since < c.recovery_time - EPS:
            return
        if left.contact and right.contact:
            self.phase, pattern = Phase.DOUBLE_SUPPORT, "both feet in contact"
        else:
            stance = Leg.LEFT if left.contact else Leg.RIGHT
            self.phase, pattern = _STANCE_PHASE[stance], f"{stance.value} foot in contact only"
        cleared = ", ".join(f.value for f in _FAULTS if f in self.active)
        self.emit(EventKind.RECOVERED, None, f"contact consistent for {now - self.calm_since:.3f} s "
                  f"({pattern}): fail-safe left after {cleared}.")
        self.active = frozenset()
        self.calm_since = None

    def commands(self) -> Commands:
        """The brake commands of the current phase and feet (the invariant lives here)."""
        stance = self.phase.stance_leg
        if stance is None:
            return _COMMANDS[self.phase, Brake.LOCKED, Brake.LOCKED]
        swing = self.feet[stance.other]
        swing_free = (swing.clear(self.c.debounce) and self.feet[stance].level in _BEARING)
        brake = Brake.UNLOCKED if swing_free else Brake.LOCKED
        if stance is Leg.LEFT:
            return _COMMANDS[self.phase, Brake.LOCKED, brake]
        return _COMMANDS[self.phase, brake, Brake.LOCKED]

    def brake_events(self, old: Commands, new: Commands) -> None:
        for leg in (Leg.LEFT, Leg.RIGHT):
            a, b = old.brake(leg), new.brake(leg)
            if a is b:
                continue
            if b is Brake.UNLOCKED:
                self.emit(EventKind.UNLOCK, leg, f"{leg.value} knee unlocked: swing foot clear in "
                          f"{new.phase.value}.")
            else:
                self.emit(EventKind.LOCK, leg, f"{leg.value} knee locked: {self.lock_cause(leg, new)}.")

    def lock_cause(self, leg: Leg, new: Commands) -> str:
        if new.phase is Phase.SAFE:
            return "fail-safe (" + ", ".join(f.value for f in _FAULTS if f in self.active) + ")"
        if new.phase is Phase.DOUBLE_SUPPORT:
            return "double support"
        if leg is new.phase.stance_leg:
            return "stance leg"
        fs = self.feet[leg]
        if fs.level is not Level.UNLOADED:
            return f"{leg.value} swing foot reads {_fmt_load(fs.value, fs.by_load)}"
        if not fs.clear(self.c.debounce):
            return f"{leg.value} foot not clear for the debounce yet"
        return f"{leg.other.value} stance foot reads unloaded"

    def freeze(self, commands: Commands, clock: float | None) -> BrakeState:
        return BrakeState(self.phase, self.feet[Leg.LEFT], self.feet[Leg.RIGHT], self.active, self.counts,
                          commands, self.started, clock, self.calm_since, self.scuff, False,
                          self.reason, self.rejected)

    def inputs(self, inputs: Inputs) -> None:
        """Everything of ``inputs`` besides the clock (a policy adds its own inputs here)."""
        for s in inputs.samples:
            self.sample(s)

    def after_inputs(self) -> None:
        """After the inputs, before the recovery check (a policy's time-driven transitions)."""


_BEARING = (Level.LOADED, Level.BAND)


def step(state: BrakeState, inputs: Inputs, config: BrakeConfig) -> tuple[BrakeState, Commands,
                                                                          tuple[Event, ...]]:
    """Advance the brake logic by one message (or timer tick): new state, commands, events.

    Pure and deterministic. ``config`` must be valid (:func:`check_config`; not re-checked here,
    for speed). Events are in the order they happened, all with ``time = inputs.now`` (with a
    non-finite clock: the latest finite clock time, or 0.0 before any).
    """
    now = inputs.now
    finite = math.isfinite(now)
    w = _Step(state, now if finite else (state.clock if state.clock is not None else 0.0), config)
    return run(w, state, inputs)


def run(w: _Step, state: BrakeState, inputs: Inputs) -> tuple[BrakeState, Commands, tuple[Event, ...]]:
    """One step of the working copy ``w`` made from ``state`` (the body of :func:`step`, shared with the
    policies built on this logic): restart announcement, clock checks, staleness, inputs, recovery,
    commands and their events."""
    now = inputs.now
    finite = math.isfinite(now)
    if state.announce:
        w.emit(EventKind.FAULT, None, RESTART_REASON, Fault.RESTART)
    if not finite:
        w.started = state.started
        w.fault(Fault.NON_FINITE, f"clock time is {now!r}.")
        w.brake_events(state.commands, SAFE_COMMANDS)
        return w.freeze(SAFE_COMMANDS, state.clock), SAFE_COMMANDS, tuple(w.events)
    if state.clock is not None and now < state.clock:
        w.feet = {leg: FootState(last_stamp=fs.last_stamp) for leg, fs in w.feet.items()}
        w.started = now
        w.fault(Fault.TIME_BACKWARDS, f"clock went backwards from {state.clock:.6f} s to {now:.6f} s.")
    w.check_stale()
    w.inputs(inputs)
    w.after_inputs()
    if w.phase is Phase.SAFE:
        w.try_recover()
    new = w.commands()
    if new is not state.commands:
        w.brake_events(state.commands, new)
    return w.freeze(new, now), new, tuple(w.events)
