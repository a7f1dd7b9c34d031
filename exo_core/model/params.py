"""Physical parameters of the human, the exoskeleton, the payload and the feet.

Defaults are Table 1 of Aoustin & Formal'skii (2018) and the values quoted in its text
(payload m_p = 40 kg at s_P = 0.1 m; feet l_f = 0.04 m, L_f = 0.07 m, l_y = 0.07 m).

Decisions where the paper is ambiguous (also in the README, "Model and the choices we made"):

* **Inertia reference point.** Table 1 says the inertia moments are "with respect to the
  hip-joint for the trunk and thighs and to the knee-joint for the shins". That is
  impossible for the human shin (m_s s_s^2 = 0.483 kg m^2 > I_s = 0.0521) and for all three
  exoskeleton links (e.g. exo trunk m_3 s_3^2 = 1.125 > 0.3817): an inertia about a joint
  cannot be smaller than m s^2. The exoskeleton values are exactly uniform-rod centroidal
  values (m l^2 / 12: 0.0252, 0.0338, 0.375). We therefore offer two readings:

  - ``as_printed_where_possible`` (default): human thigh and trunk about the hip, as printed
    (centroidal = I - m s^2); human shin and every exoskeleton link about its own centre of
    mass, since the printed reading is impossible there;
  - ``centroidal``: every value about the link's own centre of mass.

  Energy figures are reported under both readings (``exo claims``).
* **Payload position.** "s_P is the distance between the hip-joint and the payload": we put a
  point mass on the trunk axis, s_P above the hip, rigidly attached to the trunk (a load carried
  on the trunk). Other placements are options (``trunk_axis`` or ``hip``).
* **Combination.** A human link and the exoskeleton link strapped to it are one rigid body:
  masses add, the centre of mass is the mass-weighted mean, the inertia about it follows from
  the parallel-axis theorem.
* **Pointed feet** (``feet: pointed``, :class:`FeetModel`). §2.3, last paragraph: in the authors'
  earlier work [25] the biped has no feet; it is described by "the same vector (1) of the
  generalized coordinates" and "the mathematical model is also the same (see matrix equation
  (2))", but with Gamma5 = Gamma6 = 0, and in the double support only hip and knee impulses. We
  follow that literally: the links, their lengths and inertias, A(x), h(x, xdot) and the contact
  Jacobians (of the shin's end point, the ankle joint of the flat-feet model) are unchanged; the
  shin keeps its length l_s and its end point touches the ground, i.e. the ankle height l_y is
  dropped (the walker stands l_y lower; the dynamics do not depend on the height of the hip, so
  nothing else changes). The foot geometry (``foot``) is then ignored: :attr:`ModelParams.contact_foot`
  is the zero foot (l_f = L_f = l_y = 0), the COP is the contact point, and the COP law's torque
  Gamma5 = l_x r_y + l_y r_x (eq. 17) and the ankle impulses of eqs. (22), (29) vanish.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum
from pathlib import Path
from typing import Any

import yaml

from exo_core.common.config import check, from_mapping, param, read_yaml, to_mapping
from exo_core.common.errors import ModelFileError, ParameterError


class InertiaReference(Enum):
    """How the inertia column of Table 1 is read (see module docstring)."""

    AS_PRINTED_WHERE_POSSIBLE = "as_printed_where_possible"
    CENTROIDAL = "centroidal"


class PayloadPlacement(Enum):
    """Where the payload point mass sits."""

    TRUNK_AXIS = "trunk_axis"  # on the trunk axis, ``offset`` above the hip, moves with the trunk
    HIP = "hip"  # at the hip joint (offset ignored)


class FeetModel(Enum):
    """Which feet the walker has (see module docstring, "Pointed feet")."""

    FLAT = "flat"  # massless flat feet with the COP law of eqs. (15)-(17) (the paper's model)
    POINTED = "pointed"  # point contact at the shin's end, no ankle torques (the authors' earlier model [25])


@dataclass(frozen=True)
class Segment:
    """One link: mass, length, inertia moment (reference point per InertiaReference), CoM."""

    mass: float = param(1.0, "link mass", "kg", 0.0, 500.0)
    length: float = param(0.5, "link length (joint to joint)", "m", 0.0, 3.0, lo_open=True)
    inertia: float = param(0.01, "inertia moment from Table 1 (see inertia_reference)", "kg*m^2", 0.0, 100.0)
    com: float = param(0.25, "distance from the proximal joint (hip, or knee for shins) to the CoM", "m",
                       0.0, 3.0)


@dataclass(frozen=True)
class Body:
    """The three link types of one body (human or exoskeleton); both legs are identical."""

    shin: Segment = param(Segment(), "shin (knee to ankle)")
    thigh: Segment = param(Segment(), "thigh (hip to knee)")
    trunk: Segment = param(Segment(), "trunk, head included (hip upwards)")


HUMAN = Body(
    shin=Segment(mass=4.6, length=0.55, inertia=0.0521, com=0.324),
    thigh=Segment(mass=8.6, length=0.45, inertia=0.75, com=0.18),
    trunk=Segment(mass=48.6, length=0.75, inertia=11.3, com=0.386),
)

EXOSKELETON = Body(
    shin=Segment(mass=1.0, length=0.55, inertia=0.0260, com=0.27),
    thigh=Segment(mass=2.0, length=0.45, inertia=0.0354, com=0.225),
    trunk=Segment(mass=8.0, length=0.75, inertia=0.3817, com=0.375),
)


@dataclass(frozen=True)
class Payload:
    """The carried load, a point mass."""

    mass: float = param(40.0, "payload mass m_p", "kg", 0.0, 200.0)
    offset: float = param(0.1, "distance s_P from the hip joint to the payload", "m", 0.0, 1.5)
    placement: PayloadPlacement = param(PayloadPlacement.TRUNK_AXIS, "where the payload sits")


@dataclass(frozen=True)
class Foot:
    """Massless flat foot geometry (Fig. 4) and the COP law end points."""

    heel: float = param(0.04, "l_f: heel to the ankle's projection on the sole (COP start)", "m", 0.0, 0.3)
    cop_end: float = param(0.07, "L_f: ankle projection to the COP at the end of single support", "m",
                           0.0, 0.4)
    ankle_height: float = param(0.07, "l_y: height of the ankle joint above the sole", "m", 0.0, 0.3)
    psi_mid: float = param(0.5, "psi(1/2): the fraction of its travel the COP has made at mid single "
                           "support, eq. (16)'s fifth condition; 0.5 as printed (psi is then the cubic "
                           "3s^2 - 2s^3), another value gives the quartic through the same end conditions "
                           "(monotone within the bounds)", "", 0.3125, 0.6875)

    @property
    def psi_quartic(self) -> float:
        """c in psi(s) = 3 s^2 - 2 s^3 + c s^2 (1 - s)^2, the quartic of eq. (16) with psi(1/2) = ``psi_mid``
        (0 as printed)."""
        return 16.0 * (self.psi_mid - 0.5)


@dataclass(frozen=True)
class ModelParams:
    """Everything physical about the walker: human, exoskeleton, payload, feet, gravity."""

    human: Body = param(HUMAN, "human links (Table 1, upper half)")
    exo: Body = param(EXOSKELETON, "exoskeleton links (Table 1, lower half)")
    payload: Payload = param(Payload(), "carried load")
    foot: Foot = param(Foot(), "massless feet")
    gravity: float = param(9.81, "gravitational acceleration", "m/s^2", 0.0, 30.0, lo_open=True)
    inertia_reference: InertiaReference = param(InertiaReference.AS_PRINTED_WHERE_POSSIBLE,
                                                "reading of Table 1's inertia column")
    feet: FeetModel = param(FeetModel.FLAT, "flat (massless feet, COP law, ankle torques) or pointed (point "
                            "contact at the shin's end, no ankle torques; the foot geometry is then ignored)")

    def __post_init__(self) -> None:
        check(self)
        for name, body in (("human", self.human), ("exo", self.exo)):
            for part in ("shin", "thigh", "trunk"):
                seg: Segment = getattr(body, part)
                if seg.com > seg.length and part != "trunk":
                    raise ParameterError(
                        f"{name}.{part}.com must be in [0, {seg.length:g}] m (the link length), "
                        f"got {seg.com:g}.")
        for part in ("shin", "thigh"):
            h, e = getattr(self.human, part).length, getattr(self.exo, part).length
            if abs(h - e) > 1e-9:
                raise ParameterError(
                    f"exo.{part}.length must equal human.{part}.length ({h:g} m): the exoskeleton has the "
                    f"human's shape and its joints coincide with the human's, got {e:g}.")
        if self.foot.heel + self.foot.cop_end <= 0.0 and not self.pointed_feet:
            raise ParameterError("foot.heel + foot.cop_end must be > 0 m (the COP must travel along "
                                 "the sole), or feet must be 'pointed'.")

    @property
    def pointed_feet(self) -> bool:
        """True for the pointed-feet model (no ankle torques, point contact at the shin's end)."""
        return self.feet is FeetModel.POINTED

    @property
    def contact_foot(self) -> Foot:
        """The foot geometry the mechanics sees: ``foot`` with flat feet; with pointed feet the zero foot
        (l_f = L_f = l_y = 0: the contact point is the shin's end, on the ground, and it is the COP)."""
        return POINT_FOOT if self.pointed_feet else self.foot

    @property
    def leg_length(self) -> float:
        """Hip to ankle with the knee straight, m."""
        return self.human.shin.length + self.human.thigh.length

    def with_payload(self, mass: float | None = None, offset: float | None = None) -> ModelParams:
        """A copy with another payload mass and/or position."""
        p = self.payload
        return replace(self, payload=replace(p, mass=p.mass if mass is None else mass,
                                             offset=p.offset if offset is None else offset))

    def with_exo_scale(self, scale: float) -> ModelParams:
        """A copy whose exoskeleton link masses and inertias are multiplied by ``scale``."""
        if not (scale >= 0.0):
            raise ParameterError(f"exo mass scale must be in [0, inf), got {scale!r}.")
        parts = {k: replace(getattr(self.exo, k), mass=getattr(self.exo, k).mass * scale,
                            inertia=getattr(self.exo, k).inertia * scale) for k in ("shin", "thigh", "trunk")}
        return replace(self, exo=Body(**parts))


#: The foot of :attr:`ModelParams.contact_foot` with pointed feet: no heel, no toe, no ankle height.
POINT_FOOT = Foot(heel=0.0, cop_end=0.0, ankle_height=0.0)


def centroidal_inertia(seg: Segment, about_joint: bool) -> float:
    """Inertia about the segment's own CoM, from a Table-1 value about the joint or the CoM."""
    if about_joint:
        return seg.inertia - seg.mass * seg.com**2
    return seg.inertia


def printed_reading_possible(seg: Segment) -> bool:
    """True when the Table-1 value can be an inertia about the joint (I >= m s^2)."""
    return seg.inertia >= seg.mass * seg.com**2


def load_model(path: str | Path) -> ModelParams:
    """Read a model YAML (any subset of the fields of :class:`ModelParams`; the rest default).

    Raises :class:`ModelFileError` for an unreadable file and :class:`ParameterError`
    for a value out of range.
    """
    p = Path(path)
    data = read_yaml(p, ModelFileError, "model file")
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ModelFileError(f"model file {p} must hold a mapping of model fields, "
                             f"not {type(data).__name__}.")
    try:
        return model_from_mapping(data)
    except ParameterError as exc:
        raise ParameterError(f"{p}: {exc}") from None


def model_from_mapping(data: dict[str, Any]) -> ModelParams:
    """Build :class:`ModelParams` from a nested mapping, starting from the paper's values."""
    base = to_mapping(ModelParams())
    merged = _deep_merge(base, data)
    model: ModelParams = from_mapping(ModelParams, merged)
    return model


def model_to_yaml(model: ModelParams) -> str:
    """The model as YAML text that :func:`load_model` reads back."""
    return yaml.safe_dump(to_mapping(model), sort_keys=False)


def _deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if k in out and isinstance(out[k], dict) and isinstance(v, dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out
