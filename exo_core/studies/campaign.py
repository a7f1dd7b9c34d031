"""Campaigns: brake policies x sensor profiles x brake profiles, each over seeded randomised walks.

One *walk* (:func:`walk`) is a closed-loop run (:func:`exo_core.sim.closed_loop.simulate`) of a gait at
a randomised (L, T) (``spread`` around the nominal point), with the brake delays randomised by
``delay_spread``, the sensor noise seeded, and with probability ``scuff_rate`` per step a scuff (a
load on the swing foot mid-swing) and a chatter burst (the stance foot's reading bouncing) injected
into the insole readings. Its seed is ``seed + index`` of the walk; :func:`walk_spec` gives everything a
seed decides, so any walk is re-run alone (``exo simulate --seed``, :func:`walk`). The biped alone walks
the same (L, T) for the economy.

Each walk is one task of :mod:`exo_core.studies.backend` (all cores, or Dask); a campaign's rows
are identical whatever the backend. Per combination, :func:`summarise` counts falls (and why),
safety-invariant violations (the closed loop's independent monitor on the plant's true state), and
gives the mean walked W, the walked economy against the biped alone, and the lock and release
timing against the heel strike.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from exo_core.brake.policies import Policy, PolicyKind
from exo_core.common.config import check, param
from exo_core.common.errors import ExoError
from exo_core.common.types import Leg
from exo_core.devices.profiles import BrakeProfile, SensorProfile
from exo_core.gait.solver import GaitResult, GaitSolver, GaitSpec
from exo_core.model.biped import Case
from exo_core.model.params import ModelParams
from exo_core.sim.closed_loop import LoopConfig, simulate
from exo_core.sim.plant import PlantConfig, PlantEventKind
from exo_core.sim.sensors import Injection
from exo_core.studies.backend import Backend, Task, run_rows


@dataclass(frozen=True)
class CampaignConfig:
    """What every walk of a campaign shares."""

    walks: int = param(20, "randomised walks per combination", "", 1, 10000)
    steps: int = param(20, "steps per walk", "", 1, 1000)
    step_length: float = param(0.5, "nominal step length", "m", 0.1, 1.5)
    step_duration: float = param(0.45, "nominal single-support duration", "s", 0.1, 2.0)
    spread: float = param(0.05, "L and T of each walk are drawn uniformly within this fraction of the "
                          "nominal",
                          "", 0.0, 0.5)
    delay_spread: float = param(0.2, "each brake delay of a walk is drawn within this fraction of the "
                                "profile's",
                                "", 0.0, 0.9)
    scuff_rate: float = param(0.05, "probability per step of a scuff and a chatter burst in the readings", "",
                              0.0, 1.0)
    seed: int = param(0, "seed of the first walk (walk i has seed + i)", "", 0, 2**31 - 1)


@dataclass(frozen=True)
class Combination:
    """One policy with one sensor profile and one brake profile."""

    policy: PolicyKind
    sensors: SensorProfile
    brakes: BrakeProfile

    @property
    def label(self) -> str:
        """``policy/sensors/brakes``."""
        return f"{self.policy.value}/{self.sensors.name}/{self.brakes.name}"


@dataclass(frozen=True)
class WalkSpec:
    """Everything a walk's seed decides."""

    seed: int
    step_length: float
    step_duration: float
    brakes: BrakeProfile
    injections: tuple[Injection, ...]


