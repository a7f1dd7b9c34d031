"""Solved gaits and plant records as the values of the walking graph's messages (pure, no ROS imports).

Joints are named ``<leg>_<joint>`` (``left_hip``, ``left_knee``, ``left_ankle``, ``right_...``), the six
angles of eq. (4) per side: knee = flexion, hip = trunk minus thigh, ankle = the shin's absolute angle
(flat foot). The functions here return values by joint name; the nodes order them as
``exo_nodes.interfaces.walk.JOINT_NAMES``.

* :func:`reference_samples` — the single support of a solved gait on a given stance foot (the planner's
  ``exo/reference``); :func:`spec_from_reference` recovers the (L, T, trunk angle) of such a reference;
  :func:`reference_difference` compares two references.
* :func:`planned_ds` — the plan's double support as an :class:`~exo_core.sim.plant.AppliedDS` (no wait),
  :func:`ds_points` — an AppliedDS as the five points of the DS_POINTS layout.
* :func:`stick_segments` — the stick figure of a :class:`~exo_core.sim.plant.PlantSample`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from exo_core.common.types import JOINTS, Leg
from exo_core.gait.solver import GaitResult, GaitSpec
from exo_core.model.biped import D_MATRIX, Array, Case
from exo_core.sim.plant import AppliedDS, PlantSample

#: theta index (eq. 4: knee1, hip1, hip2, knee2, ankle1, ankle2) of each joint of leg 1 and leg 2.
_LEG1 = {"knee": 0, "hip": 1, "ankle": 4}
_LEG2 = {"knee": 3, "hip": 2, "ankle": 5}


def by_name(theta: Array, leg1: Leg) -> dict[str, Array]:
    """Rows of ``theta`` (6,) or (6, K) in the order of eq. (4), by joint name; leg 1 is ``leg1``."""
    out: dict[str, Array] = {}
    for leg, index in ((leg1, _LEG1), (leg1.other, _LEG2)):
        for joint in JOINTS:
            out[f"{leg.value}_{joint}"] = np.asarray(theta[index[joint]])
    return out


def joint_rates(v: Array, leg1: Leg) -> dict[str, float]:
    """Joint rates (rad/s) of a generalised velocity ``v`` (7,), by joint name."""
    return {k: float(x) for k, x in by_name(D_MATRIX.T @ np.asarray(v, float), leg1).items()}


@dataclass(frozen=True)
class ReferenceSamples:
    """A sampled single support: times (K,) s from its start, joint positions (rad) and velocities
    (rad/s) by joint name, each (K,)."""

    t: Array
    positions: dict[str, Array]
    velocities: dict[str, Array]


def reference_samples(result: GaitResult, stance: Leg = Leg.LEFT) -> ReferenceSamples:
    """The single support of ``result`` on the ``stance`` foot, at the trajectory's sample times."""
    traj = result.trajectory
    if traj is None:
        raise ValueError("the gait has no trajectory (it was not solved)")
    D = D_MATRIX[:5]
    return ReferenceSamples(np.asarray(traj.t, float), by_name(D.T @ traj.q.T, stance),
                            by_name(D.T @ traj.qdot.T, stance))


def spec_from_reference(ref: ReferenceSamples, leg_length: float, stance: Leg = Leg.LEFT,
                        digits: int = 9) -> GaitSpec:
    """The (L, T, trunk angle) of a reference of a walker with legs of ``leg_length`` (m).

    T is the last sample time; at t = 0 the stance ankle angle is alpha (sin alpha = L / (2 l)) and the
    hip angles are q5 - alpha (stance) and q5 + alpha (swing), so q5 is their mean. Rounded to
    ``digits`` decimals (a float round trip must not look like a new request).
    """
    s, w = stance.value, stance.other.value
    alpha = float(ref.positions[f"{s}_ankle"][0])
    trunk = 0.5 * float(ref.positions[f"{s}_hip"][0] + ref.positions[f"{w}_hip"][0])
    return GaitSpec(round(2.0 * leg_length * math.sin(alpha), digits), round(float(ref.t[-1]), digits),
                    round(math.degrees(trunk), digits))


