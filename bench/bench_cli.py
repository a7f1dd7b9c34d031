"""Benchmark: start-up of the ``exo`` command line, ``exo --help`` and a warm ``exo solve`` (issue 14).

Wall time of a whole process, as a user meets it: the installed console script ``exo`` (``exo_cli.main``
imports only the chosen verb's command module), against the baseline measured in the same run and
interleaved with it: the same interpreter and the same installed code run the way ``exo_cli.main`` ran
before (its previous commit imported every command module eagerly and built the whole parser), i.e.
``python -P -c "... sys.exit(dispatch(build_parser(), sys.argv[1:]))" ARGS``, where ``build_parser()``
imports every command module and adds every verb. Both run from a temporary directory, so neither sees the
source tree. The commands: ``exo --help`` and ``exo solve --step-length 0.5 --step-duration 0.45`` (both
walkers); a bare ``python -P -c pass`` is timed with them (the floor). Each command runs once per variant
before the timed runs (a cold Numba cache is built there: ~30 s after a reinstall), and its output must be
byte for byte the baseline's. Targets: ``exo --help`` <= 0.3 s, ``exo solve`` <= 1.5 s (medians).

``--breakdown`` also times, in one process, where ``exo solve``'s time goes: importing its command
module, the exoskeleton walker's solve (the first one also loads the Numba kernels from the cache), the
biped alone's from its solution as ``compare`` does it (and from the cold seeds, for comparison), and
each again (in-process warm: the solve alone).

Run: ``.venv/bin/python bench/bench_cli.py [--repeat N] [--breakdown]`` from the repository root, after
``pip install .`` of the tree to be measured (it times the installed package; it warns when that differs
from the tree). Prints medians, their ratio and the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYTHON = Path(sys.executable)
EXO = PYTHON.parent / "exo"
#: The baseline: every command module imported and every verb added before parsing, as before.
BASELINE = ("import sys\nfrom exo_cli.main import build_parser, dispatch\n"
            "sys.exit(dispatch(build_parser(), sys.argv[1:]))")
#: What is timed: name -> (arguments of exo, target median in s).
COMMANDS = {"exo --help": (["--help"], 0.3),
            "exo solve --step-length 0.5 --step-duration 0.45": (["solve", "--step-length", "0.5",
                                                                  "--step-duration", "0.45"], 1.5)}
BREAKDOWN = """
import time
t0 = time.perf_counter()
import exo_cli.commands.solve
from exo_core.gait.solver import GaitSolver, GaitSpec, SolverOptions
from exo_core.model.biped import Case
from exo_core.model.params import ModelParams
t1 = time.perf_counter()
print(f"import exo_cli.commands.solve (numpy, scipy.optimize, numba, the solver): {t1 - t0:6.3f} s")
from exo_core.gait.solver import knee_free_start
spec, model = GaitSpec(0.5, 0.45), ModelParams()
for run in ("first (kernels loaded from the cache)", "again (in-process warm)"):
    t = time.perf_counter()
    exo = GaitSolver(model, Case.EXO, SolverOptions()).solve(spec)
    print(f"solve exo {run}: {time.perf_counter() - t:6.3f} s ({exo.status.value})")
    t = time.perf_counter()
    alone = GaitSolver(model, Case.ALONE, SolverOptions()).solve(spec, knee_free_start(exo.bvp))
    print(f"solve alone from the exo solution {run}: {time.perf_counter() - t:6.3f} s ({alone.status.value})")
    t = time.perf_counter()
    cold = GaitSolver(model, Case.ALONE, SolverOptions()).solve(spec)
    print(f"  (alone from the cold seeds instead: {time.perf_counter() - t:6.3f} s)")
"""


def timed(argv: list[str], cwd: str) -> tuple[float, subprocess.CompletedProcess[bytes]]:
    """(wall time in s, the finished process) of ``argv`` run in ``cwd``."""
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=cwd, capture_output=True, timeout=600)
    return time.perf_counter() - t0, proc


def variants(args: list[str]) -> dict[str, list[str]]:
    """The command lines timed for ``exo ARGS``: the console script, and the eager baseline."""
    return {"new": [str(EXO), *args], "baseline": [str(PYTHON), "-P", "-c", BASELINE, *args]}


def installed_matches_tree(cwd: str) -> bool:
    """Whether the installed ``exo_cli`` (what the console script runs) is the tree's."""
    code = "import exo_cli, pathlib; print(pathlib.Path(exo_cli.__file__).parent)"
    where = Path(subprocess.run([str(PYTHON), "-P", "-c", code], cwd=cwd, capture_output=True, text=True,
                                check=True).stdout.strip())
    return all((where / p.relative_to(ROOT / "exo_cli")).is_file()
               and (where / p.relative_to(ROOT / "exo_cli")).read_bytes() == p.read_bytes()
               for p in (ROOT / "exo_cli").rglob("*.py"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=10, help="timed runs per command and variant (default 10)")
    ap.add_argument("--breakdown", action="store_true", help="also where exo solve's time goes")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as cwd:
        if not installed_matches_tree(cwd):
            print("WARNING: the installed exo_cli is not the tree's (pip install . to measure the tree)")
        print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; {os.cpu_count()} cores")
        for name, (argv, _) in COMMANDS.items():  # warm-up: the Numba cache, and the outputs compared
            out = {v: timed(line, cwd)[1] for v, line in variants(argv).items()}
            for v, proc in out.items():
                assert proc.returncode == 0, f"{name} ({v}): exit {proc.returncode}: {proc.stderr[-500:]!r}"
            assert out["new"].stdout == out["baseline"].stdout, f"{name}: not the baseline's output"
        times: dict[tuple[str, str], list[float]] = {}
        floor: list[float] = []
        for i in range(args.repeat):
            floor.append(timed([str(PYTHON), "-P", "-c", "pass"], cwd)[0])
            for name, (argv, _) in COMMANDS.items():
                order = list(variants(argv).items())
                for v, line in order if i % 2 == 0 else order[::-1]:
                    times.setdefault((name, v), []).append(timed(line, cwd)[0])
        print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        print(f"\nmedians of {args.repeat} runs, interleaved (bare `python -P -c pass`: "
              f"{statistics.median(floor):.3f} s)")
        print(f"{'command':52s} {'new [s]':>8s} {'baseline [s]':>13s} {'ratio':>6s} {'target [s]':>11s}  met")
        for name, (_, target) in COMMANDS.items():
            new, base = statistics.median(times[name, "new"]), statistics.median(times[name, "baseline"])
            print(f"{name:52s} {new:8.3f} {base:13.3f} {new / base:6.2f} {target:11.1f}  "
                  f"{'yes' if new <= target else 'NO'}")
            print(f"{'':52s} range {min(times[name, 'new']):.3f}-{max(times[name, 'new']):.3f} / "
                  f"{min(times[name, 'baseline']):.3f}-{max(times[name, 'baseline']):.3f}")
        if args.breakdown:
            print("\nwhere exo solve's time goes (one process):")
            sys.stdout.flush()
            subprocess.run([str(PYTHON), "-P", "-c", BREAKDOWN], cwd=cwd, check=True)


if __name__ == "__main__":
    main()
