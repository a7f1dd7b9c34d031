"""Which reading of the paper gives its ≈ 28 %? Every ambiguous choice, alone and in combination (issue 17).

Each :class:`Choice` is a question the paper leaves open, with the readings a reader could defend (the
first is this project's, docs/model.md); a *reading* picks one level of every choice. :func:`run_readings`
solves both walkers for every reading of the full factorial (2 x 2 x 3 x 2 x 2 = 48) at (0.5 m, 0.5 s) and
(0.5 m, 0.45 s), one task per (reading, T) on the studies' task backend (all cores, or Dask). Nothing is
tuned: the levels are the readings, not a fit::

    rows = run_readings(ModelParams())                # one row per (reading, T): economy, W_ss, W_ds, checks
    effects(rows, 0.5)                                # each choice's other levels alone, against ours
    near(rows, 0.5, target=0.28, within=0.02)         # the readings whose economy is within 2 points of 28 %

The choices (the levels' reasons are in :data:`CHOICES`):

* ``thigh_inertia``, ``trunk_inertia``: Table 1's "inertia w.r.t. the hip" for the human thigh and trunk,
  read about the hip (ours: centroidal = I - m s^2) or as centroidal. The human shin and every exoskeleton
  link have one reading only (about their joint is impossible: m s^2 exceeds the printed value), so they
  are not choices;
* ``payload``: the 40 kg point mass on the trunk axis 0.1 m above the hip (ours), at the hip, or 0.2 m up;
* ``lean``: the -3 deg trunk boundary angle as a forward lean (ours) or, with the opposite sign
  convention, a backward one (+3 deg in ours);
* ``foot``: l_f (heel) and L_f (COP end) as printed (0.04, 0.07 m) or swapped.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from exo_core.common.config import json_value, to_mapping
from exo_core.common.errors import ExoError
from exo_core.gait.solver import GaitSpec, SolverOptions, compare, touchdown
from exo_core.model.params import ModelParams, PayloadPlacement
from exo_core.studies.backend import Backend, Task, run_rows

#: The paper's headline: ≈ 28 % less energy with the exoskeleton carrying 40 kg, at (0.5 m, 0.5 s).
PAPER_ECONOMY = 0.28
STEP_LENGTH = 0.5
DURATIONS = (0.5, 0.45)  # s: the paper's headline step and the stick-figure one


@dataclass(frozen=True)
class Choice:
    """One ambiguous question: its ``name``, its readings (``levels``, ours first) and why each can be
    defended (``why``, by level)."""

    name: str
    levels: tuple[str, ...]
    why: Mapping[str, str]

    @property
    def default(self) -> str:
        return self.levels[0]


CHOICES: tuple[Choice, ...] = (
    Choice("thigh_inertia", ("about_hip", "centroidal"), {
        "about_hip": "Table 1 says 'w.r.t. the hip'; the value exceeds m s^2, so the reading is possible",
        "centroidal": "Table 1's exoskeleton column and the human shin can only be centroidal; one "
                      "convention for the whole table"}),
    Choice("trunk_inertia", ("about_hip", "centroidal"), {
        "about_hip": "Table 1 says 'w.r.t. the hip'; the value exceeds m s^2, so the reading is possible",
        "centroidal": "as the thigh: one convention for the whole table"}),
    Choice("payload", ("trunk_0.1", "hip", "trunk_0.2"), {
        "trunk_0.1": "Fig. 1b: on the trunk, a distance above the hip (0.1 m, our reading of the sketch)",
        "hip": "a backpack strapped to the exoskeleton's pelvis frame, as carried loads often are",
        "trunk_0.2": "Fig. 1b read as a load higher on the back"}),
    Choice("lean", ("forward", "backward"), {
        "forward": "q5 = -3 deg with angles counter-clockwise from the upward vertical: a forward lean "
                   "(§3.1)",
        "backward": "the same -3 deg with clockwise angles: a backward lean"}),
    Choice("foot", ("as_printed", "swapped"), {
        "as_printed": "Fig. 4: l_f = 0.04 m behind the ankle, L_f = 0.07 m ahead (the COP runs heel to toe)",
        "swapped": "l_f and L_f read the other way round on Fig. 4"}),
)
BY_NAME = {c.name: c for c in CHOICES}
Reading = dict[str, str]


def default_reading() -> Reading:
    """This project's reading (docs/model.md)."""
    return {c.name: c.default for c in CHOICES}


def check_reading(reading: Mapping[str, str]) -> Reading:
    """``reading`` completed with the defaults; ExoError (one sentence) for an unknown choice or level."""
    out = default_reading()
    for name, level in reading.items():
        if name not in BY_NAME:
            raise ExoError(f"unknown choice {name!r} (choices: {', '.join(BY_NAME)}).")
        if level not in BY_NAME[name].levels:
            levels = ", ".join(BY_NAME[name].levels)
            raise ExoError(f"choice {name} has no level {level!r} (levels: {levels}).")
        out[name] = level
    return out


