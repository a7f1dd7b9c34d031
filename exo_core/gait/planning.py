"""Gait requests as the planner and plant nodes take them, and the solver cache that answers them.

:class:`GaitRequest` is the parameter table of a walk (step length and duration, trunk angle, payload,
exoskeleton on/off, model file); its fields reuse the ranges and descriptions of
:class:`~exo_core.gait.solver.GaitSpec` and :class:`~exo_core.model.params.Payload`, so a node's parameter
descriptors come from the same tables as the core's checks. :class:`GaitPlanner` solves a request,
warm-starting from the previous solution of the same walker, and says in one sentence why a request
cannot be walked (a value out of range, an unreadable model file, a step too long for the legs, a BVP
or double support that fails); it keeps the plan in force until a new one is adopted. Pure Python,
no ROS imports.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from exo_core.common.config import check, param, spec_of
from exo_core.common.errors import ExoError
from exo_core.gait.solver import GaitResult, GaitSolver, GaitSpec, SolverOptions
from exo_core.model.biped import Case
from exo_core.model.params import ModelParams, Payload, load_model


def _like(cls: Any, name: str, default: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with the :class:`~exo_core.common.config.ParamSpec` of ``cls.name`` (and its
    default)."""
    value = getattr(cls(), name) if default is dataclasses.MISSING else default
    return field(default=value, metadata={"spec": spec_of(cls, name)})


@dataclass(frozen=True)
class GaitRequest:
    """What walk is asked for: the gait (:class:`GaitSpec`) and the walker (model, payload, exoskeleton).

    Angles in radians (REP 103: these are node parameters); :attr:`spec` is the solver's, in degrees."""

    #: Parameters of earlier versions, refused with the hint (``exo_nodes.runtime.parameters``).
    RENAMED: ClassVar[dict[str, tuple[str, float]]] = {"trunk_angle": ("trunk_lean", math.pi / 180.0)}

    step_length: float = _like(GaitSpec, "step_length")
    step_duration: float = _like(GaitSpec, "step_duration")
    trunk_lean: float = param(math.radians(-3.0), "q5 at both boundary configurations (negative = leaning "
                              "forward; the gait spec's trunk_angle, in radians)", "rad", -math.pi / 4,
                              math.pi / 4)
    payload_mass: float = _like(Payload, "mass")
    exo: bool = param(True, "the human wears the exoskeleton (knee brakes); false: the biped alone")
    model: str = param("", "model YAML file (any subset of the model's fields); empty: the paper's Table 1")

    @property
    def spec(self) -> GaitSpec:
        """The gait part of the request."""
        return GaitSpec(self.step_length, self.step_duration, round(math.degrees(self.trunk_lean), 9))

    @property
    def case(self) -> Case:
        """EXO with the exoskeleton, else ALONE."""
        return Case.EXO if self.exo else Case.ALONE


@dataclass(frozen=True)
class PlannerOptions:
    """Solver options a planner node exposes besides the request (the plant takes friction from
    :class:`~exo_core.sim.plant.PlantConfig`)."""

    friction: float | None = _like(SolverOptions, "friction")


class GaitPlanner:
    """Solves :class:`GaitRequest` s; one :class:`GaitSolver` per walker, reused to warm-start."""

    def __init__(self) -> None:
        self._solvers: dict[tuple[str, float, Case, float | None], GaitSolver] = {}
        self._models: dict[str, ModelParams] = {}

    def model(self, request: GaitRequest) -> ModelParams:
        """The request's model (the file's, else the paper's) with its payload mass."""
        if request.model not in self._models:
            self._models[request.model] = load_model(request.model) if request.model else ModelParams()
        return self._models[request.model].with_payload(mass=request.payload_mass)

    def solver(self, request: GaitRequest, friction: float | None = None) -> GaitSolver:
        """The solver of the request's walker (created on first use)."""
        key = (request.model, request.payload_mass, request.case, friction)
        if key not in self._solvers:
            options = SolverOptions(friction=friction)
            self._solvers[key] = GaitSolver(self.model(request), request.case, options)
        return self._solvers[key]

    def solve(self, request: GaitRequest, friction: float | None = None) -> tuple[GaitSolver, GaitResult]:
        """The request's solver and solved gait (warm-started from that solver's last solution).

        Raises :class:`ExoError` with one sentence when the request cannot be walked.
        """
        check(request)
        solver = self.solver(request, friction)
        spec = request.spec
        spec.validate_for(solver.model)
        result = solver.solve(spec)
        if not result.success:
            raise ExoError(f"no gait at step_length {spec.step_length:g} m, step_duration "
                           f"{spec.step_duration:g} s ({request.case.value}): {result.message.rstrip('.')}.")
        return solver, result


def plan_summary(result: GaitResult) -> str:
    """One line: the case, L, T and the human's energy per step of a solved gait."""
    s = result.spec
    return (f"{result.case.value} plan at L = {s.step_length:g} m, T = {s.step_duration:g} s: "
            f"W_ss {result.W_ss:.2f} J, W_ds {result.W_ds:.2f} J, W {result.W:.2f} J per step")
