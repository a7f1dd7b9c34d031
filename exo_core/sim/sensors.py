"""Simulated insoles and joint encoders: the true signals of the plant in, the readings a device gives out.

Each sensor samples on its own clock (``k / rate`` from the start; an event-triggered insole also at
every touchdown and then from there), and each reading arrives ``latency`` after its sampling instant
(:class:`Reading`). Noise, bias, creep, chatter, dropouts and quantisation follow the profile
(:mod:`exo_core.devices.profiles`); every random draw comes from the generator given, so a walk is
reproducible from its seed. Call :meth:`InsoleSim.measure` / :meth:`EncoderSim.measure` at the time
:attr:`next_time` says, with the plant's true value then.

:class:`SensedPlant` drives a plant from one sensor stop to the next (a sampling instant or a reading's
arrival) and hands out the readings as they arrive: the closed loop (:mod:`exo_core.sim.closed_loop`) and
the plant node's lockstep loop (:mod:`exo_core.sim.lockstep`) both walk through it, so the brake logic
sees the same readings at the same instants in one process and over DDS.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from exo_core.brake.machine import FootSample, JointSample
from exo_core.common.types import Leg
from exo_core.devices.profiles import EncoderProfile, InsoleProfile, SensorProfile
from exo_core.sim.plant import Plant, PlantEvent

CONTACT_LOAD = 1.0  # N: a true load above this is a foot on the ground (for the chatter after a change)


@dataclass(frozen=True)
class Injection:
    """A disturbance of one insole's readings from ``start`` to ``end`` (s): ``"scuff"`` (the reading is at
    least ``load`` N: the foot brushing the floor) or ``"chatter"`` (each reading is 0 N or the true
    load, at random)."""

    leg: Leg
    start: float
    end: float
    kind: str
    load: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("scuff", "chatter"):
            raise ValueError(f"an injection is a scuff or chatter, got {self.kind!r}.")


ENCODERS = "encoders"  # the source of the encoder readings (a foot's: "left_foot", "right_foot")


def foot_source(leg: Leg) -> str:
    """The source of a foot's insole readings: ``"<leg>_foot"``."""
    return f"{leg.value}_foot"


def source(sample: FootSample | JointSample) -> str:
    """Where a reading comes from: :func:`foot_source` (an insole) or :data:`ENCODERS`."""
    return foot_source(sample.leg) if isinstance(sample, FootSample) else ENCODERS


@dataclass(frozen=True)
class Reading:
    """A reading and when it arrives at the brake logic (s); ``shear``: a foot reading's true horizontal
    ground force at the sampling instant (N; the simulation's, not the insole's: an insole measures the
    normal load only)."""

    arrival: float
    sample: FootSample | JointSample
    shear: float = 0.0


class InsoleSim:
    """One foot's pressure insole."""

    def __init__(self, leg: Leg, profile: InsoleProfile, rng: np.random.Generator,
                 injections: tuple[Injection, ...] = ()) -> None:
        self.leg, self.p, self.rng = leg, profile, rng
        self.injections = tuple(i for i in injections if i.leg is leg)
        self.period = 1.0 / profile.rate
        self._k = 0
        self._origin = 0.0
        self.next_time = 0.0
        self._on: bool | None = None
        self._before = 0.0  # the true load before the latest contact change
        self._last = 0.0
        self._chatter_until = -math.inf

    def resync(self, t: float) -> None:
        """An event-triggered sample at ``t``: the clock restarts there."""
        self._origin, self._k = t, 0
        self.next_time = t

    def measure(self, t: float, load: float) -> Reading | None:
        """The reading of the sample at ``t`` of true load ``load`` (N); None when it is lost."""
        p = self.p
        self._k += 1
        self.next_time = self._origin + self._k * self.period if not p.event_triggered else t + self.period
        on = load > CONTACT_LOAD
        if self._on is not None and on is not self._on and p.chatter > 0.0:
            self._before, self._chatter_until = self._last, t + p.chatter
        self._on, self._last = on, load
        if p.dropout > 0.0 and self.rng.random() < p.dropout:
            return None
        value = load
        if t < self._chatter_until and self.rng.random() < 0.5:
            value = self._before
        for inj in self.injections:
            if inj.start <= t <= inj.end:
                if inj.kind == "scuff":
                    value = max(value, inj.load)
                elif self.rng.random() < 0.5:
                    value = 0.0
        value += p.bias + p.drift * t
        if p.noise > 0.0:
            value += p.noise * float(self.rng.standard_normal())
        return Reading(t + p.latency, FootSample(self.leg, t, load=value))

    def measure_ground(self, t: float, force: tuple[float, float]) -> Reading | None:
        """:meth:`measure` of the ground force ``(horizontal, vertical)`` (N); the reading keeps the true
        horizontal force as its ``shear``."""
        r = self.measure(t, force[1])
        return None if r is None else Reading(r.arrival, r.sample, force[0])


