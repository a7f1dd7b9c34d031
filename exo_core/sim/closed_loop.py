"""The whole suite's loop without ROS: plant -> sensors -> brake logic -> brake commands -> plant.

What ``exo launch`` runs as separate processes over DDS, run here in one process in simulated time,
deterministically (a seed for the sensor noise and the brakes' jitter): the simulated insoles and
encoders (:mod:`exo_core.sim.sensors`) sample the plant's true foot loads and joint angles on their own
clocks, each reading reaches the brake policy (:mod:`exo_core.brake.policies`) its latency later, and the
plant obeys the commands with its brakes' delays. With an event-triggered insole (the ``ideal`` sensors)
the plant shows the landing foot loaded at a touchdown and lets the brake logic answer before it applies
the impact, as the plant node does; otherwise the impact happens when the foot lands.

An independent monitor checks the safety invariant on the plant's *true* state at every instant the
loop stops (every reading, every millisecond): at least one knee is locked on a foot that bears load,
or both knees are locked (:attr:`LoopResult.violations`).

Use it to see what the brake logic does to the gait (``exo simulate``, ``exo campaign``), and as the
reference the node graph is checked against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from exo_core.brake import machine as bk
from exo_core.brake.policies import Policy
from exo_core.common.config import check, param
from exo_core.common.types import Leg
from exo_core.devices.profiles import InsoleProfile, SensorProfile
from exo_core.gait.solver import GaitResult, GaitSolver
from exo_core.sim.plant import Plant, PlantConfig, PlantEvent, StepRecord
from exo_core.sim.sensors import Injection, SensedPlant, Stop

TICK = 1e-3  # s: readings of one violation closer than 2 TICK apart are one interval
BEARING = 1.0  # N: a foot whose true vertical load exceeds this bears load (the invariant's monitor)


@dataclass(frozen=True)
class LoopConfig:
    """Parameters of the simulated loop."""

    contact_rate: float = param(1000.0, "rate of the foot-load samples when no sensor profile is given (the "
                                "ideal insole)", "Hz", 10.0, 20000.0)
    duration: float = param(10.0, "longest simulated time", "s", 0.0, 3600.0, lo_open=True)
    steps: int = param(10, "stop after this many completed steps", "", 1, 100000)
    seed: int = param(0, "seed of the sensors' noise, chatter and dropouts", "", 0, 2**31 - 1)


@dataclass(frozen=True)
class Violation:
    """An interval in which the safety invariant did not hold on the plant's true state."""

    start: float  # s
    end: float  # s (the last instant seen in violation)
    what: str


@dataclass
class LoopResult:
    """What happened: the completed steps, the plant's and the brake logic's events, the fall if any,
    and the safety monitor's violations."""

    steps: list[StepRecord]
    plant_events: list[PlantEvent]
    brake_events: list[bk.Event]
    fallen: str | None
    time: float
    brake_counts: bk.FaultCounts = field(default_factory=bk.FaultCounts)
    start: StepRecord | None = None  # the start from standing (Plant.start: no energy, a DS "from rest")
    violations: list[Violation] = field(default_factory=list)

    @property
    def success(self) -> bool:
        """True when the walk did not fall."""
        return self.fallen is None

    def mean(self, name: str) -> float:
        """Mean of a StepRecord field (W_ss, W_ds, W) over the completed steps, J (NaN if none)."""
        values = [getattr(s, name) for s in self.steps]
        return sum(values) / len(values) if values else math.nan


def simulate(solver: GaitSolver, plan: GaitResult, plant_config: PlantConfig | None = None,
             brake_config: bk.BrakeConfig | None = None, config: LoopConfig | None = None,
             compiled: bool = True, sensors: SensorProfile | None = None,
             policy: Policy | None = None, injections: tuple[Injection, ...] = ()) -> LoopResult:
    """Walk ``plan`` in the plant under the brake policy until ``steps`` steps, a fall or ``duration``.

    ``policy`` defaults to the contact logic with ``brake_config``; ``sensors`` to the ideal insole at
    ``contact_rate``; ``injections`` disturb the insole readings (scuffs, chatter bursts); ``compiled``
    False: the plant's NumPy flow (see :class:`~exo_core.sim.plant.Plant`).
    """
    cfg = config or LoopConfig()
    check(cfg)
    pol = policy or Policy.contact(brake_config)
    pol.check()
    sens = sensors or SensorProfile(insole=InsoleProfile(rate=cfg.contact_rate))
    check(sens)
    plant = Plant(solver, plan, plant_config, compiled=compiled)
    sensed = SensedPlant(plant, sens, np.random.default_rng(cfg.seed), injections, pol.uses_joints)
    step_plan = bk.StepPlan(plan.spec.step_length, plan.spec.step_duration) if pol.uses_joints else None
    plant_events: list[PlantEvent] = []
    brake_events: list[bk.Event] = []
    violations: list[Violation] = []
    sent: dict[Leg, bool] = {}  # the commands last given to the plant (a repeated one changes nothing)
    last = plant.time  # the clock time of the policy's latest step
    state = pol.initial(0.0)

    def run(now: float, feet: tuple[bk.FootSample, ...] = (),
            joints: tuple[bk.JointSample, ...] = ()) -> None:
        nonlocal state, step_plan, last
        state, cmd, events = pol.step(state, bk.Inputs(now, feet, joints, step_plan))
        step_plan, last = None, now  # the plan is given once; the policy remembers it
        brake_events.extend(events)
        for leg in Leg:
            locked = cmd.brake(leg) is bk.Brake.LOCKED
            if sent.get(leg) is not locked:
                plant.command_brake(leg, locked)
                sent[leg] = locked

    def deliver(stop: Stop) -> None:  # one policy step per reading, as the brake node takes its messages
        for r in stop.readings:
            smp = r.sample
            if isinstance(smp, bk.FootSample):
                run(stop.time, feet=(smp,))
            else:
                run(stop.time, joints=(smp,))
        if not stop.readings and stop.time - last >= pol.watchdog_period - 1e-12:
            run(stop.time)  # the node's staleness timer: a step when no reading came for half the timeout

    def monitor(now: float) -> None:
        if not plant.exo:
            return
        loads = plant.foot_loads()
        held = [leg for leg in Leg if plant.held(leg)]
        if len(held) == 2 or any(loads[leg] > BEARING for leg in held):
            return
        state = [f"{leg.value} knee {'locked' if leg in held else 'free'}"
                 f" ({'loaded' if loads[leg] > BEARING else 'unloaded'})" for leg in Leg]
        what = "no locked knee bears load: " + ", ".join(state)
        prev = violations[-1] if violations else None
        if prev is not None and prev.what == what and now - prev.end <= 2 * TICK:  # the same interval goes on
            violations[-1] = Violation(prev.start, now, what)
        else:
            violations.append(Violation(now, now, what))

    def done() -> bool:  # N steps, the last one's double support complete
        return len(plant.steps) >= cfg.steps and not (plant.awaiting_release or plant.touchdown_pending)

    run(plant.time)  # the step of the node's activation (both knees locked)
    stop = sensed.start()
    while True:
        if stop.sampled:
            deliver(stop)
        monitor(stop.time)
        if plant.fallen is not None or plant.time >= cfg.duration - 1e-12 or done():
            break
        stop = sensed.advance(cfg.duration)
        plant_events.extend(stop.events)
    return LoopResult(list(plant.steps), plant_events, brake_events, plant.fallen, plant.time, state.counts,
                      plant.start, violations)
