"""Arguments shared by the ``exo`` commands: the one definition of the model options.

Every command that solves or walks a gait takes the same ``--model FILE``, ``--payload-mass KG``,
``--feet flat|pointed`` (``--pointed-feet``) and ``--friction MU``, added by :func:`add_model_args` and
read back by :func:`model_from_args`.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from exo_core.devices.profiles import profile_names
from exo_core.model.params import FeetModel, ModelParams, load_model


def add_model_args(p: argparse.ArgumentParser, *, payload_mass: bool = True) -> None:
    """``--model``, ``--payload-mass`` (unless the command has one of its own: ``payload_mass=False``),
    ``--feet`` / ``--pointed-feet`` and ``--friction`` on ``p``."""
    p.add_argument("--model", metavar="FILE",
                   help="model YAML: any subset of the fields (default: the paper's; docs/usage.md)")
    if payload_mass:
        p.add_argument("--payload-mass", type=float, metavar="KG",
                       help="override the model's payload mass, kg")
    p.add_argument("--feet", choices=[f.value for f in FeetModel], default=None,
                   help="flat: massless flat feet with the COP law (the paper's model); pointed: point "
                        "contact, no ankle torques (the authors' earlier model). Default: the model "
                        "file's, else flat")
    p.add_argument("--pointed-feet", dest="feet", action="store_const", const=FeetModel.POINTED.value,
                   help="same as --feet pointed")
    p.add_argument("--friction", type=float, metavar="MU",
                   help="friction coefficient: add friction cones to the double support (default: none)")


def model_from_args(args: argparse.Namespace, *, payload_mass: bool = True) -> ModelParams:
    """The model of ``--model FILE`` (else the paper's), with ``--feet`` and (``payload_mass``) the
    ``--payload-mass`` of :func:`add_model_args` applied."""
    model = load_model(args.model) if getattr(args, "model", None) else ModelParams()
    if payload_mass and getattr(args, "payload_mass", None) is not None:
        model = model.with_payload(mass=args.payload_mass)
    if getattr(args, "feet", None) is not None:
        model = replace(model, feet=FeetModel(args.feet))
    return model


def add_device_args(p: argparse.ArgumentParser, sensors: str | None = "ideal", brakes: str | None = "ideal",
                    lists: bool = False, unset: str = "") -> None:
    """``--sensors`` and ``--brakes`` on ``p``: a shipped profile or a YAML file (``lists``: comma-separated
    lists of them); a default None is described as ``unset``."""
    what = "comma-separated {} profiles or files" if lists else "{} profile or a YAML file"
    for opt, kind, default in (("--sensors", "sensors", sensors), ("--brakes", "brakes", brakes)):
        p.add_argument(opt, default=default, metavar="LIST" if lists else "PROFILE|FILE",
                       help=f"{what.format('insole and encoder' if kind == 'sensors' else 'knee-brake')} "
                       f"({', '.join(profile_names(kind))}; default {unset if default is None else default})")


def add_policy_args(p: argparse.ArgumentParser) -> None:
    """``--policy`` (the brake policy, set for the devices as ``Policy.for_devices`` does) and ``--seed``."""
    from exo_core.brake.policies import PolicyKind

    p.add_argument("--policy", choices=[k.value for k in PolicyKind], default=PolicyKind.CONTACT.value,
                   help="brake policy, set for the sensors and brakes (default contact; predictive also "
                   "reads the knee and hip encoders and the planned step)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the sensor noise and the brake jitter (default 0)")

