"""Why the swing ankle dips below the ground just before touchdown, and what would lift it (issue 17).

§3.3 calls a gait admissible only if "the swing leg moves over the ground for 0 < t < T". Every gait
solved here fails that by 1-2 mm just before touchdown, under every reading of the paper
(:mod:`exo_core.studies.readings`). :func:`touchdown` measures a solved gait's dip and how the swing
ankle arrives. With both legs straight at T (the paper's boundary configurations, §3.1) and angles
from the upward vertical, the swing ankle's vertical velocity at T is exactly::

    v(T) = sin(alpha) [l_s (q1' + q4') + l_t (q2' + q3')]     sin(alpha) = L / (2 l)

(q1, q2 the stance shin and thigh, q3, q4 the swing thigh and shin). The ankle is at its ground height at
T, so it can have been above the ground just before only if v(T) <= 0: the foot must come *down* onto the
ground. v(T) > 0 forces a dip, however small the tolerance. The BVP fixes the five angles at T and leaves
every rate free, so nothing in the paper's statement of the problem keeps v(T) <= 0.

:func:`run_clearance` solves both walkers under each :data:`VARIANTS` entry at (0.5 m, 0.5 s) and
(0.5 m, 0.45 s) on the studies' task backend (all cores, Dask, resumable) and reports the dip, v(T) and
its terms, and the energies::

    rows = run_clearance(ModelParams())
    holding(rows)                # the rows where the clearance holds for both walkers (none, here)

The variants are issue 17's two remaining questions and one answer, each labelled with what it is:

* the COP law (``psi_mid``, :attr:`~exo_core.model.params.Foot.psi_mid`): eq. (16) is called a
  polynomial "of fourth order", but its five conditions give the cubic 3s^2 - 2s^3. A genuine quartic
  needs another fifth condition: psi(1/2) from 0.3125 to 0.6875 (the whole range in which the COP only
  moves forward). The text gives no other value, so these are a *sensitivity*, not readings;
* the boundary configuration (``trunk_angle``): legs straight and "the torso slightly inclined forward
  (q5(0) = -3 deg)". The straight legs are stated; the lean's sign is a reading (``exo readings``), its
  magnitude a *sensitivity*: upright, -6 and -10 deg;
* and, as *another model* than the paper's, what would lift the foot (``knee_flexion``): both knees bent
  5, 10 or 15 deg at both boundary configurations (:class:`BentKneeSolver`), for the biped alone only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from exo_core.common.config import to_mapping
from exo_core.common.errors import ExoError
from exo_core.gait.solver import (
    GaitResult,
    GaitSolver,
    GaitSpec,
    SolverOptions,
    Touchdown,
    compare,
    touchdown,
)
from exo_core.model.biped import Array, Case
from exo_core.model.params import ModelParams
from exo_core.studies.backend import Backend, Task, run_rows
from exo_core.studies.readings import DURATIONS, STEP_LENGTH, write_rows

STORE_NAME = "clearance.jsonl"
NO_EXO = "not solved: the exoskeleton's stance knee is locked straight (eq. 14); a bent one is another model"


@dataclass(frozen=True)
class Variant:
    """One change to this project's reading: ``field`` (``psi_mid``, ``trunk_angle`` or ``knee_flexion``,
    deg) set to ``value``; ``kind`` says what it is (``ours``, ``sensitivity``, ``other model``) and
    ``why`` where it comes from."""

    name: str
    field: str
    value: float
    kind: str
    why: str


_PSI = ("eq. (16) as a genuine quartic: psi(1/2) = {:g} instead of 1/2 (the text gives no other value; "
        "within the range where the COP only moves forward)")
_LEAN = "the boundary trunk angle's magnitude: {:g} deg instead of the printed -3 deg"
_KNEE = ("both knees flexed {:g} deg at both boundary configurations instead of straight (§3.1 says "
         "straightened; a human knee is almost extended at heel contact and flexes 15-20 deg by the end of "
         "the contact phase: podiapaedia.org, 'Angular kinematics of gait'): the biped alone only, the "
         "exoskeleton's knee is locked straight (eq. 14)")

#: This project's reading first, then the ψ law, the boundary trunk angle and the bent boundary knees (see
#: the module docstring).
VARIANTS: tuple[Variant, ...] = (
    Variant("ours", "psi_mid", 0.5, "ours", "docs/model.md: psi(1/2) = 1/2, trunk -3 deg, legs straight"),
    *(Variant(f"psi_mid={v:g}", "psi_mid", v, "sensitivity", _PSI.format(v))
      for v in (0.3125, 0.4, 0.6, 0.6875)),
    *(Variant(f"trunk_angle={v:g}", "trunk_angle", v, "sensitivity", _LEAN.format(v))
      for v in (0.0, -6.0, -10.0)),
    *(Variant(f"knee_flexion={v:g}", "knee_flexion", v, "other model", _KNEE.format(v))
      for v in (5.0, 10.0, 15.0)),
)
BY_NAME = {v.name: v for v in VARIANTS}


def variant(name: str) -> Variant:
    """The variant called ``name``; ExoError (one sentence) for an unknown one."""
    if name not in BY_NAME:
        raise ExoError(f"unknown clearance variant {name!r} (variants: {', '.join(BY_NAME)}).")
    return BY_NAME[name]


def apply(model: ModelParams, v: Variant, T: float) -> tuple[ModelParams, GaitSpec]:
    """The model and gait of a variant at (0.5 m, T) (a knee flexion changes neither: the solver)."""
    spec = GaitSpec(STEP_LENGTH, T)
    if v.field == "psi_mid":
        return replace(model, foot=replace(model.foot, psi_mid=v.value)), spec
    if v.field == "trunk_angle":
        return model, replace(spec, trunk_angle=v.value)
    return model, spec


class BentKneeSolver(GaitSolver):
    """The biped alone with both knees flexed ``knee_flexion`` rad at both boundary configurations (the
    paper's: 0, straight), the legs' hip-ankle lines at +-alpha_e, sin(alpha_e) = L / (2 l_e), l_e the
    hip-ankle distance of the bent leg: another boundary configuration than §3.1's, for the biped alone
    only (with the exoskeleton a bent stance knee would be locked bent, another model than eq. 14's)."""

    def __init__(self, model: ModelParams, knee_flexion: float, options: SolverOptions | None = None) -> None:
        super().__init__(model, Case.ALONE, options)
        self.knee_flexion = knee_flexion

    def boundary(self, spec: GaitSpec, start: Array | None = None) -> tuple[Array, Array, Array]:
        """(q(0), p(0), p(T)) with both knees at ``knee_flexion`` (``start``: as GaitSolver's)."""
        if start is not None or self.knee_flexion == 0.0:
            return super().boundary(spec, start)
        k, ls, lt = self.knee_flexion, self.model.human.shin.length, self.model.human.thigh.length
        le = math.sqrt(ls * ls + lt * lt + 2.0 * ls * lt * math.cos(k))
        a = math.asin(spec.step_length / (2.0 * le))
        bs = math.asin(lt * math.sin(k) / le)  # the shin's angle to the hip-ankle line (law of sines)
        bt = k - bs  # the thigh's
        tr = math.radians(spec.trunk_angle)
        q0 = np.array([a - bs, a + bt, -a + bt, -a - bs, tr])
        qT = np.array([-a - bs, -a + bt, a + bt, a - bs, tr])
        return q0, q0.copy(), qT


def solve_variant(model: ModelParams, v: Variant, T: float, options: SolverOptions | None) -> dict[str, Any]:
    """One row: the variant, T, the economy, and per walker W, W_ss, W_ds (J), whether it solved, and
    its :class:`Touchdown` fields (``alone_v_T``, ...; NaN without a trajectory)."""
    m, spec = apply(model, v, T)
    results: dict[str, GaitResult | None]
    if v.field == "knee_flexion":  # the biped alone only (see BentKneeSolver)
        alone = BentKneeSolver(m, math.radians(v.value), options).solve(spec)
        results, economy = {"alone": alone, "exo": None}, math.nan
    else:
        c = compare(m, spec, options)
        results, economy = {"alone": c.alone, "exo": c.exo}, float(c.economy)
    row: dict[str, Any] = {"variant": v.name, "kind": v.kind, "T": T, "economy": economy}
    for case, res in results.items():
        if res is None:
            nan = {f"{case}_{k}": math.nan for k in ("W_ss", "W_ds", "W", *Touchdown.__dataclass_fields__)}
            row.update({f"{case}_ok": False, f"{case}_message": NO_EXO, **nan})
            continue
        row[f"{case}_ok"] = bool(res.success)
        for key in ("W_ss", "W_ds", "W"):
            row[f"{case}_{key}"] = float(getattr(res, key))
        td = touchdown(res, m)
        for key in Touchdown.__dataclass_fields__:
            row[f"{case}_{key}"] = math.nan if td is None else getattr(td, key)
        row[f"{case}_message"] = "" if res.success else res.message
    return row


def run_clearance(model: ModelParams, options: SolverOptions | None = None, *,
                  variants: Sequence[Variant] = VARIANTS, durations: Sequence[float] = DURATIONS,
                  workers: int | None = None, dask: Any = None, backend: Backend | None = None,
                  progress: Callable[[int, int], None] | None = None, store_dir: str | Path | None = None,
                  restart: bool = False) -> list[dict[str, Any]]:
    """Every variant at each T of ``durations``; rows in that order, one task each (see
    :func:`exo_core.studies.backend.run_rows`; ``store_dir``: resumable, as ``run_readings``)."""
    tasks = [Task(f"{v.name}/{T:g}", solve_variant, (model, v, T, options))
             for v in variants for T in durations]
    fp = {"kind": "exo clearance", "format": 1, "variants": [v.name for v in variants],
          "durations": list(durations), "model": to_mapping(model),
          "options": to_mapping(options or SolverOptions())}
    return run_rows(tasks, store_path=None if store_dir is None else Path(store_dir) / STORE_NAME,
                    fingerprint=fp, restart=restart, progress=progress, backend=backend, workers=workers,
                    dask=dask)


def holds(row: Mapping[str, Any], case: str) -> bool:
    """The §3.3 clearance holds strictly (no dip at all) for ``case`` in ``row``."""
    return bool(row[f"{case}_ok"]) and row[f"{case}_dip"] > 0.0


def holding(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The rows where the clearance holds for both walkers."""
    return [r for r in rows if holds(r, "alone") and holds(r, "exo")]


def rising(rows: Sequence[Mapping[str, Any]]) -> tuple[int, int]:
    """(rising, solved): how many of the rows' single supports (both walkers) reach T with the swing ankle
    rising (``v_T`` > 0: a dip is forced), of how many solved (a finite ``v_T``); for the rows of this
    study and of :mod:`exo_core.studies.readings` alike."""
    v = [r[f"{w}_v_T"] for r in rows for w in ("alone", "exo")]
    return sum(1 for x in v if x > 0.0), sum(1 for x in v if math.isfinite(x))


COLUMNS = (["variant", "kind", "T", "economy"]
           + [f"{w}_{k}" for w in ("alone", "exo")
              for k in ("ok", "W_ss", "W_ds", "W", *Touchdown.__dataclass_fields__, "message")])


def write_clearance(rows: Sequence[Mapping[str, Any]], out_dir: str | Path) -> tuple[Path, Path]:
    """``clearance.csv`` and ``clearance.json`` in ``out_dir`` (:func:`.readings.write_rows`)."""
    variants = [{"name": v.name, "field": v.field, "value": v.value, "kind": v.kind, "why": v.why}
                for v in VARIANTS]
    return write_rows(rows, COLUMNS, out_dir, "clearance", {"variants": variants})
