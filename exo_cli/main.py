"""The ``exo`` command line: builds the parser from the commands of :mod:`exo_cli.commands`, parses, runs.

``main(argv)`` (the ``exo`` console script; ``python -m exo_cli.main``) runs the verb's function and
returns its exit status. Exit codes: 0 success; 2 bad input or an infeasible request (one line on
stderr, no traceback); 130 interrupted; some verbs add their own (``exo <verb> --help``).

Only the chosen command is imported: :data:`VERBS` names each verb's command module and holds its help
line, so ``exo VERB ...`` imports VERB's module alone (and, through it, what that command needs), and
``exo --help`` imports no command module at all. ``bench/bench_cli.py`` measures the start-up.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Collection, Sequence
from typing import NamedTuple

from exo_core.common.cli import Parser
from exo_core.common.errors import ExoError

#: The package of the command modules.
PACKAGE = "exo_cli.commands"


class Verb(NamedTuple):
    """One verb of ``exo``: its ``name``, the command ``module`` of :data:`PACKAGE` whose ``add_parsers``
    adds it, and its one-line ``help`` for ``exo --help`` (the text that ``add_parsers`` gives it: a test
    checks that the two agree)."""

    name: str
    module: str
    help: str


#: Every verb, in the order ``exo --help`` lists them (a module's verbs in the order it adds them).
VERBS = (
    Verb("solve", "solve", "solve the periodic gait alone and with the exoskeleton at one (L, T)"),
    Verb("sweep", "study", "solve the sweeps of §5.2 (both walkers), write sweep.csv/.json"),
    Verb("figures", "study", "write the paper's figures (Figs. 5, 7-12) as PNGs"),
    Verb("claims", "study", "check the paper's claims (runs the sweep and the headline points)"),
    Verb("readings", "readings",
         "the paper's ambiguous readings, alone and combined: which give its economy?"),
    Verb("clearance", "readings", "the §3.3 swing clearance: why the ankle dips before touchdown"),
    Verb("breakeven", "design",
         "payload and exoskeleton mass at which the exoskeleton's economy crosses zero"),
    Verb("optimal-gait", "design",
         "the (L, T) of least cost of transport for each walker, vs the paper's gait"),
    Verb("map", "map", "2-D design-space maps (W, W_ds, W_ss, economy, cost of transport) of both walkers"),
    Verb("report", "report", "write the whole study as one self-contained HTML page"),
    Verb("run", "run", "run a ROS 2 node of the suite (exo run --list)"),
    Verb("launch", "launch",
         "run the walking graph (planner, plant, brake logic, energy monitor) over DDS for N steps"),
    Verb("simulate", "simulate", "walk the gait in the simulated plant under the brake logic (no ROS)"),
    Verb("campaign", "campaign", "policies x sensors x brakes over seeded randomised walks (no ROS)"),
    Verb("scenario", "scenario", "run brake scenarios against the live brake_logic node over DDS"),
    Verb("replay", "replay", "play a bag into the ROS graph (ros2 bag play's options)"),
    Verb("record", "record", "record topics of the ROS graph into a bag (ros2 bag record's options)"),
    Verb("bag", "bag", "inspect and repair bags (exo bag info|recover BAG)"),
    Verb("warmup", "warmup", "compile every Numba kernel into the cache (make venv runs it)"),
)

#: The command modules (dotted names), in the order of :data:`VERBS`.
COMMANDS = tuple(dict.fromkeys(f"{PACKAGE}.{v.module}" for v in VERBS))


class CliError(Exception):
    """A one-line error for the user; exit code 2."""


def build_parser(verbs: Collection[str] | None = None) -> Parser:
    """The ``exo`` argument parser.

    ``verbs`` None: every command module is imported and adds its verbs (the whole parser). Otherwise only
    the modules that add one of ``verbs`` are imported and add theirs; every other verb is a bare entry
    with its help line, which is all ``exo --help`` and argparse's choice of a verb read
    (``build_parser(())``: no command module at all)."""
    parser = Parser(prog="exo", description="Passive knee-brake exoskeleton: gait physics and ROS 2 nodes.")
    parser.add_argument("--version", action="version", version="exo 0.1.0")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    wanted = None if verbs is None else {v.module for v in VERBS if v.name in verbs}
    for module in dict.fromkeys(v.module for v in VERBS):
        if wanted is None or module in wanted:
            importlib.import_module(f"{PACKAGE}.{module}").add_parsers(sub)
        else:
            for v in VERBS:
                if v.module == module:
                    sub.add_parser(v.name, help=v.help)
    return parser


def verb_of(argv: Sequence[str]) -> str | None:
    """The verb a command line asks for: its first word that is not an option, if that is a verb (``exo``
    itself has only options without values: ``--help``, ``--version``)."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if any(v.name == word for v in VERBS) else None


def dispatch(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default: ``sys.argv[1:]``) with ``parser`` and run the verb's function: its exit
    status, 2 for an error of the user's (:class:`ExoError`, :class:`CliError`; one line on stderr) and
    for no verb (the help printed), 130 when interrupted."""
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except (ExoError, CliError) as exc:
        print(f"exo: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("exo: interrupted", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``exo`` console script: imports the chosen verb's command module only."""
    argv = sys.argv[1:] if argv is None else argv
    verb = verb_of(argv)
    return dispatch(build_parser(() if verb is None else (verb,)), argv)


if __name__ == "__main__":
    sys.exit(main())
