"""``exo warmup`` (exo_core.kernels): it builds every kernel the commands use, says so per group, and is
idempotent: after it, ``exo solve`` and closed-loop walks (what the planner and plant nodes run) compile
nothing, and a second ``exo warmup`` loads everything from the cache.

Each run uses its own empty ``NUMBA_CACHE_DIR``, so the cold compile (~20-45 s on 2 cores) is measured
here, never skipped by a warm tree. Verdicts count compiled kernels (Numba's cache statistics), not time.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from exo_core.kernels import GROUPS, Warmed, groups

ROOT = Path(__file__).resolve().parents[2]

#: What the commands and the nodes run, in one process after `exo warmup`: the compiled kernels counted.
WORKLOAD = """
import contextlib, io, json
from exo_cli.main import main
from exo_core.kernels import GROUPS, dispatchers
runs = [["solve", "--step-length", "0.5", "--step-duration", "0.45", "--json"],   # planner, plant, launch
        ["simulate", "--steps", "2", "--debounce", "0.002"],                     # the plant's walk
        ["simulate", "--steps", "2", "--sensors", "insole-200", "--brakes", "em-brake", "--policy",
         "predictive"]]
with contextlib.redirect_stdout(io.StringIO()):
    codes = [main(argv) for argv in runs]
compiled = {f"{g.name}.{d.__name__}": sum(d.stats.cache_misses.values())
            for g in GROUPS for d in dispatchers(g) if d.stats.cache_misses}
print(json.dumps({"codes": codes, "compiled": compiled}))
"""


def exo(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "exo_cli.main", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=900, env=env)


@pytest.mark.slow
def test_warmup_builds_every_kernel_the_commands_use_and_is_idempotent(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    cold = exo("warmup", env=env)
    assert cold.returncode == 0 and cold.stderr == "", cold.stderr
    lines = cold.stdout.splitlines()
    assert [line.split(": ")[1] for line in lines[:-1]] == [g.title for g in GROUPS], cold.stdout
    assert all("compiling... compiled" in line for line in lines[:-1]), cold.stdout
    assert str(tmp_path / "numba") in lines[-1], cold.stdout

    p = subprocess.run([sys.executable, "-c", WORKLOAD], cwd=ROOT, capture_output=True, text=True,
                       timeout=900, env=env)
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout.splitlines()[-1])
    assert result["codes"][:2] == [0, 0], result  # (the predictive walk on these devices may fall)
    assert result["compiled"] == {}, f"compiled after exo warmup (add them to a group's warmup): {result}"

    warm = exo("warmup", "--check", env=env)
    assert warm.returncode == 0, warm.stdout + warm.stderr
    assert all("loading... " in line and "loaded from the cache" in line
               for line in warm.stdout.splitlines()[:-1]), warm.stdout
    assert " 0 kernels compiled" in warm.stdout.splitlines()[-1], warm.stdout
    print(f"\n{cold.stdout}{warm.stdout}", end="")


def test_groups_are_named_and_unknown_ones_refused() -> None:
    assert [g.name for g in groups()] == ["flow", "double-support", "plant"]
    assert [g.name for g in groups(["plant", "flow"])] == ["flow", "plant"]
    with pytest.raises(ValueError, match="unknown kernel group 'fast'"):
        groups(["fast"])
    p = subprocess.run([sys.executable, "-m", "exo_cli.main", "warmup", "fast"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "unknown kernel group 'fast'" in p.stderr and "Traceback" not in p.stderr


def test_a_group_summary_says_compiled_or_loaded() -> None:
    flow = GROUPS[0]
    assert str(Warmed(flow, 12, 0, 14.13, None)) == \
        "single-support flow (gait solver): compiled 12 kernels in 14.13 s"
    assert Warmed(flow, 0, 4, 0.071, "/c").summary == "4 kernels loaded from the cache in 0.07 s"
    assert Warmed(flow, 1, 1, 1.0, "/c").summary == "compiled 1 kernel (1 loaded from the cache) in 1.00 s"
