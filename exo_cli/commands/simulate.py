"""``exo simulate``: the closed loop (plant + brake logic) in simulated time, without ROS.

Solves the gait, walks it in the simulated plant under the brake state machine fed by the plant's
foot loads, and prints each step's energy and the comparison with the plan (and, with the
exoskeleton, with the biped alone walking the same way).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from typing import Any

from exo_cli.options import add_device_args, add_model_args, add_policy_args, model_from_args
from exo_core.brake.policies import Policy, PolicyKind
from exo_core.common.config import check
from exo_core.common.errors import ExoError
from exo_core.devices.profiles import load_brakes, load_sensors
from exo_core.gait.solver import GaitSolver, GaitSpec, SolverOptions
from exo_core.model.biped import Case
from exo_core.sim.closed_loop import LoopConfig, LoopResult, simulate
from exo_core.sim.plant import ImpulseMode, PlantConfig
from exo_core.studies.campaign import CampaignConfig, Combination, walk_inputs, walk_spec


def add_parsers(sub: Any) -> None:
    """Register ``exo simulate`` on the ``exo`` subparsers object."""
    p = sub.add_parser("simulate", help="walk the gait in the simulated plant under the brake logic (no ROS)",
                       description=__doc__)
    p.add_argument("--step-length", type=float, default=0.5, metavar="L", help="step length, m (default 0.5)")
    p.add_argument("--step-duration", type=float, default=0.45, metavar="T",
                   help="single-support duration, s (default 0.45)")
    p.add_argument("--steps", type=int, default=10, help="steps to walk (default 10)")
    p.add_argument("--no-exo", action="store_true", help="the biped alone (no brakes)")
    p.add_argument("--debounce", type=float, default=None, metavar="S",
                   help="brake-logic contact debounce, s (default: the brake logic's own, 0.02)")
    p.add_argument("--contact-rate", type=float, default=None, metavar="HZ",
                   help="insole sample rate, Hz (default: the sensor profile's, 1000 for ideal)")
    p.add_argument("--brake-delay", type=float, default=None, metavar="S",
                   help="brake engagement delay, s (default: the brake profile's, 0 for ideal)")
    add_device_args(p)
    add_policy_args(p)
    p.add_argument("--campaign-walk", type=int, default=None, metavar="N",
                   help="re-run walk N of `exo campaign --seed SEED` with the same --policy, --sensors, "
                   "--brakes, --steps, --step-length and --step-duration (its randomised L, T, delays, "
                   "scuffs and chatter; the campaign's default spreads)")
    p.add_argument("--impulses", choices=[m.value for m in ImpulseMode], default=ImpulseMode.ADAPTIVE.value,
                   help="how the human chooses its double-support impulses (default adaptive)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_model_args(p)
    p.set_defaults(func=cmd_simulate)


def _campaign_walk(args: argparse.Namespace, model: Any, sensors: Any, brakes: Any) -> int:
    if args.campaign_walk < 0:
        raise ExoError(f"--campaign-walk must be >= 0, got {args.campaign_walk}.")
    cfg = CampaignConfig(walks=args.campaign_walk + 1, steps=args.steps, step_length=args.step_length,
                         step_duration=args.step_duration, seed=args.seed)
    check(cfg)
    combo = Combination(PolicyKind(args.policy), sensors, brakes)
    spec = walk_spec(combo, cfg, args.campaign_walk)
    solver, plan, plant, loop, policy = walk_inputs(model, combo, cfg, spec)
    if not plan.success:
        raise ExoError(f"no gait to walk: {plan.message}")
    result = simulate(solver, plan, plant, config=loop, sensors=sensors, policy=policy,
                      injections=spec.injections)
    if args.json:
        print(json.dumps(_as_json(Case.EXO, plan.W, result)))
    else:
        print(f"campaign walk {args.campaign_walk} (seed {spec.seed}): L {spec.step_length:.4f} m, "
              f"T {spec.step_duration:.4f} s, engage {1e3 * spec.brakes.engage_delay:.1f} ms, release "
              f"{1e3 * spec.brakes.release_delay:.1f} ms, {len(spec.injections)} injected scuffs/chatter")
        _print(Case.EXO, plan, result)
    return 0 if result.success else 1


def _num(x: float) -> float | None:
    return None if math.isnan(x) else x


def cmd_simulate(args: argparse.Namespace) -> int:

    model = model_from_args(args)
    case = Case.ALONE if args.no_exo else Case.EXO
    solver = GaitSolver(model, case, SolverOptions(friction=args.friction))
    plan = solver.solve(GaitSpec(args.step_length, args.step_duration))
    if not plan.success:
        raise ExoError(f"no gait to walk: {plan.message}")
    sensors, brakes = load_sensors(args.sensors), load_brakes(args.brakes)
    if args.contact_rate is not None:
        sensors = replace(sensors, insole=replace(sensors.insole, rate=args.contact_rate))
    if args.brake_delay is not None:
        brakes = replace(brakes, engage_delay=args.brake_delay)
    check(sensors)
    check(brakes)
    if args.campaign_walk is not None:
        return _campaign_walk(args, model, sensors, brakes)
    policy = Policy.for_devices(PolicyKind(args.policy), sensors, brakes, solver.biped.l_thigh,
                                solver.biped.l_shin)
    if args.debounce is not None:
        policy = policy.with_contact(replace(policy.contact_config, debounce=args.debounce))
    elif policy.kind is PolicyKind.CONTACT and args.sensors == "ideal" and args.contact_rate is None:
        policy = Policy.contact()  # the contact logic's own defaults, as before profiles existed
    plant = PlantConfig(brakes=brakes, impulses=ImpulseMode(args.impulses), friction=args.friction,
                        seed=args.seed)
    loop = LoopConfig(steps=args.steps, duration=max(10.0, 2.0 * args.steps * args.step_duration + 5.0),
                      seed=args.seed)
    result = simulate(solver, plan, plant, config=loop, sensors=sensors, policy=policy)
    if args.json:
        print(json.dumps(_as_json(case, plan.W, result)))
    else:
        _print(case, plan, result)
    return 0 if result.success else 1


def _as_json(case: Case, planned: float, r: LoopResult) -> dict[str, Any]:
    return {"case": case.value, "success": r.success, "fallen": r.fallen, "time": r.time,
            "W_planned": planned,
            "steps": [{"index": s.index, "stance": s.stance.value, "t_start": s.t_start, "t_end": s.t_end,
                       "W_ss": s.W_ss, "W_ds": _num(s.W_ds), "W": _num(s.W), "drift": s.drift,
                       "step_length": s.step_length, "brake_loss": s.brake_loss} for s in r.steps],
            "W_mean": _num(r.mean("W")),
            "brake_faults": {f.value: n for f, n in r.brake_counts.items() if n},
            "violations": [{"start": v.start, "end": v.end, "what": v.what} for v in r.violations]}


def _print(case: Case, plan: Any, r: LoopResult) -> None:
    print(f"{case.value}: planned W_ss {plan.W_ss:.2f} J, W_ds {plan.W_ds:.2f} J, W {plan.W:.2f} J per step")
    print(f"{'step':>4} {'stance':6} {'T [s]':>7} {'L [m]':>7} {'W_ss':>8} {'W_ds':>8} {'W':>8} {'drift':>9}")
    for s in r.steps:
        print(f"{s.index + 1:4d} {s.stance.value:6} {s.t_end - s.t_start:7.4f} {s.step_length:7.4f} "
              f"{s.W_ss:8.2f} {s.W_ds:8.2f} {s.W:8.2f} {s.drift:9.2e}")
    for v in r.violations:
        print(f"SAFETY: {1e3 * v.start:.1f}-{1e3 * v.end:.1f} ms: {v.what}")
    if r.fallen:
        print(f"FELL at t = {r.time:.3f} s: {r.fallen}")
    else:
        print(f"mean W {r.mean('W'):.2f} J per step over {len(r.steps)} steps "
              f"({(r.mean('W') - plan.W) / plan.W:+.1%} against the plan)")
