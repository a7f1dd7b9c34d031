"""The plant node's loop without ROS: ticks of simulated time, lockstep with a brake logic, pacing.

:class:`LockstepPlant` walks :class:`~exo_core.sim.plant.Plant` through its sensors exactly as
:func:`exo_core.sim.closed_loop.simulate` does (:class:`~exo_core.sim.sensors.SensedPlant`: one tick from
one sensor stop to the next, the readings that arrive there go out), but the brake logic is another
process, so its answers arrive after some latency. With the exoskeleton and ``lockstep`` the loop
therefore waits after every tick until the brake logic has *acknowledged* every reading the tick sent:
one acknowledgement per reading handled, naming its source and stamp, with the brake commands in force
after it (``exo/brake_ack``, ``msgs_doc/brake_logic.md``). The next tick runs with the commands of the last
acknowledgement, so the brake logic's reaction and not the transport decides when a brake acts, and the
readings of a stop are all decided on before the next stop's exist. No wait ends at a timeout while the
brake logic lives; one that lasts ``ack_timeout`` (after a first acknowledgement) means the brake logic
is gone: the loop walks on without lockstep (``released``), with the brakes as last commanded, and later
commands act when they arrive (:meth:`LockstepPlant.command`), as they always do without ``lockstep`` or
for a brake logic that does not acknowledge.

With acknowledgements the loop reproduces ``simulate`` exactly (``tests/core/sim/test_lockstep.py`` runs
it against the brake policies acknowledging as the node does). :class:`Pacer` keeps simulated time at
``real_time_factor`` times wall time. Wall times are arguments (seconds of a monotonic clock): no clock is
read here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from exo_core.common.config import param
from exo_core.common.types import Leg
from exo_core.devices.profiles import SensorProfile
from exo_core.sim.plant import Plant, PlantEvent, StepRecord
from exo_core.sim.sensors import Reading, SensedPlant, Stop, source

#: Simulated-time period of the stick-figure markers (~30 Hz).
MARKER_PERIOD = 1.0 / 30.0


def sim_ns(t: float) -> int:
    """Simulated seconds as the whole nanoseconds every published stamp carries."""
    return round(t * 1e9)


@dataclass(frozen=True)
class PlantRunConfig:
    """How the plant node runs the plant: its sensors, pacing, lockstep, length of the walk."""

    sensors: SensorProfile = param(SensorProfile(), "the simulated insoles and encoders: rate, latency, "
                                   "noise (a profile: exo_core/data/devices/sensors; noise drawn from seed)")
    encoders: bool = param(False, "publish the knee and hip encoders (topic encoders), for a brake policy "
                           "that reads them (predictive)")
    real_time_factor: float = param(1.0, "simulated seconds per wall second (0 or less, or 'max' on the "
                                    "command line: as fast as possible)", "", None, 1000.0)
    steps: int = param(0, "stop integrating after this many completed steps (0: walk until stopped)", "",
                       0, 100000)
    lockstep: bool = param(True, "with the exoskeleton: after every tick wait until the brake logic "
                           "acknowledges each reading it sent (brake_ack: the reading's source and "
                           "stamp, with the commands after it), so the walk is the closed loop's whatever "
                           "the transport's latency; false: brake commands act when they arrive (a "
                           "brake logic that does not acknowledge)")
    ack_timeout: float = param(5.0, "with lockstep: the longest wall time one acknowledgement is waited for "
                               "once the brake logic has acknowledged a first reading; a brake logic silent "
                               "that long is taken as gone (stopped, crashed) and the plant walks on without "
                               "lockstep, as a body would: its brakes as last commanded", "s", 0.1, 600.0)
    nice: int = param(0, "niceness added to the plant's process at start (0: none); in lockstep the plant "
                      "is on the critical path of every tick, and a niced plant is the first to lose the CPU "
                      "to the nodes around it (bench/README.md)", "", 0, 19)
    paused: bool = param(False, "hold the simulation (simulated time stands still); false starts or resumes "
                         "it")


@dataclass
class Tick:
    """What one tick produced: the sensor stop reached (its readings go out), plant events, steps completed
    (double support included), whether the markers are due, and whether the walk ended now (its steps, or a
    fall)."""

    stop: Stop
    completed: list[StepRecord]
    markers: bool
    ended: bool
    started: StepRecord | None = None  # the start from standing, in the tick of its push-off (Plant.start)

    @property
    def events(self) -> list[PlantEvent]:
        """The plant's events on the way to this tick's stop."""
        return self.stop.events

    @property
    def readings(self) -> list[Reading]:
        """The readings that arrive at this tick, in publication order."""
        return self.stop.readings

    @property
    def records(self) -> list[StepRecord]:
        """The records whose double support goes out with this tick: the start (if now), then the steps."""
        return ([self.started] if self.started is not None else []) + self.completed


@dataclass
class AckStats:
    """How the lockstep went: ticks waited for (their acknowledgements had not all come when the tick was
    due), wall time spent waiting, the slowest wait (s), and when the brake logic was taken as gone (wall
    time; None: never)."""

    waits: int = 0
    waited: float = 0.0
    slowest: float = 0.0
    released: float | None = None


class LockstepPlant:
    """The plant stepped from sensor stop to sensor stop, in lockstep with an acknowledging brake logic
    (see the module docstring). The sensors' noise comes from the plant's ``seed``."""

    def __init__(self, plant: Plant, config: PlantRunConfig) -> None:
        self.plant = plant
        self.config = config
        self.sensed = SensedPlant(plant, config.sensors, np.random.default_rng(plant.config.seed),
                                  encoders=config.encoders, shear=True)
        self.commands: dict[Leg, bool | None] = {Leg.LEFT: None, Leg.RIGHT: None}  # as last applied
        self.received: dict[Leg, bool] = {}  # as last received on the brake topics (:meth:`command`)
        self.acked: int | None = None  # ns: the newest stamp acknowledged (None: no acknowledgement yet)
        self.pending: dict[str, int] = {}  # source -> stamp (ns) of the readings sent and not acknowledged
        self.stats = AckStats()
        self._since: float | None = None  # wall time the current wait began
        self._heard = -float("inf")  # wall time of the latest acknowledgement
        self._reported = 0  # steps handed out as completed
        self._start_reported = False  # Plant.start handed out (Tick.started)
        self._next_marker = 0.0
        self._ended = False
        self._started = False  # the first tick (the sensors' first stop, at the start) is done

    @property
    def finished(self) -> bool:
        """True once ``steps`` steps are complete (0: never)."""
        p = self.plant
        n = self.config.steps
        return bool(n) and len(p.steps) >= n and not (p.awaiting_release or p.touchdown_pending)

    @property
    def running(self) -> bool:
        """False after a fall or the last step."""
        return self.plant.fallen is None and not self.finished

    @property
    def lockstep(self) -> bool:
        """True while ticks wait for acknowledgements (exoskeleton, ``lockstep``, brake logic not gone)."""
        return self.plant.exo and self.config.lockstep and self.stats.released is None

    def _apply(self, leg: Leg, locked: bool) -> None:
        if self.commands[leg] is not locked:
            self.commands[leg] = locked
            self.plant.command_brake(leg, locked)

    def command(self, leg: Leg, locked: bool) -> None:
        """A brake command as it arrives on its own topic: applied at once, unless the ticks are in lockstep
        (the acknowledgements then carry the commands, in step with the readings they answer; the last
        command received is applied when the lockstep is released)."""
        self.received[leg] = locked
        if not self.lockstep:
            self._apply(leg, locked)

    def acknowledge(self, origin: str, stamp: int, commands: Mapping[Leg, bool], wall: float) -> None:
        """An acknowledgement received at wall time ``wall``: the brake logic has handled the reading of
        ``origin`` (:func:`~exo_core.sim.sensors.source`) stamped ``stamp`` (ns), and ``commands`` (True:
        locked) are in force after it. Acknowledgements come in the order the brake logic handled the
        readings; ignored once the brake logic was taken as gone, or without lockstep (the commands then
        come on their own topics)."""
        if not self.lockstep:
            return
        self.acked = stamp if self.acked is None else max(self.acked, stamp)
        self._heard = wall
        for leg, locked in commands.items():
            self._apply(leg, locked)
        if origin in self.pending and stamp >= self.pending[origin]:
            del self.pending[origin]
        if self._since is not None and not self.pending:
            spent = wall - self._since
            self.stats.waited += spent
            self.stats.slowest = max(self.stats.slowest, spent)
            self._since = None

    def blocked(self, wall: float) -> bool:
        """True while the next tick must wait for acknowledgements of the readings sent.

        The first call of a wait starts it (count and wall time); ``ack_timeout`` without an
        acknowledgement in a wait (after a first acknowledgement ever) releases the lockstep for good
        (``stats.released``) and returns False."""
        if not self.lockstep or not self.running or not self.pending:
            return False
        if self._since is None:
            self._since = wall
            self.stats.waits += 1
        elif self.acked is not None and wall - max(self._since, self._heard) >= self.config.ack_timeout:
            self.stats.waited += wall - self._since
            self.stats.released, self._since = wall, None
            self.pending = {}
            for leg, locked in self.received.items():
                self._apply(leg, locked)
            return False
        return True

    def tick(self) -> Tick:
        """The next sensor stop: the first samples at the start, then one :meth:`SensedPlant.advance` (a
        stop with nothing new once the walk ended)."""
        p = self.plant
        if not self._started:
            self._started, stop = True, self.sensed.start()
        elif self.running:
            stop = self.sensed.advance()
        else:
            stop = Stop(p.time, sampled=False)
        if self.lockstep:
            for r in stop.readings:
                self.pending[source(r.sample)] = sim_ns(r.sample.stamp)
        done = len(p.steps) - (1 if p.steps and p.awaiting_release else 0)
        completed = list(p.steps[self._reported:done])
        self._reported = max(self._reported, done)
        markers = p.time >= self._next_marker - 1e-12
        if markers:
            self._next_marker = p.time + MARKER_PERIOD
        ended = not self.running and not self._ended
        self._ended = self._ended or ended
        started = p.start if p.start is not None and not self._start_reported else None
        self._start_reported = self._start_reported or started is not None
        return Tick(stop, completed, markers, ended, started)


class Pacer:
    """Whether the next tick is due: simulated time follows ``factor`` x wall time (factor <= 0: always).

    Lagging by more than ``slack`` simulated seconds (after a wait, a re-plan, a slow spell) restarts the
    schedule from where the walk is instead of catching up in a burst.
    """

    def __init__(self, factor: float, slack: float = 0.05) -> None:
        self.factor = factor
        self.slack = slack
        self.wall0 = self.sim0 = 0.0

    def restart(self, wall: float, sim: float) -> None:
        """Schedule from (wall, sim) on."""
        self.wall0, self.sim0 = wall, sim

    def due(self, wall: float, sim: float) -> bool:
        """True when the tick from ``sim`` should run at ``wall``."""
        if self.factor <= 0.0:
            return True
        target = self.sim0 + self.factor * (wall - self.wall0)
        if target - sim > self.slack:
            self.restart(wall, sim)
            return True
        return sim < target
