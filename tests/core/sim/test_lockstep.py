"""exo_core.sim.lockstep (the plant node's loop without ROS) against exo_core.sim.closed_loop.simulate.

The brake logic is emulated as the node runs it: one core step per foot-load message (left, then right),
then the acknowledgement of the tick with the commands in force; commands also go out on their own
topics when they change, arriving a tick later.
"""

from __future__ import annotations

import functools

import pytest

from exo_core.brake import machine as bk
from exo_core.common.types import Leg
from exo_core.gait.planning import GaitPlanner, GaitRequest
from exo_core.gait.solver import GaitResult, GaitSolver
from exo_core.model.biped import Case
from exo_core.sim.closed_loop import LoopConfig, simulate
from exo_core.sim.lockstep import LockstepPlant, Pacer, PlantRunConfig, sim_ns
from exo_core.sim.plant import Plant, PlantConfig

BRAKES = bk.BrakeConfig(debounce=0.002)


@functools.cache
def planned(case: Case) -> tuple[GaitSolver, GaitResult]:
    """The paper's walker at L = 0.5 m, T = 0.45 s (one solution per case for the whole module)."""
    return GaitPlanner().solve(GaitRequest(exo=case is Case.EXO))


class NodeLikeBrakes:
    """The brake node's behaviour: one step per message (left, then right), the acknowledgement after
    both, and the commands that changed on their own topics."""

    def __init__(self) -> None:
        self.state = bk.initial_state(0.0)
        self.sent: bk.Commands | None = None

    def feed(self, sim: LockstepPlant) -> tuple[int, dict[Leg, bool], list[tuple[Leg, bool]]]:
        smp = sim.plant.sample()
        t = sim.plant.time
        changed = []
        for leg in Leg:
            sample = bk.FootSample(leg, t, load=smp.ground[leg][1])
            self.state, cmd, _ = bk.step(self.state, bk.Inputs(t, (sample,)), BRAKES)
            for b in Leg:
                if self.sent is None or cmd.brake(b) is not self.sent.brake(b):
                    changed.append((b, cmd.brake(b) is bk.Brake.LOCKED))
            self.sent = cmd
        assert self.sent is not None
        return sim_ns(t), {b: self.sent.brake(b) is bk.Brake.LOCKED for b in Leg}, changed


def walk(case: Case, steps: int, lockstep: bool = True) -> LockstepPlant:
    """Every acknowledgement arrives 1 ms of wall time after its tick; the topic commands a tick later."""
    solver, plan = planned(case)
    sim = LockstepPlant(Plant(solver, plan, PlantConfig()), PlantRunConfig(steps=steps, lockstep=lockstep))
    brakes = NodeLikeBrakes()
    wall, late = 0.0, []
    while sim.running:
        stamp, commands, changed = brakes.feed(sim)
        assert sim.blocked(wall) is sim.lockstep  # the acknowledgement has not come yet
        wall += 0.001
        for leg, locked in late:
            sim.command(leg, locked)
        late = changed
        sim.acknowledge(stamp, commands, wall)
        assert not sim.blocked(wall)
        sim.tick()
    return sim


@pytest.mark.parametrize("case", [Case.EXO, Case.ALONE], ids=lambda c: c.value)
def test_lockstep_reproduces_the_closed_loop_exactly(case: Case) -> None:
    solver, plan = planned(case)
    ref = simulate(solver, plan, PlantConfig(), BRAKES, LoopConfig(steps=3))
    sim = walk(case, 3)
    assert ref.success and sim.plant.fallen is None and sim.finished
    assert [(s.t_start, s.t_end, s.W_ss, s.W_ds) for s in sim.plant.steps] == \
        [(s.t_start, s.t_end, s.W_ss, s.W_ds) for s in ref.steps]
    ticks = round(sim.plant.time / sim.dt)
    if case is Case.EXO:  # every tick waited for (+ touchdowns, whose ticks end early), 1 ms each
        assert ticks <= sim.stats.waits <= ticks + 4
        assert sim.stats.waited == pytest.approx(0.001 * sim.stats.waits)
        assert sim.stats.slowest == pytest.approx(0.001) and sim.stats.released is None
    else:
        assert sim.stats.waits == 0 and not sim.lockstep


