"""`exo report DIR`: the whole study as one self-contained HTML page (DIR/index.html).

Runs (or reuses, ``--from-sweep``) the §5.2 sweeps, solves the headline points, draws the paper's figures
and checks its claims, then adds the studies beyond the paper; writes DIR/index.html (images inline) and
keeps the PNGs and the data next to it. Exit 0, or 2 with a one-line reason on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from exo_core.errors import ExoError
from exo_core.gait import SolverOptions
from exo_core.params import ModelParams, load_model
from exo_core.report import Section, paper_sections, write_report
from exo_core.study import evaluate_claims, headline_comparisons, load_sweep, run_sweep, write_sweep

TITLE = "exo: walking with a passive knee-brake exoskeleton — the study"


def add_report_parser(sub: Any) -> None:
    """Add ``exo report`` to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("report", help="write the whole study as one self-contained HTML page",
                       description="Reproduce the paper's figures and check its claims (the §5.2 sweeps and "
                                   "the headline points), add the studies beyond the paper, and write "
                                   "DIR/index.html: one file with every image inline, readable without "
                                   "Python. The PNGs and the sweep data are kept in DIR too.")
    p.add_argument("dir", metavar="DIR", help="output directory (created if needed)")
    p.add_argument("--model", metavar="FILE", help="model YAML (default: the paper's parameters)")
    p.add_argument("--friction", type=float, metavar="MU", help="friction coefficient (default: no cones)")
    p.add_argument("--workers", type=int, metavar="N", help="parallel processes (default: CPU count)")
    p.add_argument("--from-sweep", metavar="DIR", help="reuse DIR/sweep.json instead of running the sweep")
    p.add_argument("--no-progress", action="store_true", help="no progress output on stderr")
    p.set_defaults(func=cmd_report)


def _say(args: argparse.Namespace, text: str) -> None:
    if not args.no_progress:
        print(f"exo report: {text}", file=sys.stderr, flush=True)


def cmd_report(args: argparse.Namespace) -> int:
    """Build the page; print its path."""
    from exo_core.figures import write_figures

    t0 = time.monotonic()
    try:
        if args.workers is not None and args.workers < 1:
            raise ExoError(f"--workers must be >= 1, got {args.workers}.")
        if args.friction is not None and not args.friction > 0:
            raise ExoError(f"--friction must be > 0, got {args.friction:g}.")
        model = load_model(args.model) if args.model else ModelParams()
        options = None if args.friction is None else SolverOptions(friction=args.friction)
        _say(args, "the §5.2 sweeps" + (f" from {args.from_sweep}" if args.from_sweep else ""))
        points = (load_sweep(args.from_sweep) if args.from_sweep
                  else run_sweep(model, options, workers=args.workers))
        if not args.from_sweep:
            write_sweep(points, args.dir)
        _say(args, "the headline points, the figures and the claims")
        headlines = headline_comparisons(model, options)
        figures = write_figures(model, f"{args.dir}/figures", points, options, headline=headlines[0])
        claims = evaluate_claims(model, points, *headlines)
        sections: list[Section] = paper_sections(figures, claims, headlines)
        meta = f"model: {args.model or 'the paper’s Table 1'}; friction: {args.friction or 'no cones'}"
        path = write_report(args.dir, TITLE, sections, meta)
    except (ExoError, OSError) as exc:
        print(f"exo: {exc}", file=sys.stderr)
        return 2
    _say(args, f"done in {time.monotonic() - t0:.1f} s")
    print(path)
    return 0