def parse_reading(text: str) -> Reading:
    """``"payload=hip,lean=backward"`` as a reading (checked)."""
    pairs = [p.strip() for p in text.split(",") if p.strip()]
    bad = [p for p in pairs if p.count("=") != 1]
    if bad:
        raise ExoError(f"{bad[0]!r} is not CHOICE=LEVEL (e.g. payload=hip).")
    return check_reading(dict(p.split("=") for p in pairs))


def _centroidal(seg: Any) -> Any:
    """The segment whose 'about the hip' reading gives Table 1's value as its centroidal inertia."""
    return replace(seg, inertia=seg.inertia + seg.mass * seg.com ** 2)


def apply(model: ModelParams, reading: Mapping[str, str], T: float) -> tuple[ModelParams, GaitSpec]:
    """The model and gait of a reading at (0.5 m, T) (the defaults leave ``model`` as it is)."""
    r = check_reading(reading)
    human = model.human
    if r["thigh_inertia"] == "centroidal":
        human = replace(human, thigh=_centroidal(human.thigh))
    if r["trunk_inertia"] == "centroidal":
        human = replace(human, trunk=_centroidal(human.trunk))
    payload = model.payload
    if r["payload"] == "hip":
        payload = replace(payload, placement=PayloadPlacement.HIP)
    elif r["payload"] == "trunk_0.2":
        payload = replace(payload, offset=0.2, placement=PayloadPlacement.TRUNK_AXIS)
    foot = model.foot
    if r["foot"] == "swapped":
        foot = replace(foot, heel=model.foot.cop_end, cop_end=model.foot.heel)
    spec = GaitSpec(STEP_LENGTH, T)
    if r["lean"] == "backward":
        spec = replace(spec, trunk_angle=-spec.trunk_angle)
    return replace(model, human=human, payload=payload, foot=foot), spec


def _check(res: Any, name: str) -> Any:
    return next((c for c in res.checks if c.name == name), None)


def solve_reading(model: ModelParams, reading: Reading, T: float,
                  options: SolverOptions | None) -> dict[str, Any]:
    """One row: the reading, T, both walkers' W_ss, W_ds, W (J per step), the economy, and the checks
    that matter here (the exoskeleton's W_ss above the biped's; each walker's swing clearance, and its
    swing ankle's vertical velocity at touchdown ``v_T``: :func:`exo_core.gait.solver.touchdown`)."""
    m, spec = apply(model, reading, T)
    c = compare(m, spec, options)
    row: dict[str, Any] = {**reading, "T": T}
    for case, res in (("alone", c.alone), ("exo", c.exo)):
        row[f"{case}_ok"] = bool(res.success)
        for key in ("W_ss", "W_ds", "W"):
            row[f"{case}_{key}"] = float(getattr(res, key))
        clearance = _check(res, "min swing-foot clearance")
        row[f"{case}_clearance"] = None if clearance is None else bool(clearance.passed)
        row[f"{case}_clearance_min"] = float("nan") if clearance is None else float(clearance.value)  # m
        td = touchdown(res, m)  # the swing ankle's vertical velocity at T (> 0: a dip is forced)
        row[f"{case}_v_T"] = float("nan") if td is None else td.v_T  # m/s
        row[f"{case}_message"] = "" if res.success else res.message
    row["economy"] = float(c.economy)
    row["W_ss_exo_above_alone"] = bool(row["exo_W_ss"] > row["alone_W_ss"]) if c.alone.success \
        and c.exo.success else None
    return row


def readings(choices: Sequence[Choice] = CHOICES) -> list[Reading]:
    """The full factorial of ``choices`` (the others at their defaults), ours first."""
    names = [c.name for c in choices]
    return [{**default_reading(), **dict(zip(names, levels, strict=True))}
            for levels in itertools.product(*(c.levels for c in choices))]


STORE_NAME = "readings.jsonl"


def run_readings(model: ModelParams, options: SolverOptions | None = None, *,
                 points: Iterable[Reading] | None = None, durations: Sequence[float] = DURATIONS,
                 workers: int | None = None, dask: Any = None, backend: Backend | None = None,
                 progress: Callable[[int, int], None] | None = None, store_dir: str | Path | None = None,
                 restart: bool = False) -> list[dict[str, Any]]:
    """Every reading of ``points`` (default: the full factorial) at each T of ``durations``; rows in
    that order. One task per (reading, T), on ``backend``, else Dask (``dask``), else ``workers`` local
    processes. With ``store_dir`` each finished task is appended to ``store_dir/readings.jsonl`` and a
    rerun with the same arguments solves only the missing ones (other arguments: an error unless
    ``restart``)."""
    todo = [check_reading(r) for r in (points if points is not None else readings())]
    tasks = [Task(f"{i}/{T:g}", solve_reading, (model, r, T, options)) for i, r in enumerate(todo)
             for T in durations]
    fp = {"kind": "exo readings", "format": 1, "readings": todo, "durations": list(durations),
          "model": to_mapping(model), "options": to_mapping(options or SolverOptions())}
    return run_rows(tasks, store_path=None if store_dir is None else Path(store_dir) / STORE_NAME,
                    fingerprint=fp, restart=restart, progress=progress, backend=backend, workers=workers,
                    dask=dask)