def walk_spec(combo: Combination, cfg: CampaignConfig, index: int) -> WalkSpec:
    """The randomised conditions of walk ``index`` of ``combo``."""
    seed = cfg.seed + index
    rng = np.random.default_rng([seed, 13])
    u = rng.uniform(-1.0, 1.0, 4)
    L = cfg.step_length * (1.0 + cfg.spread * u[0])
    T = cfg.step_duration * (1.0 + cfg.spread * u[1])
    b = combo.brakes
    brakes = replace(b, engage_delay=b.engage_delay * (1.0 + cfg.delay_spread * u[2]),
                     release_delay=b.release_delay * (1.0 + cfg.delay_spread * u[3]))
    injections: list[Injection] = []
    stand = PlantConfig().stand_time
    for k in range(cfg.steps):
        if rng.random() < cfg.scuff_rate:
            t0 = stand + k * T + rng.uniform(0.25, 0.45) * T  # mid-swing of step k
            leg = Leg.RIGHT if k % 2 == 0 else Leg.LEFT  # the swing leg of step k
            injections.append(Injection(leg, t0, t0 + rng.uniform(0.005, 0.03), "scuff",
                                        float(rng.uniform(60.0, 300.0))))
            t1 = stand + (k + 1) * T - 0.005  # around the heel strike of the same leg
            injections.append(Injection(leg, t1, t1 + rng.uniform(0.01, 0.03), "chatter", 0.0))
    return WalkSpec(seed, L, T, brakes, tuple(injections))


def walk_inputs(model: ModelParams, combo: Combination, cfg: CampaignConfig, spec: WalkSpec
                ) -> tuple[GaitSolver, GaitResult, PlantConfig, LoopConfig, Policy]:
    """What :func:`walk` gives the closed loop for the exoskeleton (``exo simulate --campaign-walk`` runs
    the same): its solver and plan, plant config, loop config and policy (the injections are the
    spec's)."""
    solver = GaitSolver(model, Case.EXO)
    plan = solver.solve(GaitSpec(spec.step_length, spec.step_duration))
    loop = LoopConfig(steps=cfg.steps, duration=2.0 * cfg.steps * spec.step_duration + 5.0, seed=spec.seed)
    policy = Policy.for_devices(combo.policy, combo.sensors, combo.brakes, solver.biped.l_thigh,
                                solver.biped.l_shin)
    return solver, plan, PlantConfig(brakes=spec.brakes, seed=spec.seed), loop, policy


def walk(model: ModelParams, combo: Combination, cfg: CampaignConfig, index: int) -> dict[str, Any]:
    """Walk ``index`` of ``combo``: one row (the conditions, the outcome and the energies, J per step)."""
    spec = walk_spec(combo, cfg, index)
    row: dict[str, Any] = {"combination": combo.label, "policy": combo.policy.value,
                           "sensors": combo.sensors.name, "brakes": combo.brakes.name, "walk": index,
                           "seed": spec.seed, "step_length": spec.step_length,
                           "step_duration": spec.step_duration, "engage_delay": spec.brakes.engage_delay,
                           "release_delay": spec.brakes.release_delay,
                           "profile_engage_delay": combo.brakes.engage_delay,
                           "insole_rate": combo.sensors.insole.rate,
                           "injections": len(spec.injections)}
    gait = GaitSpec(spec.step_length, spec.step_duration)
    alone_solver = GaitSolver(model, Case.ALONE)
    alone_plan = alone_solver.solve(gait)
    exo_solver, plan, plant_cfg, loop, policy = walk_inputs(model, combo, cfg, spec)
    if not (plan.success and alone_plan.success):
        why = plan.message if not plan.success else alone_plan.message
        return {**row, "steps": 0, "fallen": f"no gait: {why}",
                "violations": 0, "W": math.nan, "W_alone": math.nan, "W_planned": plan.W,
                "lock_error": math.nan, "release_delay_walked": math.nan}
    alone = simulate(alone_solver, alone_plan, PlantConfig(), config=loop, sensors=SensorProfile(),
                     policy=Policy.contact())
    r = simulate(exo_solver, plan, plant_cfg, config=loop, sensors=combo.sensors, policy=policy,
                 injections=spec.injections)
    lock, release = _timing(r.plant_events)
    return {**row, "steps": len(r.steps), "fallen": r.fallen or "", "violations": len(r.violations),
            "violation_time": sum(v.end - v.start for v in r.violations), "W": r.mean("W"),
            "W_alone": alone.mean("W"), "W_planned": plan.W, "lock_error": lock,
            "release_delay_walked": release}


