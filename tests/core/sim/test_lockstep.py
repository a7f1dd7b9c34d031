"""exo_core.sim.lockstep (the plant node's loop without ROS) against exo_core.sim.closed_loop.simulate.

The brake logic is emulated as the node runs it: one policy step per reading (in the order the plant
publishes them), each acknowledged with its source, stamp and the commands in force; commands also go out
on their own topics when they change, arriving a tick later.
"""

from __future__ import annotations

import functools

import pytest

from exo_core.brake import machine as bk
from exo_core.brake.policies import Policy, PolicyKind
from exo_core.common.types import Leg
from exo_core.devices.profiles import BrakeProfile, SensorProfile, load_brakes, load_sensors
from exo_core.gait.planning import GaitPlanner, GaitRequest
from exo_core.gait.solver import GaitResult, GaitSolver
from exo_core.model.biped import Case
from exo_core.sim.closed_loop import LoopConfig, simulate
from exo_core.sim.lockstep import LockstepPlant, Pacer, PlantRunConfig, sim_ns
from exo_core.sim.plant import Plant, PlantConfig
from exo_core.sim.sensors import source

BRAKES = bk.BrakeConfig(debounce=0.002)


@functools.cache
def planned(case: Case) -> tuple[GaitSolver, GaitResult]:
    """The paper's walker at L = 0.5 m, T = 0.45 s (one solution per case for the whole module)."""
    return GaitPlanner().solve(GaitRequest(exo=case is Case.EXO))


class NodeLikeBrakes:
    """The brake node's behaviour: a step at activation, then one step per reading as it arrives, each
    acknowledged; the commands that changed also on their own topics."""

    def __init__(self, policy: Policy, plan: GaitResult) -> None:
        self.policy = policy
        self.plan: bk.StepPlan | None = bk.StepPlan(plan.spec.step_length, plan.spec.step_duration)
        self.state = policy.initial(0.0)
        self.sent: bk.Commands | None = None
        self.changed: list[tuple[Leg, bool]] = []
        self.step(bk.Inputs(0.0))

    def step(self, inputs: bk.Inputs) -> dict[Leg, bool]:
        inputs = bk.Inputs(inputs.now, inputs.samples, inputs.joints, self.plan)
        self.plan = None
        self.state, cmd, _ = self.policy.step(self.state, inputs)
        for b in Leg:
            if self.sent is None or cmd.brake(b) is not self.sent.brake(b):
                self.changed.append((b, cmd.brake(b) is bk.Brake.LOCKED))
        self.sent = cmd
        return {b: cmd.brake(b) is bk.Brake.LOCKED for b in Leg}

    def answer(self, sim: LockstepPlant, readings: list, wall: float) -> None:
        now = sim.plant.time
        for r in readings:
            smp = r.sample
            feet, joints = ((smp,), ()) if isinstance(smp, bk.FootSample) else ((), (smp,))
            commands = self.step(bk.Inputs(now, feet, joints))
            sim.acknowledge(source(smp), sim_ns(smp.stamp), commands, wall)


def walk(case: Case, steps: int, lockstep: bool = True, policy: Policy | None = None,
         sensors: SensorProfile | None = None, brakes: BrakeProfile | None = None) -> LockstepPlant:
    """Every acknowledgement arrives 1 ms of wall time after its tick; the topic commands a tick later."""
    solver, plan = planned(case)
    pol = policy or Policy.contact(BRAKES)
    run = PlantRunConfig(steps=steps, lockstep=lockstep, sensors=sensors or SensorProfile(),
                         encoders=pol.uses_joints)
    sim = LockstepPlant(Plant(solver, plan, PlantConfig(brakes=brakes or BrakeProfile())), run)
    node = NodeLikeBrakes(pol, plan)
    wall, late = 0.0, []
    while sim.running:
        tick = sim.tick()
        if tick.readings and sim.running:
            assert sim.blocked(wall) is sim.lockstep  # the acknowledgements have not come yet
        wall += 0.001
        for leg, locked in late:
            sim.command(leg, locked)
        late, node.changed = node.changed, []
        node.answer(sim, tick.readings, wall)
        assert not sim.blocked(wall)
    return sim