class EncoderSim:
    """The knee and hip encoders of both legs."""

    def __init__(self, profile: EncoderProfile, rng: np.random.Generator) -> None:
        self.p, self.rng = profile, rng
        self.period = 1.0 / profile.rate
        self._k = 0
        self.next_time = 0.0

    def _read(self, angle: float) -> float:
        p = self.p
        if p.noise > 0.0:
            angle += p.noise * float(self.rng.standard_normal())
        if p.resolution > 0.0:
            angle = p.resolution * round(angle / p.resolution)
        return angle

    def measure(self, t: float, theta: dict[str, float], event: bool = False) -> Reading:
        """The reading at ``t`` of the true joint angles ``theta`` (rad, ``"left_knee"`` etc.); ``event``:
        an extra reading at a touchdown (the sample clock is left as it is)."""
        if not event:
            self._k += 1
            self.next_time = self._k * self.period
        knee = (self._read(theta["left_knee"]), self._read(theta["right_knee"]))
        hip = (self._read(theta["left_hip"]), self._read(theta["right_hip"]))
        return Reading(t + self.p.latency, JointSample(t, knee, hip))


@dataclass
class Stop:
    """Where :meth:`SensedPlant.advance` stopped: the plant's events on the way, the readings arriving now
    (in order: by arrival, then as taken: left insole, right insole, encoders), and ``sampled`` False when
    the plant stopped between sensor instants (a touchdown or a fall that no sensor reports at once):
    nothing was sampled or delivered, only the plant's true state is new."""

    time: float
    events: list[PlantEvent] = field(default_factory=list)
    readings: list[Reading] = field(default_factory=list)
    sampled: bool = True


class SensedPlant:
    """A plant with its insoles (and encoders, when ``encoders``) from ``profile``: :meth:`start`, then
    :meth:`advance` to each next sensor stop; commands go to :attr:`plant` between stops.

    With an event-triggered insole (``ideal``) the plant never advances more than one insole period, and
    stops at every touchdown (or fall), where both insoles (and event-triggered encoders) report at once
    and the impact waits for the commands given before the next :meth:`advance`. Random draws come from
    ``rng`` in sampling order, so a walk is reproducible from its seed. ``shear``: foot readings carry the
    true horizontal ground force (:meth:`Plant.ground`; else 0, and the cheaper ``Plant.foot_loads``,
    equal in the vertical force)."""

    def __init__(self, plant: Plant, profile: SensorProfile, rng: np.random.Generator,
                 injections: tuple[Injection, ...] = (), encoders: bool = False, shear: bool = False) -> None:
        self.plant, self.profile, self.shear = plant, profile, shear
        self.insoles = {leg: InsoleSim(leg, profile.insole, rng, injections) for leg in Leg}
        self.encoders = EncoderSim(profile.encoder, rng) if encoders else None
        self._queue: list[tuple[float, int, Reading]] = []  # readings on their way, by arrival
        self._seq = 0

    @property
    def next_time(self) -> float:
        """The next sensor instant: a sample due or a reading arriving (s)."""
        times = [i.next_time for i in self.insoles.values()]
        if self.encoders is not None:
            times.append(self.encoders.next_time)
        if self._queue:
            times.append(self._queue[0][0])
        return min(times)

    def start(self) -> Stop:
        """The stop at the plant's current time (the first samples)."""
        return self._stop([], False)

    def advance(self, until: float = math.inf) -> Stop:
        """Advance the plant to the next sensor instant (at most to ``until``, s), sample what is due
        there and return the readings that arrive."""
        plant, insole = self.plant, self.profile.insole
        target = min(self.next_time, until)
        if insole.event_triggered:
            target = min(target, plant.time + 1.0 / insole.rate)
        events = plant.advance(max(target - plant.time, 0.0))
        if insole.event_triggered and (plant.touchdown_pending or plant.time < target - 1e-12):
            return self._stop(events, True)  # the contact switch reports the landing (or a fall) at once
        if plant.time < target - 1e-12:  # a touchdown (the impact comes with the next advance) or a fall
            return Stop(plant.time, events, [], False)
        return self._stop(events, False)

    def _push(self, r: Reading | None) -> None:
        if r is not None:
            heapq.heappush(self._queue, (r.arrival, self._seq, r))
            self._seq += 1

    def _stop(self, events: list[PlantEvent], touchdown: bool) -> Stop:
        plant = self.plant
        now = plant.time
        due = [leg for leg in Leg if touchdown or self.insoles[leg].next_time <= now + 1e-12]
        if due:
            ground = plant.ground() if self.shear else {k: (0.0, v) for k, v in plant.foot_loads().items()}
            for leg in due:
                if touchdown:
                    self.insoles[leg].resync(now)
                self._push(self.insoles[leg].measure_ground(now, ground[leg]))
        enc = self.encoders
        event = touchdown and self.profile.encoder.event_triggered
        if enc is not None and (enc.next_time <= now + 1e-12 or event):
            self._push(enc.measure(now, plant.sample().theta, event and enc.next_time > now + 1e-12))
        readings = []
        while self._queue and self._queue[0][0] <= now + 1e-12:
            readings.append(heapq.heappop(self._queue)[2])
        return Stop(now, events, readings)