def _timing(events: Sequence[Any]) -> tuple[float, float]:
    """Mean (landing-knee lock - heel strike) and (trailing-knee release - heel strike), s: negative locks
    came before the heel strike (terminal swing), positive ones after it (late)."""
    locks: list[float] = []
    releases: list[float] = []
    locked_since: dict[Leg, float] = {}  # knee leg -> its brake holds since (while it holds)
    waiting_lock: tuple[Leg, float] | None = None
    waiting_release: tuple[Leg, float] | None = None
    for e in events:
        if e.leg is None:
            continue
        if e.kind is PlantEventKind.KNEE_UNLOCKED:
            locked_since.pop(e.leg, None)
            if waiting_release is not None and e.leg is waiting_release[0]:
                releases.append(e.time - waiting_release[1])
                waiting_release = None
        elif e.kind is PlantEventKind.KNEE_LOCKED:
            locked_since[e.leg] = e.time
            if waiting_lock is not None and e.leg is waiting_lock[0]:
                locks.append(e.time - waiting_lock[1])
                waiting_lock = None
        elif e.kind is PlantEventKind.TOUCHDOWN:
            t = locked_since.get(e.leg)
            if t is not None:
                locks.append(t - e.time)
                waiting_lock = None
            else:
                waiting_lock = (e.leg, e.time)
            waiting_release = (e.leg.other, e.time)
    return _mean(locks), _mean(releases)


def summarise(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per combination (in first-seen order): walks, falls (and why), steps walked, violations, mean W
    (walks that did not fall), the biped alone's, the walked economy, and the timing."""
    out = []
    for label in dict.fromkeys(r["combination"] for r in rows):
        rs = [r for r in rows if r["combination"] == label]
        walked = [r for r in rs if not r["fallen"]]
        W = _mean([r["W"] for r in walked])
        Wa = _mean([r["W_alone"] for r in walked])
        why = Counter(_short(r["fallen"]) for r in rs if r["fallen"])
        out.append({"combination": label, "policy": rs[0]["policy"], "sensors": rs[0]["sensors"],
                    "brakes": rs[0]["brakes"], "insole_rate": rs[0]["insole_rate"],
                    "profile_engage_delay": rs[0]["profile_engage_delay"],
                    "walks": len(rs), "falls": len(rs) - len(walked),
                    "fall_reasons": dict(why), "steps": sum(r["steps"] for r in rs),
                    "violations": sum(r["violations"] for r in rs), "W": W, "W_alone": Wa,
                    "W_planned": _mean([r["W_planned"] for r in rs]),
                    "economy": 1.0 - W / Wa if walked else math.nan,
                    "lock_error": _mean([r["lock_error"] for r in rs]),
                    "release_delay_walked": _mean([r["release_delay_walked"] for r in rs])})
    return out


def _mean(xs: Sequence[float]) -> float:
    vals = [x for x in xs if isinstance(x, float | int) and math.isfinite(x)]
    return sum(vals) / len(vals) if vals else math.nan


def _short(reason: str) -> str:
    """A fall reason without its numbers and legs (so equal causes count together)."""
    text = re.sub(r"[-+]?\d+(\.\d+)?", "#", reason.split(" (no impulses")[0])
    return re.sub(r"\b(left|right)\b", "X", text)


def run_campaign(model: ModelParams, combos: Sequence[Combination], cfg: CampaignConfig | None = None,
                 workers: int | None = None, dask: Any = None, backend: Backend | None = None,
                 progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Every walk of every combination, one task each; rows ordered by combination, then walk."""
    c = cfg or CampaignConfig()
    check(c)
    if not combos:
        raise ExoError("a campaign needs at least one combination of policy, sensors and brakes.")
    tasks = [Task(f"{i}/{w}", walk, (model, combo, c, w)) for i, combo in enumerate(combos)
             for w in range(c.walks)]
    return run_rows(tasks, progress=progress, backend=backend, workers=workers, dask=dask)
