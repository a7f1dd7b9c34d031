"""The argument parser of every exo command line (``exo``, and the nodes that take options of their own):
argparse with one-line errors (``prog: error: ...``, exit 2) instead of usage dumps."""

from __future__ import annotations

import argparse
from typing import NoReturn


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of usage dumps."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
