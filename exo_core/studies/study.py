"""The parameter sweeps of §5.2 and the paper's claims, checked against the solver.

:func:`paper_sweeps` lists the two sweeps of Figs. 10-12 (T from 0.40 to 0.52 s at L = 0.5 m; L from
0.40 to 0.52 m at T = 0.45 s). :func:`run_sweep` solves every point for both walkers by
continuation: each (case, sweep) chain starts at the point nearest the reference point
(L, T) = (0.5, 0.45) (where the solver's seeds reach the human-like branch, §5.1) and walks
outwards in both directions, every point warm-started from its neighbour. Chains are independent
tasks of :mod:`exo_core.studies.backend` (local processes by default, or a Dask cluster), so the numbers
do not depend on the backend or the worker count; with an output directory, finished chains are
kept on disk and an interrupted sweep resumes where it stopped.

A point the solver cannot follow is kept in the results with its status and message; nothing is
dropped. (With multiple shooting every point of the paper's sweeps has a human-like single
support: the biped-alone branch at L = 0.5 m continues to T = 0.52 s and beyond; an earlier
"fold near T = 0.5045 s" was a single-shooting stall. What fails, with the exoskeleton at
L = 0.40-0.42 m, is the double support.)

:func:`evaluate_claims` states each claim of the paper next to the reproduced numbers. Nothing is
tuned to make a claim pass.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from exo_core.common.config import check, json_value, read_json, to_mapping
from exo_core.common.errors import ExoError
from exo_core.gait.solver import (
    BVPResult,
    Comparison,
    GaitResult,
    GaitSolver,
    GaitSpec,
    SolverOptions,
    chain_order,
    compare,
)
from exo_core.model.biped import Case
from exo_core.model.params import ModelParams
from exo_core.studies.backend import Backend, Task, check_choice, run_rows
from exo_core.studies.status import check_reason

#: A sweep: name ("T" or "L") -> ordered (step_length, step_duration) points.
Sweeps = Mapping[str, Sequence[tuple[float, float]]]

#: Column order of sweep.csv / keys of sweep.json.
COLUMNS = ("case", "sweep", "step_length", "step_duration", "W_ss", "W_ds", "W", "status", "bvp_status",
           "admissible", "min_ground_reaction", "min_clearance", "friction_ss", "friction_ds", "message")

#: The paper's economy at L = 0.5 m, T = 0.5 s (§5.2), and the tolerance we call "reproduced".
PAPER_ECONOMY = 0.28
ECONOMY_TOLERANCE = 0.05

#: W_ds >> W_ss is read as W_ds > this factor times W_ss.
DS_DOMINANCE = 5.0

NAN = float("nan")


@dataclass(frozen=True)
class SweepPoint:
    """One solved (or failed) point of a sweep; energies in J per step, forces in N, lengths in m."""

    case: str  # "alone" / "exo"
    sweep: str  # "T" / "L"
    step_length: float
    step_duration: float
    W_ss: float
    W_ds: float
    W: float
    status: str  # GaitStatus value, or "error" if the solver raised
    bvp_status: str  # BVPStatus value
    admissible: bool
    min_ground_reaction: float  # min r_1y over single support
    min_clearance: float  # min swing-ankle height above l_y over 0 < t < T
    friction_ss: float  # max |r_x| / r_y over single support
    friction_ds: float  # max |I_x| / I_y over the three double-support sub-phases
    message: str

    @property
    def solved(self) -> bool:
        """True when the whole gait (BVP and double support) was found."""
        return self.status == "ok"


def point_from_result(case: str, sweep: str, res: GaitResult) -> SweepPoint:
    """The :class:`SweepPoint` row of one :class:`GaitResult`."""
    checks = {c.name: c.value for c in res.checks}
    fds = NAN
    if res.ds is not None and res.ds.success:
        vals = [float(v) for v in res.ds.friction_needed if not math.isnan(v)]
        fds = max(vals) if vals else NAN
    return SweepPoint(
        case=case, sweep=sweep, step_length=res.spec.step_length, step_duration=res.spec.step_duration,
        W_ss=float(res.W_ss), W_ds=float(res.W_ds), W=float(res.W), status=res.status.value,
        bvp_status=res.bvp.status.value, admissible=bool(res.admissible),
        min_ground_reaction=float(checks.get("min vertical ground reaction", NAN)),
        min_clearance=float(checks.get("min swing-foot clearance", NAN)),
        friction_ss=float(res.friction_needed_ss), friction_ds=fds, message=res.message)


def paper_sweeps() -> dict[str, list[tuple[float, float]]]:
    """The two sweeps of §5.2 as (step_length, step_duration) points, 13 each."""
    grid = [round(0.40 + 0.01 * i, 2) for i in range(13)]
    return {"T": [(0.5, t) for t in grid], "L": [(length, 0.45) for length in grid]}


# -- running ------------------------------------------------------------------------------------
def _spec(L: float, T: float, trunk_angle: float | None) -> GaitSpec:
    """The gait at (L, T) with the boundary trunk angle ``trunk_angle`` (None: the paper's)."""
    spec = GaitSpec(step_length=L, step_duration=T)
    return spec if trunk_angle is None else replace(spec, trunk_angle=trunk_angle)


def _solve_point(solver: GaitSolver, case: str, sweep: str, L: float, T: float,
                 warm: BVPResult | None, trunk_angle: float | None = None
                 ) -> tuple[SweepPoint, BVPResult | None]:
    """Solve one point; returns its row and the warm start for the next point of the chain."""
    spec = _spec(L, T, trunk_angle)
    try:
        res = solver.solve(spec, warm=warm)
    except ExoError:
        raise
    except Exception as exc:  # a numerical crash is recorded as a failed point, never dropped
        row = SweepPoint(case, sweep, L, T, NAN, NAN, NAN, "error", "error", False, NAN, NAN, NAN, NAN,
                         f"solver raised {type(exc).__name__}: {exc}")
        return row, warm
    nxt = res.bvp if res.bvp.success else warm
    return point_from_result(case, sweep, res), nxt


def _run_chain(model: ModelParams, options: SolverOptions | None, case: str, sweep: str,
               points: Sequence[tuple[float, float]], trunk_angle: float | None = None) -> list[SweepPoint]:
    """Solve one chain by continuation outwards from the point nearest the reference."""
    c = Case(case)
    start, upward, downward = chain_order(points)
    out: dict[int, SweepPoint] = {}
    row, ref_bvp = _solve_point(GaitSolver(model, c, options), case, sweep, *points[start], None, trunk_angle)
    out[start] = row
    for direction in (upward, downward):
        solver = GaitSolver(model, c, options)  # fresh per direction: depends only on the reference
        warm = ref_bvp
        for i in direction:
            out[i], warm = _solve_point(solver, case, sweep, *points[i], warm, trunk_angle)
    return [out[i] for i in range(len(points))]


def chain_task(model: ModelParams, options: SolverOptions | None, case: str, sweep: str,
               points: Sequence[tuple[float, float]], trunk_angle: float | None = None
               ) -> list[dict[str, Any]]:
    """One (case, sweep) chain as a task of :mod:`exo_core.studies.backend`: its rows as plain data."""
    return [asdict(p) for p in _run_chain(model, options, case, sweep, points, trunk_angle)]


#: Name of the resume file of a sweep in its output directory.
STORE_NAME = "sweep.jsonl"


def run_sweep(model: ModelParams, options: SolverOptions | None = None, workers: int | None = None,
              progress: Callable[[int, int], None] | None = None, sweeps: Sweeps | None = None,
              cases: Iterable[str] = ("alone", "exo"), dask: Any = None, backend: Backend | None = None,
              store_dir: str | Path | None = None, restart: bool = False,
              trunk_angle: float | None = None) -> list[SweepPoint]:
    """Solve every point of ``sweeps`` (default :func:`paper_sweeps`) for every case (``trunk_angle``:
    the boundary trunk angle, deg; None: the paper's).

    Each (case, sweep) chain is one task of :mod:`exo_core.studies.backend`: on ``backend`` if given, else
    on a Dask cluster if ``dask`` (a scheduler address or a Client) is given, else on ``workers``
    local processes (default ``os.cpu_count()``; ``workers=1`` runs in this process).
    ``progress(done, total)`` (points) is called in this process as chains finish. With
    ``store_dir``, each finished chain is appended to ``store_dir/sweep.jsonl`` and a rerun with
    the same arguments solves only the missing chains (other arguments: an error unless
    ``restart``). Rows come back ordered by case, sweep and point, and are identical whatever the
    backend and the worker count.
    """
    if options is not None and not isinstance(options, SolverOptions):
        raise ExoError("options must be a SolverOptions.")
    if options is not None:
        check(options)
    sw = dict(paper_sweeps() if sweeps is None else sweeps)
    case_list = list(cases)
    for c in case_list:
        if c not in ("alone", "exo"):
            raise ExoError(f"case must be 'alone' or 'exo', got {c!r}.")
    check_choice(workers, dask)
    for pts in sw.values():  # bad input fails here, not inside a worker
        for L, T in pts:
            _spec(L, T, trunk_angle).validate_for(model)
    chains = [(c, name, [(float(L), float(T)) for L, T in pts]) for c in case_list for name, pts in sw.items()
              if pts]
    fp: dict[str, Any] = {"kind": "exo sweep", "format": 1, "sweeps": [[c, n, p] for c, n, p in chains],
                          "model": to_mapping(model), "options": to_mapping(options or SolverOptions())}
    if trunk_angle is not None:
        fp["trunk_angle"] = trunk_angle
    # slow (alone) chains first so they do not end up last on a busy pool
    order = sorted(chains, key=lambda ch: (ch[0] != "alone", -len(ch[2])))
    tasks = [Task(f"{c}/{name}", chain_task, (model, options, c, name, pts, trunk_angle), len(pts))
             for c, name, pts in order]
    rows = run_rows(tasks, store_path=None if store_dir is None else Path(store_dir) / STORE_NAME,
                    fingerprint=fp, restart=restart, progress=progress, backend=backend, workers=workers,
                    dask=dask)
    by_key = {t.key: r for t, r in zip(tasks, rows, strict=True)}
    return [SweepPoint(**r) for c, name, _ in chains for r in by_key[f"{c}/{name}"]]


def headline_comparisons(model: ModelParams, options: SolverOptions | None = None,
                         trunk_angle: float | None = None) -> tuple[Comparison, Comparison]:
    """Both walkers at the stick-figure point (0.5, 0.45) and at the economy point (0.5, 0.5)
    (``trunk_angle``: as :func:`run_sweep`)."""
    return (compare(model, _spec(0.5, 0.45, trunk_angle), options),
            compare(model, _spec(0.5, 0.5, trunk_angle), options))


# -- files --------------------------------------------------------------------------------------
def write_sweep(points: Sequence[SweepPoint], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``sweep.csv`` and ``sweep.json`` into ``out_dir`` (created if needed).

    CSV: floats at full precision (``nan``, ``inf`` as Python prints them). JSON: a list of
    objects with the CSV's keys; NaN is ``null`` and an infinite value (e.g. the friction an impulse
    with zero normal part needs) is the string ``"inf"``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out / "sweep.csv", out / "sweep.json"
    rows = [asdict(p) for p in points]
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([repr(r[k]) if isinstance(r[k], float) else r[k] for k in COLUMNS])
    json_path.write_text(json.dumps([{k: json_value(r[k]) for k in COLUMNS} for r in rows], indent=1,
                                    allow_nan=False) + "\n", encoding="utf-8")
    return csv_path, json_path


def load_sweep(path: str | Path) -> list[SweepPoint]:
    """Read a ``sweep.json`` written by :func:`write_sweep` (``path``: the file or its directory)."""
    p, data = read_json(path, "sweep file", "sweep.json")
    if not isinstance(data, list):
        raise ExoError(f"sweep file {p} must hold a list of points.")
    kinds = {f.name: f.type for f in fields(SweepPoint)}
    out: list[SweepPoint] = []
    for i, row in enumerate(data):
        if not isinstance(row, dict) or set(row) != set(COLUMNS):
            raise ExoError(f"sweep file {p}: point {i} must have exactly the keys {', '.join(COLUMNS)}.")
        kw: dict[str, Any] = {}
        for k in COLUMNS:
            v = row[k]
            if kinds[k] in ("float", float):
                if v is None:
                    v = NAN
                elif isinstance(v, str) and v in ("inf", "-inf"):
                    v = float(v)
                elif isinstance(v, bool) or not isinstance(v, int | float):
                    raise ExoError(f"sweep file {p}: point {i} {k} must be a number, got {v!r}.")
                kw[k] = float(v)
            elif kinds[k] in ("bool", bool):
                if not isinstance(v, bool):
                    raise ExoError(f"sweep file {p}: point {i} {k} must be true or false, got {v!r}.")
                kw[k] = v
            else:
                if not isinstance(v, str):
                    raise ExoError(f"sweep file {p}: point {i} {k} must be a string, got {v!r}.")
                kw[k] = v
        out.append(SweepPoint(**kw))
    return out


# -- claims -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Claim:
    """One claim of the paper: what it says, whether we reproduce it (None: cannot tell), numbers."""

    name: str
    paper: str
    reproduced: bool | None
    numbers: str


def _where(p: SweepPoint) -> str:
    return f"L={p.step_length:g} T={p.step_duration:g}"


def _pairs(points: Sequence[SweepPoint], sweep: str | None = None, attr: str = "W"
           ) -> tuple[list[tuple[SweepPoint, SweepPoint]], list[tuple[float, float]]]:
    """(alone, exo) rows at the same point of the same sweep where both have a finite ``attr``; and the
    points where one of them has none (failed or missing)."""
    alone = {(p.sweep, p.step_length, p.step_duration): p for p in points if p.case == "alone"}
    exo = {(p.sweep, p.step_length, p.step_duration): p for p in points if p.case == "exo"}
    both: list[tuple[SweepPoint, SweepPoint]] = []
    failed: list[tuple[float, float]] = []
    for key in sorted(set(alone) | set(exo)):
        if sweep is not None and key[0] != sweep:
            continue
        a, e = alone.get(key), exo.get(key)
        if a is not None and e is not None and all(math.isfinite(getattr(r, attr)) for r in (a, e)):
            both.append((a, e))
        else:
            failed.append((key[1], key[2]))
    return both, failed


def _failed_text(points: Sequence[SweepPoint]) -> str:
    bad = [p for p in points if not p.solved]
    if not bad:
        return "no point failed"
    return "failed: " + "; ".join(f"{p.case} {p.sweep}-sweep {_where(p)} ({p.status})" for p in bad)


def _check_text(res: GaitResult) -> str:
    bad = [c for c in res.checks if not c.passed]
    if not res.checks:
        return f"{res.case.value}: no checks (gait not solved: {res.message})"
    if not bad:
        return f"{res.case.value}: all {len(res.checks)} checks pass"
    return f"{res.case.value}: " + check_reason(res.checks)


def evaluate_claims(model: ModelParams, points: Sequence[SweepPoint], headline: Comparison,
                    headline_T05: Comparison) -> list[Claim]:
    """The paper's claims (a)-(f) against ``points`` (a sweep) and the two headline comparisons.

    ``headline``: both cases at (0.5, 0.45); ``headline_T05``: at (0.5, 0.5).
    """
    claims: list[Claim] = []

    # (a) the human-like solution exists at the reference point
    parts = []
    for res in (headline.alone, headline.exo):
        f = res.bvp.features
        txt = f"{res.case.value}: {res.bvp.status.value}"
        if f is not None:
            txt += (f" (swing knee max {f.swing_knee_max:.1f} deg, stance knee "
                    f"[{f.stance_knee_min:.1f}, {f.stance_knee_max:.1f}] deg, trunk excursion "
                    f"{f.trunk_excursion:.1f} deg)")
        if not res.bvp.success:
            txt += f": {res.bvp.message}"
        parts.append(txt)
    claims.append(Claim(
        "a. human-like BVP solution at L=0.5 m, T=0.45 s",
        "for both walkers the BVP has a solution in which the swing leg bends the knee forward, the "
        "stance leg stays almost straight and the trunk oscillates slightly (§3.3, §5.1, Figs. 7-8)",
        bool(headline.alone.bvp.success and headline.exo.bvp.success), "; ".join(parts)))

    # (b) W_ss(exo) > W_ss(alone)
    both, failed = _pairs(points, attr="W_ss")
    holds = [(a, e) for a, e in both if e.W_ss > a.W_ss]
    ratios = [e.W_ss / a.W_ss for a, e in both if a.W_ss > 0]
    nums = (f"holds at {len(holds)}/{len(both)} points where both BVPs solved, {len(failed)} points where "
            "one did not")
    if ratios:
        nums += f"; W_ss(exo)/W_ss(alone) in [{min(ratios):.3f}, {max(ratios):.3f}]"
    viol = [a for a, e in both if not e.W_ss > a.W_ss]
    if viol:
        nums += "; fails at " + ", ".join(f"{p.sweep}-sweep {_where(p)}" for p in viol)
    claims.append(Claim(
        "b. W_ss(exo) > W_ss(alone) (where both BVPs solved)",
        "the single-support energy is higher with the exoskeleton (Fig. 10)",
        None if not both else len(holds) == len(both), nums))

    # (c) W_ds >> W_ss
    parts = []
    ok_all: bool | None = None
    for case in ("alone", "exo"):
        solved = [p for p in points if p.case == case and p.solved]
        if not solved:
            parts.append(f"{case}: no solved point")
            continue
        rs = [(p.W_ds / p.W_ss if p.W_ss > 0 else math.inf, p) for p in solved]
        good = sum(r > DS_DOMINANCE for r, _ in rs)
        rmin, pmin = min(rs, key=lambda x: x[0])
        parts.append(f"{case}: W_ds > {DS_DOMINANCE:g} W_ss at {good}/{len(solved)} solved points, "
                     f"min W_ds/W_ss = {rmin:.1f} at {pmin.sweep}-sweep {_where(pmin)}")
        ok_all = (ok_all is not False) and good == len(solved)
    claims.append(Claim(
        "c. W_ds >> W_ss (read: W_ds > 5 W_ss at the solved points)",
        "the double-support energy is much more than the single-support one, for both walkers (Figs. 10-11)",
        ok_all, "; ".join(parts)))

    # (d) W(exo) < W(alone) over each sweep
    parts = []
    ok_d: bool | None = None
    for sweep in sorted({p.sweep for p in points}, key=lambda s: (s != "T", s)):
        b, fl = _pairs(points, sweep)
        h = [(a, e) for a, e in b if e.W < a.W]
        econ = [(a.W - e.W) / a.W for a, e in b if a.W > 0]
        txt = f"{sweep}-sweep: holds at {len(h)}/{len(b)} solved, {len(fl)} failed"
        if econ:
            txt += f" (economy {100 * min(econ):.1f}..{100 * max(econ):.1f} %)"
        if fl:
            txt += " [failed at " + ", ".join(f"L={x:g} T={y:g}" for x, y in fl) + "]"
        parts.append(txt)
        if b:
            ok_d = (ok_d is not False) and len(h) == len(b)
    claims.append(Claim(
        "d. W(exo) < W(alone) over both sweeps (at the solved points)",
        "the biped with the exoskeleton spends less energy over T in [0.40, 0.52] s and L in [0.40, 0.52] m "
        "(Fig. 12)", ok_d, "; ".join(parts) + "; " + _failed_text(points)))

    # (e) economy at (0.5, 0.5)
    economy = headline_T05.economy
    if math.isnan(economy):
        h5 = (headline_T05.alone, headline_T05.exo)
        why = [f"{r.case.value}: {r.message}" for r in h5 if not r.success]
        claims.append(Claim("e. economy 28 % at L=0.5 m, T=0.5 s", "economy approximately 28 % (§5.2)", None,
                            "not computable: " + "; ".join(why)))
    else:
        a, e = headline_T05.alone, headline_T05.exo
        claims.append(Claim(
            "e. economy 28 % at L=0.5 m, T=0.5 s",
            f"(W_alone - W_exo) / W_alone approximately 28 % with a {model.payload.mass:g} kg payload (§5.2)",
            abs(economy - PAPER_ECONOMY) <= ECONOMY_TOLERANCE,
            f"economy = {100 * economy:.1f} % (paper 28 %, tolerance +-{100 * ECONOMY_TOLERANCE:g} points); "
            f"W_alone = {a.W:.1f} J (W_ss {a.W_ss:.1f} + W_ds {a.W_ds:.1f}), W_exo = {e.W:.1f} J "
            f"(W_ss {e.W_ss:.1f} + W_ds {e.W_ds:.1f})"))

    # (f) admissibility at the reference point
    claims.append(Claim(
        "f. admissible at L=0.5 m, T=0.45 s",
        "r_1y > 0, swing foot above the ground for 0 < t < T, swing knee bends forward (§3.3, §5.1)",
        bool(headline.alone.admissible and headline.exo.admissible),
        "; ".join(_check_text(r) for r in (headline.alone, headline.exo))))
    return claims


def claims_to_json(claims: Sequence[Claim]) -> list[dict[str, Any]]:
    """Plain dicts (for ``json.dumps``)."""
    return [asdict(c) for c in claims]


def claim_line(c: Claim) -> str:
    """One line: verdict, name, numbers."""
    verdict = {True: "REPRODUCED", False: "NOT REPRODUCED", None: "UNDETERMINED"}[c.reproduced]
    return f"{verdict:<15} {c.name}: {c.numbers}"
