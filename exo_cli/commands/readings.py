"""``exo readings``: which reading of the paper gives its ≈ 28 %? Every ambiguous choice, alone and combined.

Solves both walkers at (0.5 m, 0.5 s) and (0.5 m, 0.45 s) for every reading of the choices in
``exo_core.studies.readings`` (full factorial, 48 readings, on all cores or a Dask cluster), then prints:
each choice's other readings alone against ours (a tornado with ``--out``), the readings whose economy is
within 2 points of the paper's 28 % at 0.5 s with their other consequences (the economy at 0.45 s, whether
the exoskeleton's W_ss stays above the biped's, the swing clearance of §3.3), the closest one, and the
verdict. ``--out DIR`` writes readings.csv, readings.json and readings_tornado.png. ``--reading
CHOICE=LEVEL,...`` solves that one reading only.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from exo_cli.commands.study import ProgressBar, _common, _workers
from exo_cli.options import model_from_args
from exo_core.common.config import json_value
from exo_core.studies import clearance as cl
from exo_core.studies import readings as rd

CLEARANCE_DOC = """``exo clearance``: the §3.3 check "the swing leg moves over the ground" fails by 1-2 mm
just before touchdown in every gait solved here. Why, and what would lift the foot.

Solves both walkers at (0.5 m, 0.5 s) and (0.5 m, 0.45 s) for this project's reading and each variant of
``exo_core.studies.clearance``: the ψ law (psi(1/2) from 0.3125 to 0.6875), the boundary trunk angle (0,
-6, -10 deg) and, another model, both knees bent 5-15 deg at the boundaries (the biped alone only). It
prints per walker the energy, the deepest dip of the swing ankle below its ground height, and its
vertical velocity at touchdown v(T) with the shins' and the thighs' terms: with both legs straight at T
the clearance can hold only if v(T) <= 0 (the foot comes down onto the ground). ``--out DIR`` writes
clearance.csv and clearance.json.
"""


def _study_parser(sub: Any, name: str, help: str, description: str, writes: str) -> argparse.ArgumentParser:
    """A study's subcommand with the options both share: the model, ``--out`` (``writes``; resumable),
    ``--restart``, ``--json``, the backend (``--workers``, ``--dask``) and ``--no-progress``."""
    p = sub.add_parser(name, help=help, description=description,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(p)
    p.add_argument("--out", metavar="DIR", help=f"write {writes}; finished solves are kept in "
                   f"DIR/{name}.jsonl, so a rerun resumes")
    p.add_argument("--restart", action="store_true",
                   help="with --out: discard the solves kept there from other arguments")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return p


def add_parsers(sub: Any) -> None:
    """Register ``exo readings`` and ``exo clearance`` on the ``exo`` subparsers object."""
    p = _study_parser(sub, "readings",
                      "the paper's ambiguous readings, alone and combined: which give its economy?", __doc__,
                      "readings.csv, readings.json, readings_tornado.png")
    p.add_argument("--reading", metavar="CHOICE=LEVEL,...", help="solve this reading only (others ours)")
    p.add_argument("--claims", action="store_true",
                   help="also check the paper's claims (its sweeps, Figs. 10-12) under each reading within "
                        "2 points of 28 %% (a sweep each)")
    p.set_defaults(func=cmd_readings)
    c = _study_parser(sub, "clearance", "the §3.3 swing clearance: why the ankle dips before touchdown",
                      CLEARANCE_DOC, "clearance.csv, clearance.json")
    c.add_argument("--variant", metavar="NAME", action="append",
                   help="solve this variant only (repeatable; default all: " + ", ".join(cl.BY_NAME) + ")")
    c.set_defaults(func=cmd_clearance)


def _pct(v: float) -> str:
    return f"{100 * v:5.1f} %" if math.isfinite(v) else "  no gait"


def _j(e: dict[str, Any], key: str) -> str:
    vals = [e[f"{w}_{key}"] for w in ("alone", "exo")]
    return "/".join(f"{v:6.1f}" if math.isfinite(v) else "     -" for v in vals)


def _mark(reproduced: bool | None) -> str:
    return "yes" if reproduced else "?" if reproduced is None else "no"


def _dip(row: dict[str, Any]) -> str:
    vals = [row[f"{w}_clearance_min"] for w in ("alone", "exo")]
    return "/".join(f"{1000 * v:.1f}" if math.isfinite(v) else "-" for v in vals)


def _rows(args: argparse.Namespace, name: str, run: Callable[..., list[dict[str, Any]]], model: Any,
          columns: Sequence[str], **which: Any) -> list[dict[str, Any]] | None:
    """The study's rows (``run`` on the backend the options ask for, resumable into ``--out``); None
    once they are printed as JSON (``--json``)."""
    bar = None if args.no_progress else ProgressBar(name)
    rows = run(model, workers=_workers(args), dask=args.dask, progress=bar, store_dir=args.out,
               restart=args.restart, **which)
    if args.json:
        print(json.dumps([{k: json_value(r[k]) for k in columns} for r in rows]))
        return None
    return rows


def cmd_readings(args: argparse.Namespace) -> int:
    """``exo readings``: 0 (the verdict is printed, reproduced or not); 2 for bad input."""
    model = model_from_args(args)
    points = [rd.parse_reading(args.reading)] if args.reading else None
    rows = _rows(args, "readings", rd.run_readings, model, rd.COLUMNS, points=points)
    if rows is None:
        return 0
    T = rd.DURATIONS[0]
    by = {(rd.label(r), r["T"]): r for r in rows}
    print(f"{len(rows) // len(rd.DURATIONS)} readings x T = {', '.join(f'{t:g}' for t in rd.DURATIONS)} s "
          f"at L = {rd.STEP_LENGTH:g} m; economy (alone W - exo W) / alone W; the paper: "
          f"{100 * rd.PAPER_ECONOMY:.0f} % at T = {T:g} s")
    if points is None:
        ours, T2 = by[("ours", T)], rd.DURATIONS[1]
        print(f"\nours: {_pct(ours['economy'])} at {T:g} s, {_pct(by[('ours', T2)]['economy'])} at "
              f"{T2:g} s; one choice changed, the others ours (at {T:g} s):")
        print(f"  {'':>14}   {'':<11} economy  W_ss alone/exo  W_ds alone/exo (J; ours "
              f"{_j(ours, 'W_ss').strip()}, {_j(ours, 'W_ds').strip()})")
        for e in rd.effects(rows, T):
            print(f"  {e['choice']:>14} = {e['level']:<11} {_pct(e['economy'])}  {_j(e, 'W_ss')}  "
                  f"{_j(e, 'W_ds')}  ({e['why']})")
        hits = rd.near(rows, T)
        print(f"\nwithin 2 points of {100 * rd.PAPER_ECONOMY:.0f} % at {T:g} s: {len(hits)} of "
              f"{len(rows) // len(rd.DURATIONS)} readings (clearance alone/exo in mm, > 0: above ground)")
        for r in hits:
            other = by.get((rd.label(r), T2), {"economy": math.nan})
            print(f"  {_pct(r['economy'])} (at {T2:g} s {_pct(other['economy'])}), W_ss exo > alone: "
                  f"{r['W_ss_exo_above_alone']}, clearance {_dip(r)}: {rd.label(r)}")
        if args.claims:
            for r in hits:
                reading = {c.name: r[c.name] for c in rd.CHOICES}
                claims = rd.claims_under(model, reading, workers=_workers(args), dask=args.dask)
                marks = ", ".join(f"{c.name.split('.')[0]} {_mark(c.reproduced)}" for c in claims)
                print(f"  claims under {rd.label(r)}: {marks}")
        best = rd.closest(rows, T)
        clear = [r for r in rows if r["alone_clearance"] and r["exo_clearance"]]
        verdict = (f"28 % is reached (within 2 points) under {len(hits)} combinations of defensible "
                   "readings, none of them singled out by the paper; ours gives "
                   f"{_pct(ours['economy']).strip()}" if hits else
                   f"not reproduced under any combination; the closest: {rd.label(best)} "
                   f"({_pct(best['economy']).strip()})")
        rising, solved = cl.rising(rows)
        print(f"\nverdict: {verdict}. The §3.3 clearance holds for both walkers in {len(clear)} of "
              f"{len(rows)} solves; the swing ankle rises onto the ground at touchdown in {rising} of "
              f"{solved} single supports solved (exo clearance: why that forces the dip).")
    else:
        for r in rows:
            print(f"  T = {r['T']:g} s: economy {_pct(r['economy'])}; alone W {r['alone_W']:.1f} J "
                  f"(W_ss {r['alone_W_ss']:.1f}), exo W {r['exo_W']:.1f} J (W_ss {r['exo_W_ss']:.1f}); "
                  f"clearance {_dip(r)} mm{'; ' + r['alone_message'] if r['alone_message'] else ''}")
    if args.out:
        csv_path, json_path = rd.write_readings(rows, args.out)
        written = [csv_path, json_path]
        if points is None:
            from exo_core.studies.figures import fig_readings_tornado

            written.append(fig_readings_tornado(
                rd.effects(rows, T), by[("ours", T)], Path(args.out) / "readings_tornado.png",
                f"at ({rd.STEP_LENGTH:g} m, {T:g} s): each ambiguous reading alone, the others ours",
                rd.PAPER_ECONOMY))
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_clearance(args: argparse.Namespace) -> int:
    """``exo clearance``: 0 (the finding is printed, whether the clearance holds or not); 2 for bad input."""
    variants = [cl.variant(n) for n in args.variant] if args.variant else list(cl.VARIANTS)
    rows = _rows(args, "clearance", cl.run_clearance, model_from_args(args), cl.COLUMNS, variants=variants)
    if rows is None:
        return 0
    print(f"at L = {rd.STEP_LENGTH:g} m; per walker: W (J per step), the swing ankle's deepest dip below its "
          "ground height (mm; < 0: below), v(T) = the ankle's vertical velocity at touchdown (m/s; > 0: it "
          "rises onto the ground, so it was below just before) = shins + thighs")
    for r in rows:
        economy = "    n/a" if r["exo_message"] == cl.NO_EXO else _pct(r["economy"])
        line = f"  {r['variant']:>17} T = {r['T']:g} s: economy {economy}"
        for w in ("alone", "exo"):
            if not math.isfinite(r[f"{w}_v_T"]):
                line += f"; {w} " + ("not this model" if r[f"{w}_message"] == cl.NO_EXO else "no gait")
                continue
            line += (f"; {w} W {r[f'{w}_W']:7.1f}, dip {1000 * r[f'{w}_dip']:+.2f}, "
                     f"v(T) {r[f'{w}_v_T']:+.3f} = {r[f'{w}_v_shins']:+.3f} {r[f'{w}_v_thighs']:+.3f}")
        print(line)
    held = cl.holding(rows)
    rising, solved = cl.rising(rows)
    alone = [f"{r['variant']} at {r['T']:g} s (W {r['alone_W']:.1f} J)" for r in rows if cl.holds(r, "alone")]
    print(f"\nthe clearance holds for both walkers in {len(held)} of {len(rows)} rows, for the biped alone "
          f"in {len(alone)}{': ' + ', '.join(alone) if alone else ''}; the ankle rises onto the ground "
          f"(v(T) > 0) in {rising} of {solved} single supports solved")
    if args.out:
        written = cl.write_clearance(rows, args.out)
        print("wrote " + ", ".join(str(p) for p in written))
    return 0