def _is(row: Mapping[str, Any], reading: Mapping[str, str]) -> bool:
    return all(row[k] == v for k, v in reading.items())


#: The energies (J per step) :func:`effects` compares, per walker.
ENERGIES = tuple(f"{w}_{k}" for w in ("alone", "exo") for k in ("W", "W_ss", "W_ds"))


def effects(rows: Sequence[Mapping[str, Any]], T: float) -> list[dict[str, Any]]:
    """One-at-a-time: each choice's other levels with every other choice at ours, against ours at T: the
    economy and each walker's W, W_ss and W_ds (:data:`ENERGIES`), with their differences (``d_...``)."""
    base = default_reading()
    at = [r for r in rows if math.isclose(r["T"], T)]
    ref = next((r for r in at if _is(r, base)), None)
    if ref is None:
        raise ExoError(f"no row of this project's reading at T = {T:g} s.")
    out = []
    for c in CHOICES:
        for level in c.levels[1:]:
            row = next((r for r in at if _is(r, {**base, c.name: level})), None)
            if row is None:
                continue
            e = {"choice": c.name, "level": level, "economy": row["economy"],
                 "d_economy": row["economy"] - ref["economy"], "why": c.why[level]}
            for key in ENERGIES:
                e[key], e[f"d_{key}"] = row[key], row[key] - ref[key]
            out.append(e)
    return out


def near(rows: Sequence[Mapping[str, Any]], T: float, target: float = PAPER_ECONOMY,
         within: float = 0.02) -> list[Mapping[str, Any]]:
    """The rows at T whose economy is within ``within`` of ``target``, closest first."""
    at = [r for r in rows if math.isclose(r["T"], T) and math.isfinite(r["economy"])]
    return sorted((r for r in at if abs(r["economy"] - target) <= within),
                  key=lambda r: abs(r["economy"] - target))


def closest(rows: Sequence[Mapping[str, Any]], T: float, target: float = PAPER_ECONOMY) -> Mapping[str, Any]:
    """The row at T whose economy is closest to ``target``."""
    at = [r for r in rows if math.isclose(r["T"], T) and math.isfinite(r["economy"])]
    if not at:
        raise ExoError(f"no solved reading at T = {T:g} s.")
    return min(at, key=lambda r: abs(r["economy"] - target))


def label(row: Mapping[str, Any]) -> str:
    """The non-default levels of a row's reading (``ours`` when there are none)."""
    diff = [f"{c.name}={row[c.name]}" for c in CHOICES if row[c.name] != c.default]
    return ", ".join(diff) or "ours"


COLUMNS = ([c.name for c in CHOICES] + ["T", "economy"]
           + [f"{w}_{k}" for w in ("alone", "exo") for k in ("ok", "W_ss", "W_ds", "W", "clearance",
                                                               "clearance_min", "v_T", "message")]
           + ["W_ss_exo_above_alone"])


def write_rows(rows: Sequence[Mapping[str, Any]], columns: Sequence[str], out_dir: str | Path, stem: str,
               head: Mapping[str, Any]) -> tuple[Path, Path]:
    """``<stem>.csv`` and ``<stem>.json`` in ``out_dir`` (created): one line / object per row with
    ``columns``, NaN as empty (CSV) / null (JSON: :func:`~exo_core.common.config.json_value`); the JSON
    has ``head`` (what the rows mean) before them."""
    import csv
    import json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    with open(out / f"{stem}.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(columns))
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if isinstance(r[k], float) and not math.isfinite(r[k]) else r[k]
                        for k in columns})
    doc = {**head, "rows": [{k: json_value(r[k]) for k in columns} for r in rows]}
    (out / f"{stem}.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")
    return out / f"{stem}.csv", out / f"{stem}.json"


def write_readings(rows: Sequence[Mapping[str, Any]], out_dir: str | Path) -> tuple[Path, Path]:
    """``readings.csv`` and ``readings.json`` in ``out_dir`` (:func:`write_rows`), a row per (reading, T)."""
    choices = [{"name": c.name, "levels": list(c.levels), "default": c.default, "why": dict(c.why)}
               for c in CHOICES]
    head = {"choices": choices, "paper_economy": PAPER_ECONOMY}
    return write_rows(rows, COLUMNS, out_dir, "readings", head)


def claims_under(model: ModelParams, reading: Mapping[str, str], options: SolverOptions | None = None, *,
                 workers: int | None = None, dask: Any = None) -> list[Any]:
    """The paper's claims (:func:`exo_core.studies.study.evaluate_claims`: its sweeps of Figs. 10-12 and
    the headline points) under ``reading``, its boundary trunk angle included."""
    from exo_core.studies.study import evaluate_claims, headline_comparisons, run_sweep

    r = check_reading(reading)
    m, spec = apply(model, r, DURATIONS[0])
    lean = None if r["lean"] == BY_NAME["lean"].default else spec.trunk_angle
    points = run_sweep(m, options, workers=workers, dask=dask, trunk_angle=lean)
    return evaluate_claims(m, points, *headline_comparisons(m, options, trunk_angle=lean))
