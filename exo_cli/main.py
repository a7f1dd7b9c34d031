"""Placeholder `exo` entry point; replaced by the physics core's CLI."""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="exo")
    parser.add_argument("--version", action="version", version="%(prog)s 0.1.0")
    parser.parse_args(argv)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
