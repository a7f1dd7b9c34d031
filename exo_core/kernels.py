"""The compiled (Numba ``cache=True``) kernels, by group: compile them ahead, or load them from the cache.

Numba compiles a kernel at its first call and, with ``cache=True``, keeps the machine code in a cache
(``__pycache__`` next to the source, or ``$NUMBA_CACHE_DIR``) that later processes load in milliseconds.
Compiling all of them takes ~20-40 s on 2 cores (far more on a loaded host), so ``exo warmup`` (run by
``make venv`` once per install) builds the cache, and a node loads its groups before it is constructed,
with one status line per group (``exo_nodes.runtime.startup``)::

    from exo_core.kernels import GROUPS, warm
    for done in warm(report=lambda g, cached: print(g.title, "loading" if cached else "compiling")):
        print(done)                      # "single-support flow: compiled 5 kernels in 12.4 s"

The cache is keyed by the source file's path and its content (a SHA-256 since numba 0.68): an installed copy
and the source tree have a cache each; a reinstall keeps the installed one valid (pip leaves the cache
files in ``__pycache__``), an edit of a kernel module invalidates that module's entries. ``GROUPS`` lists
every kernel the commands and nodes call from Python (a test checks that after :func:`warm` the gait solves
and closed-loop walks of ``exo solve`` and ``exo simulate`` compile nothing).
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from types import ModuleType
from typing import Any


@dataclass(frozen=True)
class KernelGroup:
    """The kernels of one module: ``name`` (as ``exo warmup`` and the nodes call it), ``title`` (what they
    compute), ``module`` (dotted name) and its ``warmup`` function (calls each kernel once)."""

    name: str
    title: str
    module: str
    warmup: str = "warmup"

    def load(self) -> ModuleType:
        """The group's module (importing it compiles nothing)."""
        return importlib.import_module(self.module)


GROUPS: tuple[KernelGroup, ...] = (
    KernelGroup("flow", "single-support flow (gait solver)", "exo_core.dynamics.fastflow"),
    KernelGroup("double-support", "double-support minimisation (gait solver)", "exo_core.dynamics.fastds"),
    KernelGroup("plant", "simulated plant", "exo_core.sim.fastplant"),
)
NAMES = tuple(g.name for g in GROUPS)


@dataclass(frozen=True)
class Warmed:
    """What :func:`warm` did for one group: kernels ``compiled`` and ``loaded`` from the cache, in
    ``seconds``; ``cache`` the directory of the cache (None if Numba reports none)."""

    group: KernelGroup
    compiled: int
    loaded: int
    seconds: float
    cache: str | None

    @property
    def summary(self) -> str:
        """``compiled 12 kernels in 14.1 s`` or ``4 kernels loaded from the cache in 0.07 s``."""
        if self.compiled:
            how = f"compiled {self.compiled} kernel{'s' * (self.compiled != 1)}"
            how += f" ({self.loaded} loaded from the cache)" if self.loaded else ""
        else:
            how = f"{self.loaded} kernel{'s' * (self.loaded != 1)} loaded from the cache"
        return f"{how} in {self.seconds:.2f} s"

    def __str__(self) -> str:
        return f"{self.group.title}: {self.summary}"


def groups(names: Iterable[str] | None = None) -> list[KernelGroup]:
    """The groups of ``names`` (None: all), in :data:`GROUPS` order; ValueError names an unknown one."""
    if names is None:
        return list(GROUPS)
    wanted = set(names)
    unknown = sorted(wanted - set(NAMES))
    if unknown:
        raise ValueError(f"unknown kernel group {unknown[0]!r} (known: {', '.join(NAMES)}).")
    return [g for g in GROUPS if g.name in wanted]


def dispatchers(group: KernelGroup) -> list[Any]:
    """The Numba dispatchers defined in the group's module (not those it imports)."""
    from numba.core.registry import CPUDispatcher

    module = group.load()
    return [obj for obj in vars(module).values()
            if isinstance(obj, CPUDispatcher) and getattr(obj, "__module__", None) == module.__name__]


def _counts(ds: Iterable[Any]) -> tuple[int, int]:
    """(compiled, loaded) signatures of the dispatchers so far in this process (Numba's cache stats)."""
    compiled = loaded = 0
    for d in ds:
        stats = d.stats
        compiled += sum(stats.cache_misses.values())
        loaded += sum(stats.cache_hits.values())
    return compiled, loaded


def compiled_so_far(names: Iterable[str] | None = None) -> int:
    """How many kernel signatures this process has compiled (not loaded from the cache) so far."""
    return sum(_counts(dispatchers(g))[0] for g in groups(names))


def is_cached(group: KernelGroup) -> bool | None:
    """True if every kernel of the group has a fresh entry in the cache (its index matches the source),
    False if one has none, None if that cannot be told (Numba internals changed). A hint for status lines:
    the cache may still lack a signature."""
    try:
        return all(bool(d._cache._cache_file._load_index()) for d in dispatchers(group))
    except Exception:  # noqa: BLE001 - internal API of numba 0.68; the hint is optional
        return None


def warm(names: Iterable[str] | None = None,
         report: Callable[[KernelGroup, bool | None], None] | None = None) -> Iterator[Warmed]:
    """Compile, or load from the cache, the kernels of each group of ``names`` (None: all), yielding one
    :class:`Warmed` per group. ``report(group, cached)`` is called before each (``cached``:
    :func:`is_cached`), to say what is about to take time."""
    every = [d for g in GROUPS for d in dispatchers(g)]  # a group's kernels call other groups' (gauss_solve)
    for group in groups(names):
        if report is not None:
            report(group, is_cached(group))
        before = _counts(every)
        t0 = time.monotonic()
        getattr(group.load(), group.warmup)()
        seconds = time.monotonic() - t0
        after = _counts(every)
        cache = next((str(d.stats.cache_path) for d in dispatchers(group)
                      if getattr(d.stats, "cache_path", None)), None)
        yield Warmed(group, after[0] - before[0], after[1] - before[1], seconds, cache)