def steps_of(steps: list) -> list[str]:
    """Each step's times and energies, exactly (as repr: a double support that failed is NaN)."""
    return [repr((s.t_start, s.t_end, s.W_ss, s.W_ds)) for s in steps]


@pytest.mark.parametrize("case", [Case.EXO, Case.ALONE], ids=lambda c: c.value)
def test_lockstep_reproduces_the_closed_loop_exactly(case: Case) -> None:
    solver, plan = planned(case)
    ref = simulate(solver, plan, PlantConfig(), BRAKES, LoopConfig(steps=3))
    sim = walk(case, 3)
    assert ref.success and sim.plant.fallen is None and sim.finished
    assert steps_of(sim.plant.steps) == steps_of(ref.steps)
    if case is Case.EXO:  # every tick sent both feet and was waited for, 1 ms each
        assert sim.stats.waits > 1000 and sim.stats.waited == pytest.approx(0.001 * sim.stats.waits)
        assert sim.stats.slowest == pytest.approx(0.001) and sim.stats.released is None
    else:
        assert sim.stats.waits == 0 and not sim.lockstep


@pytest.mark.parametrize(("kind", "sensors", "brakes"), [
    (PolicyKind.PREDICTIVE, "ideal", "ideal"),  # walks the plan
    (PolicyKind.PREDICTIVE, "insole-200", "em-brake"),  # 200 Hz, latency, noise, dropouts: falls
    (PolicyKind.CONTACT, "insole-200", "ideal"),  # falls
], ids=lambda v: getattr(v, "value", v))
def test_lockstep_reproduces_the_closed_loop_with_device_profiles(kind: PolicyKind, sensors: str,
                                                                  brakes: str) -> None:
    """Sensor stops, latencies, noise from the seed, encoders and the predictive policy: the same walk."""
    solver, plan = planned(Case.EXO)
    sens, br = load_sensors(sensors), load_brakes(brakes)
    pol = Policy.for_devices(kind, sens, br, solver.biped.l_thigh, solver.biped.l_shin)
    ref = simulate(solver, plan, PlantConfig(brakes=br), config=LoopConfig(steps=3), sensors=sens, policy=pol)
    sim = walk(Case.EXO, 3, policy=pol, sensors=sens, brakes=br)
    assert steps_of(sim.plant.steps) == steps_of(ref.steps) and sim.plant.time == ref.time
    assert sim.plant.fallen == ref.fallen and sim.stats.released is None
    assert (ref.fallen is None) is (kind is PolicyKind.PREDICTIVE and sensors == "ideal")


def test_without_lockstep_commands_a_tick_late_change_the_walk() -> None:
    """The reason for the lockstep: the same brake logic, its commands acting when they arrive (one
    tick later), walks another walk."""
    solver, plan = planned(Case.EXO)
    ref = simulate(solver, plan, PlantConfig(), BRAKES, LoopConfig(steps=2))
    sim = walk(Case.EXO, 2, lockstep=False)
    assert sim.stats.waits == 0
    walked = [(s.t_end, s.W) for s in sim.plant.steps]
    assert walked != [(s.t_end, s.W) for s in ref.steps[:len(walked)]]


BOTH = {Leg.LEFT: True, Leg.RIGHT: True}


