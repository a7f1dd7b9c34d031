"""The ``exo`` command line: builds the parser from the commands of :mod:`exo_cli.commands`, parses, runs.

``main(argv)`` (the ``exo`` console script; ``python -m exo_cli.main``) runs the verb's function and
returns its exit status. Exit codes: 0 success; 2 bad input or an infeasible request (one line on
stderr, no traceback); 130 interrupted; some verbs add their own (``exo <verb> --help``).
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

# `import a.b as b`, not `from a import b`: tests/core/test_layers.py then sees main's import of each module.
import exo_cli.commands.bag as bag
import exo_cli.commands.campaign as campaign
import exo_cli.commands.design as design
import exo_cli.commands.launch as launch
import exo_cli.commands.map as map_
import exo_cli.commands.replay as replay
import exo_cli.commands.report as report
import exo_cli.commands.run as run
import exo_cli.commands.scenario as scenario
import exo_cli.commands.simulate as simulate
import exo_cli.commands.solve as solve
import exo_cli.commands.study as study
import exo_cli.commands.warmup as warmup
from exo_core.common.errors import ExoError

#: The command modules, in the order ``exo --help`` lists their verbs.
COMMANDS = (solve, study, design, map_, report, run, launch, simulate, campaign, scenario, replay, bag,
            warmup)


class CliError(Exception):
    """A one-line error for the user; exit code 2."""


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of usage dumps."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> Parser:
    """The ``exo`` argument parser: every command's ``add_parsers`` on one subparsers object."""
    parser = Parser(prog="exo", description="Passive knee-brake exoskeleton: gait physics and ROS 2 nodes.")
    parser.add_argument("--version", action="version", version="exo 0.1.0")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in COMMANDS:
        command.add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``exo`` console script."""
    parser = build_parser()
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


if __name__ == "__main__":
    sys.exit(main())
