"""``exo warmup``: build the Numba cache of every compiled kernel, so later commands and nodes start warm.

Compiles (or loads from the cache) each kernel group of ``exo_core.kernels`` and prints one line per group:
what it holds, how many kernels were compiled or loaded, and how long it took; then where the cache is.
``make venv`` runs it after each install of the project (a fresh one compiles everything; after an edit of a
kernel module, that module's kernels). Cold: ~35-45 s on 2 cores; warm: about a second. With the cache warm,
``exo solve`` and the nodes of ``exo launch`` compile nothing. The cache belongs to the copy of the package
this command imports (the installed one for ``.venv/bin/exo``) and to ``$NUMBA_CACHE_DIR`` if set.
``--check``: exit 1 if anything had to be compiled (the cache was cold).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any


def add_parsers(sub: Any) -> None:
    """Register ``exo warmup`` on the ``exo`` subparsers object."""
    from exo_core.kernels import NAMES

    p = sub.add_parser("warmup", help="compile every Numba kernel into the cache (make venv runs it)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("groups", nargs="*", metavar="GROUP",
                   help=f"kernel groups to warm: {', '.join(NAMES)} (default: all)")
    p.add_argument("--check", action="store_true",
                   help="exit 1 if a kernel had to be compiled (the cache was not warm)")
    p.set_defaults(func=cmd_warmup)


def cmd_warmup(args: argparse.Namespace) -> int:
    """``exo warmup`` (module docstring): 0 done (1 with ``--check`` if something was compiled)."""
    from exo_core.kernels import groups, warm

    try:
        groups(args.groups or None)
    except ValueError as exc:
        print(f"exo warmup: error: {exc}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    compiled = loaded = 0
    caches: list[str] = []
    for done in warm(args.groups or None,
                     report=lambda g, cached: print(f"exo warmup: {g.title}: "
                                                    f"{'loading' if cached else 'compiling'}... ",
                                                    end="", flush=True)):
        print(done.summary, flush=True)
        compiled, loaded = compiled + done.compiled, loaded + done.loaded
        if done.cache and done.cache not in caches:
            caches.append(done.cache)
    print(f"exo warmup: {compiled} kernels compiled, {loaded} loaded, in {time.monotonic() - t0:.1f} s; "
          f"cache: {', '.join(caches) or 'none reported'}")
    return 1 if args.check and compiled else 0