def test_a_silent_brake_logic_is_waited_for_then_taken_as_gone() -> None:
    solver, plan = planned(Case.EXO)
    sim = LockstepPlant(Plant(solver, plan, PlantConfig()), PlantRunConfig(ack_timeout=2.0))
    assert [source(r.sample) for r in sim.tick().readings] == ["left_foot", "right_foot"]
    assert sim.blocked(0.0) and sim.blocked(100.0)  # never acknowledged: not started, waited for (no timeout)
    sim.command(Leg.LEFT, True)
    sim.command(Leg.RIGHT, True)
    assert sim.commands == {Leg.LEFT: None, Leg.RIGHT: None}  # in lockstep the topics' commands wait
    sim.acknowledge("left_foot", 0, {Leg.LEFT: True, Leg.RIGHT: False}, 100.2)
    assert sim.blocked(100.3)  # the right foot's reading is not acknowledged yet
    sim.acknowledge("right_foot", 0, {Leg.LEFT: True, Leg.RIGHT: False}, 100.5)
    assert sim.commands == {Leg.LEFT: True, Leg.RIGHT: False} and sim.stats.waited == pytest.approx(100.5)
    assert not sim.blocked(100.5)
    sim.tick()
    assert sim.blocked(101.0) and sim.blocked(102.999) and sim.stats.released is None
    assert not sim.blocked(103.0) and sim.stats.released == 103.0 and not sim.lockstep
    assert sim.commands == BOTH  # the brakes as last commanded on the topics
    assert sim.stats.waits == 2 and sim.stats.waited == pytest.approx(102.5)
    sim.acknowledge("left_foot", sim_ns(sim.plant.time), {Leg.LEFT: False, Leg.RIGHT: False}, 104.0)
    assert sim.commands == BOTH and sim.acked == 0  # too late: ignored
    sim.command(Leg.LEFT, False)  # without lockstep the topics' commands act at once
    assert sim.commands[Leg.LEFT] is False


def test_an_old_acknowledgement_does_not_cover_a_newer_reading() -> None:
    solver, plan = planned(Case.EXO)
    sim = LockstepPlant(Plant(solver, plan, PlantConfig()), PlantRunConfig())
    sim.tick()
    for foot in ("left_foot", "right_foot"):
        sim.acknowledge(foot, 0, BOTH, 0.0)
    sim.tick()
    assert sim.blocked(0.0) and sim.pending == {"left_foot": sim_ns(0.001), "right_foot": sim_ns(0.001)}
    sim.acknowledge("left_foot", sim_ns(0.001), {Leg.LEFT: True, Leg.RIGHT: False}, 0.1)
    sim.acknowledge("right_foot", 0, BOTH, 0.2)  # older: covers nothing (its commands are the newest)
    assert sim.commands == BOTH and sim.blocked(0.2)
    sim.acknowledge("right_foot", sim_ns(0.001), {Leg.LEFT: True, Leg.RIGHT: False}, 0.3)
    assert not sim.blocked(0.3) and sim.stats.waits == 1 and sim.stats.slowest == pytest.approx(0.3)
    assert sim.commands == {Leg.LEFT: True, Leg.RIGHT: False}


def test_completed_steps_are_handed_out_once_with_their_double_support() -> None:
    solver, plan = planned(Case.EXO)
    sim = LockstepPlant(Plant(solver, plan, PlantConfig()), PlantRunConfig(steps=2))
    node = NodeLikeBrakes(Policy.contact(BRAKES), plan)
    seen = []
    while sim.running:
        tick = sim.tick()
        node.answer(sim, tick.readings, 0.0)
        seen += tick.completed
    assert [s.index for s in seen] == [0, 1]
    assert all(s.applied is not None and s.applied.t_push_off >= s.applied.t_touchdown for s in seen)
    last = sim.tick()
    assert last.events == [] and last.completed == [] and not last.ended and not sim.blocked(0.0)


def test_pacer() -> None:
    p = Pacer(2.0, slack=0.05)
    p.restart(10.0, 1.0)
    assert p.due(10.0, 0.999) and not p.due(10.0, 1.0)
    assert p.due(10.01, 1.019) and not p.due(10.01, 1.02)
    assert p.due(11.0, 1.02) and p.sim0 == 1.02 and p.wall0 == 11.0  # far behind: restarted
    assert Pacer(0.0).due(0.0, 1e9) and Pacer(-1.0).due(0.0, 1e9)