def test_without_lockstep_commands_a_tick_late_change_the_walk() -> None:
    """The reason for the lockstep: the same brake logic, its commands acting when they arrive (one
    tick later), walks another walk."""
    solver, plan = planned(Case.EXO)
    ref = simulate(solver, plan, PlantConfig(), BRAKES, LoopConfig(steps=2))
    sim = walk(Case.EXO, 2, lockstep=False)
    assert sim.stats.waits == 0
    walked = [(s.t_end, s.W) for s in sim.plant.steps]
    assert walked != [(s.t_end, s.W) for s in ref.steps[:len(walked)]]


def test_a_silent_brake_logic_is_waited_for_then_taken_as_gone() -> None:
    solver, plan = planned(Case.EXO)
    sim = LockstepPlant(Plant(solver, plan, PlantConfig()), PlantRunConfig(ack_timeout=2.0))
    assert sim.blocked(0.0) and sim.blocked(100.0)  # never acknowledged: not started, waited for (no timeout)
    sim.command(Leg.LEFT, True)
    sim.command(Leg.RIGHT, True)
    assert sim.commands == {Leg.LEFT: None, Leg.RIGHT: None}  # in lockstep the topics' commands wait
    sim.acknowledge(0, {Leg.LEFT: True, Leg.RIGHT: False}, 100.5)
    assert sim.commands == {Leg.LEFT: True, Leg.RIGHT: False} and sim.stats.waited == pytest.approx(100.5)
    sim.tick()
    assert sim.blocked(101.0) and sim.blocked(102.999) and sim.stats.released is None
    assert not sim.blocked(103.0) and sim.stats.released == 103.0 and not sim.lockstep
    assert sim.commands == {Leg.LEFT: True, Leg.RIGHT: True}  # the brakes as last commanded on the topics
    assert sim.stats.waits == 2 and sim.stats.waited == pytest.approx(102.5)
    sim.acknowledge(sim_ns(sim.plant.time), {Leg.LEFT: False, Leg.RIGHT: False}, 104.0)  # too late: ignored
    assert sim.commands == {Leg.LEFT: True, Leg.RIGHT: True} and sim.acked == 0
    sim.command(Leg.LEFT, False)  # without lockstep the topics' commands act at once
    assert sim.commands[Leg.LEFT] is False


def test_an_old_acknowledgement_does_not_cover_a_newer_tick() -> None:
    solver, plan = planned(Case.EXO)
    sim = LockstepPlant(Plant(solver, plan, PlantConfig()), PlantRunConfig())
    sim.acknowledge(0, {Leg.LEFT: True, Leg.RIGHT: True}, 0.0)
    sim.tick()
    sim.tick()
    sim.acknowledge(sim_ns(0.001), {Leg.LEFT: True, Leg.RIGHT: False}, 0.1)
    assert sim.blocked(0.1)  # 1 ms acknowledged, the plant is at 2 ms
    sim.acknowledge(sim_ns(0.0005), {Leg.LEFT: False, Leg.RIGHT: False}, 0.2)  # older: ignored
    assert sim.commands == {Leg.LEFT: True, Leg.RIGHT: False} and sim.blocked(0.2)
    sim.acknowledge(sim_ns(sim.plant.time), {Leg.LEFT: True, Leg.RIGHT: False}, 0.3)
    assert not sim.blocked(0.3) and sim.stats.waits == 1 and sim.stats.slowest == pytest.approx(0.2)


def test_completed_steps_are_handed_out_once_with_their_double_support() -> None:
    solver, plan = planned(Case.EXO)
    sim = LockstepPlant(Plant(solver, plan, PlantConfig()), PlantRunConfig(steps=2))
    brakes = NodeLikeBrakes()
    seen = []
    while sim.running:
        stamp, commands, _ = brakes.feed(sim)
        sim.acknowledge(stamp, commands, 0.0)
        seen += sim.tick().completed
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
