"""``exo solve``: the periodic gait of the biped alone and with the exoskeleton at one (L, T).

:func:`add_parsers` adds the subcommand to the ``exo`` subparsers; :func:`cmd_solve` prints W_ss, W_ds,
W per case, the economy and the admissibility checks (``--json``: one JSON object) and returns 0, or 2
when a case has no gait.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from exo_cli.options import add_model_args, model_from_args
from exo_core.gait.solver import Comparison, GaitResult, GaitSolver, GaitSpec, SolverOptions, compare
from exo_core.model.biped import Case
from exo_core.model.params import ModelParams

PAPER_ECONOMY = 0.28  # §5.2: "approximately 28%" at L = 0.5 m, T = 0.5 s


def add_parsers(sub: Any) -> None:
    """Add the ``solve`` subcommand to ``sub`` (argparse subparsers)."""
    s = sub.add_parser("solve", help="solve the periodic gait alone and with the exoskeleton at one (L, T)",
                       description="Solve the ballistic gait (BVP + double-support optimisation) and print "
                                   "W_ss, W_ds, W per case, the economy and the admissibility checks.")
    s.add_argument("--step-length", type=float, default=0.5, metavar="L",
                   help="step length L in m (default 0.5)")
    s.add_argument("--step-duration", type=float, default=0.45, metavar="T",
                   help="single-support duration T in s (default 0.45)")
    s.add_argument("--trunk-angle", type=float, default=-3.0, metavar="DEG",
                   help="trunk angle q5 at the boundary configurations, deg (default -3)")
    add_model_args(s)
    s.add_argument("--case", choices=["both", "alone", "exo"], default="both",
                   help="which walker (default both)")
    s.add_argument("--json", action="store_true", help="print one JSON object (entries 'alone', 'exo')")
    s.set_defaults(func=cmd_solve)


def _num(x: float) -> Any:
    """JSON-safe number: NaN -> null, +-inf -> "inf"/"-inf"."""
    if x is None:
        return None
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def options_from_args(args: argparse.Namespace) -> SolverOptions:
    """Solver options from ``--friction``."""
    mu = getattr(args, "friction", None)
    return SolverOptions(friction=mu)


def result_json(r: GaitResult) -> dict[str, Any]:
    """One case of ``exo solve --json``."""
    out: dict[str, Any] = {
        "W_ss": _num(r.W_ss), "W_ds": _num(r.W_ds), "W": _num(r.W),
        "status": r.status.value, "success": r.success, "message": r.message,
        "admissible": r.admissible,
        "checks": [{"name": c.name, "value": _num(c.value), "unit": c.unit, "passed": c.passed,
                    "requirement": c.requirement} for c in r.checks],
        "bvp": {"status": r.bvp.status.value, "message": r.bvp.message,
                "initial_rates": [_num(v) for v in r.bvp.w0], "residual": _num(r.bvp.residual),
                "features_deg": None if r.bvp.features is None else {
                    k: _num(v) for k, v in vars(r.bvp.features).items()}},
    }
    if r.ds is not None:
        ds = r.ds
        out["double_support"] = {
            "status": ds.status.value, "message": ds.message,
            "impulses_minus": [_num(v) for v in ds.impulses_minus],
            "impulse_knee2_impact": _num(ds.impulse_knee2_impact),
            "impulses_plus": [_num(v) for v in ds.impulses_plus],
            "ground_impulse_minus": [_num(v) for v in ds.ground_minus],
            "ground_impulse_impact": [_num(v) for v in ds.ground_impact],
            "ground_impulse_plus": [_num(v) for v in ds.ground_plus],
            "velocity_before": [_num(v) for v in ds.v_before],
            "velocity_minus": [_num(v) for v in ds.v_minus],
            "velocity_plus": [_num(v) for v in ds.v_plus],
            "velocity_after": [_num(v) for v in ds.v_after],
            "energy_minus": [_num(v) for v in ds.energy_minus],
            "energy_plus": [_num(v) for v in ds.energy_plus],
            "friction_needed": [_num(v) for v in ds.friction_needed],
        }
        out["max_brake_torque"] = _num(r.max_brake_torque)
    return out


def _fmt(x: float, spec: str = ".2f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if math.isinf(x):
        return "inf"
    return format(x, spec)


def print_comparison(model: ModelParams, spec: GaitSpec, results: dict[str, GaitResult],
                     comp: Comparison | None) -> None:
    """Human-readable report of ``exo solve``."""
    p = model.payload
    print(f"Ballistic gait, L = {spec.step_length:g} m, T = {spec.step_duration:g} s, "
          f"trunk {spec.trunk_angle:g} deg;"
          f" payload {p.mass:g} kg at {p.offset:g} m ({p.placement.value});"
          f" inertia reading: {model.inertia_reference.value}; {model.feet.value} feet")
    cases = list(results)
    width = 14
    print()
    print(f"{'energy per step':34s}" + "".join(f"{c:>{width}s}" for c in cases))
    for key, label in (("W_ss", "W_ss  single support [J]"), ("W_ds", "W_ds  double support [J]"),
                       ("W", "W     total (eq. 42) [J]")):
        print(f"{label:34s}" + "".join(f"{_fmt(getattr(results[c], key)):>{width}s}" for c in cases))
    print(f"{'status':34s}" + "".join(f"{results[c].status.value:>{width}s}" for c in cases))
    if comp is not None:
        e = comp.economy
        print(f"\neconomy of the exoskeleton (W_alone - W_exo) / W_alone: {_fmt(100 * e, '.1f')} %"
              f"   (paper: about {100 * PAPER_ECONOMY:.0f} % at L = 0.5 m, T = 0.5 s)")
    print("\nadmissibility checks (§3.3)")
    names = [c.name for c in next(iter(results.values())).checks] if all(r.checks for r in results.values()) \
        else []
    for i, name in enumerate(names):
        row = f"  {name:44s}"
        for c in cases:
            ch = results[c].checks[i]
            value = _fmt(ch.value, ".4g") + (" " + ch.unit if ch.unit else "")
            verdict = "ok" if ch.passed else "FAIL"
            if ch.requirement.startswith("not applicable"):
                verdict = "n/a"
            row += f"{value:>14s} {verdict:4s}"
        print(row)
    for c in cases:
        r = results[c]
        if r.ds is not None:
            f = r.ds.friction_needed
            print(f"  {c}: friction needed in double support (sub-phases 1/2/3): "
                  f"{' / '.join(_fmt(v, '.3g') for v in f)}", end="")
            if r.case is Case.EXO:
                print(f"; max brake torque {r.max_brake_torque:.1f} N*m", end="")
            print()
        if not r.success:
            print(f"  {c}: {r.message}")


def cmd_solve(args: argparse.Namespace) -> int:
    """``exo solve``: both cases (or one) at one (L, T)."""
    model = model_from_args(args)
    spec = GaitSpec(step_length=args.step_length, step_duration=args.step_duration,
                    trunk_angle=args.trunk_angle)
    spec.validate_for(model)
    options = options_from_args(args)
    cases = [Case.ALONE, Case.EXO] if args.case == "both" else [Case(args.case)]
    comp: Comparison | None = None
    if len(cases) == 2:  # the biped alone warm-started from the exoskeleton walker (compare)
        comp = compare(model, spec, options)
        results = {"alone": comp.alone, "exo": comp.exo}
    else:
        results = {c.value: GaitSolver(model, c, options).solve(spec) for c in cases}
    if args.json:
        doc: dict[str, Any] = {"step_length": spec.step_length, "step_duration": spec.step_duration,
                               "trunk_angle_deg": spec.trunk_angle, "payload_mass": model.payload.mass,
                               "inertia_reference": model.inertia_reference.value,
                               "feet": model.feet.value, "friction": options.friction}
        doc.update({k: result_json(v) for k, v in results.items()})
        if comp is not None:
            doc["economy"] = _num(comp.economy)
        print(json.dumps(doc, indent=2))
    else:
        print_comparison(model, spec, results, comp)
    failed = [f"{k}: {r.message}" for k, r in results.items() if not r.success]
    if failed:
        print(f"exo: no gait for {'; '.join(failed)}", file=sys.stderr)
        return 2
    return 0