def step_reference(step_length: float, step_duration: float, leg_length: float) -> ReferenceSamples:
    """The smallest reference that :func:`spec_from_reference` reads back as (L, T, trunk 0) for legs of
    ``leg_length`` (m): the start and end samples of a straight-legged stance on the left foot (what a
    scripted planner publishes for a brake logic that needs only the step)."""
    alpha = math.asin(min(1.0, step_length / (2.0 * leg_length)))
    start = {f"{leg.value}_{j}": 0.0 for leg in Leg for j in JOINTS}
    start.update(left_ankle=alpha, left_hip=-alpha, right_hip=alpha)
    positions = {name: np.array([value, value]) for name, value in start.items()}
    return ReferenceSamples(np.array([0.0, step_duration]), positions,
                            {name: np.zeros(2) for name in start})


def reference_difference(a: ReferenceSamples, b: ReferenceSamples) -> tuple[float, float]:
    """Largest differences (positions rad, velocities rad/s) between two references over the joints
    of ``a``, ``b`` interpolated at ``a``'s times (inf when a joint is missing or the durations differ)."""
    if set(a.positions) != set(b.positions) or abs(float(a.t[-1]) - float(b.t[-1])) > 1e-9:
        return math.inf, math.inf
    dp = max(float(np.abs(np.interp(a.t, b.t, b.positions[k]) - a.positions[k]).max()) for k in a.positions)
    dv = max(float(np.abs(np.interp(a.t, b.t, b.velocities[k]) - a.velocities[k]).max())
             for k in a.velocities)
    return dp, dv


def planned_ds(result: GaitResult) -> AppliedDS:
    """The plan's double support as the plant would apply it with the paper's brake timing (no wait):
    leg 1 trailing, times at T, the human's impulses only (with the exoskeleton the stance knee's
    impulse of T^- and the landing knee's of T^+ are the brakes')."""
    ds = result.ds
    if ds is None or not result.success:
        raise ValueError("the gait has no double support (it was not solved)")
    D = D_MATRIX
    im, ip = np.array(ds.impulses_minus, float), np.array(ds.impulses_plus, float)
    if result.case is Case.EXO:
        im[0], ip[3] = 0.0, 0.0
    th_p = D.T @ ds.v_plus
    T = result.spec.step_duration
    return AppliedDS(T, T, (D.T @ ds.v_before, D.T @ ds.v_minus, th_p, th_p, D.T @ ds.v_after), im, ip,
                     float(ds.energy_minus.sum()), 0.0, float(ds.energy_plus.sum()))


@dataclass(frozen=True)
class DSPoint:
    """One point of the DS_POINTS layout: joint rates (rad/s) and impulses (N*m*s) by joint name, and
    its time from the touchdown (s)."""

    name: str
    rates: dict[str, float]
    impulses: dict[str, float]
    time_from_start: float


DS_POINTS = ("before", "after_T_minus", "after_impact", "before_T_plus", "after_T_plus")


def ds_points(applied: AppliedDS, trailing: Leg) -> list[DSPoint]:
    """The five points of a double support (``trailing``: leg 1, the stance leg of the step that ended).

    Impulses on "after_T_minus" and "after_T_plus", zeros elsewhere; the wait until the push-off
    (``t_push_off - t_touchdown``, NaN while it has not happened) on the last two points.
    """
    wait = applied.t_push_off - applied.t_touchdown
    zeros = {k: 0.0 for k in by_name(np.zeros(6), trailing)}
    impulses = {"after_T_minus": applied.impulses_minus, "after_T_plus": applied.impulses_plus}
    out = []
    for i, name in enumerate(DS_POINTS):
        rates = {k: float(x) for k, x in by_name(np.asarray(applied.rates[i], float), trailing).items()}
        imp = (zeros if name not in impulses else
               {k: float(x) for k, x in by_name(np.asarray(impulses[name], float), trailing).items()})
        out.append(DSPoint(name, rates, imp, wait if i >= 3 else 0.0))
    return out


#: Segments of the stick figure: (from, to) point names of :attr:`PlantSample.points` per leg side.
_SEGMENTS = (("{s}_ankle", "{s}_knee"), ("{s}_knee", "hip"))


def stick_segments(sample: PlantSample) -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
    """The stick figure as (part, start, end) line segments in the world (x forward, y up; m):
    ``left`` / ``right`` leg segments (shin, thigh) and the ``trunk``."""
    p = sample.points
    out = []
    for leg in (Leg.LEFT, Leg.RIGHT):
        for a, b in _SEGMENTS:
            out.append((leg.value, p[a.format(s=leg.value)], p[b.format(s=leg.value)]))
    out.append(("trunk", p["hip"], p["trunk_top"]))
    return out
