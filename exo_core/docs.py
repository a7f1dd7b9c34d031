"""Describe config tables (see :mod:`exo_core.common.config`) as typed parameters, and render them as
Markdown.

:func:`leaves` flattens a config dataclass into its leaf fields with the ROS 2 parameter type each maps
to; ``exo_nodes.runtime.parameters`` declares node parameters from the same list and
:func:`parameter_table_markdown` writes the ``msgs_doc`` tables from it, so the two cannot drift apart.

Type mapping (ROS 2 parameter types): ``float`` -> ``double``, ``int`` -> ``integer``, ``bool`` -> ``bool``,
``str`` -> ``string``, an :class:`~enum.Enum` -> ``string`` holding one of the member values, a nested
config dataclass -> its fields under ``<field>.``. ``float | None`` (default ``None``) is an *optional*
``double``: as a parameter it is ``.inf`` when unset (:data:`UNSET`, so every parameter has a value and
``ros2 param dump`` writes it), and means ``None`` (e.g. "no friction cone"); NaN is never accepted.
Pure Python, no ROS imports.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from exo_core.common.config import ParamSpec

#: The parameter value of an optional double left unset (``None`` in the config table).
UNSET = float("inf")

_KINDS: dict[type, str] = {bool: "bool", int: "integer", float: "double", str: "string"}


@dataclass(frozen=True)
class Leaf:
    """One leaf field of a config table, as a typed parameter."""

    name: str  # dotted path with the prefix, e.g. "solver.max_step"
    spec: ParamSpec
    default: Any  # the value in the config object described (an Enum member, None, a number...)
    kind: str  # "double", "integer", "bool" or "string"
    enum: type[Enum] | None = None  # the Enum class when the field is one (kind "string")
    optional: bool = False  # None is allowed (the parameter may be left unset)

    def range_text(self, with_unit: bool = True) -> str:
        """What values are allowed, e.g. ``(0, 2] m``, ``one of: hip, trunk_axis``, ``true or false``."""
        if self.enum is not None:
            return "one of: " + ", ".join(str(m.value) for m in self.enum)
        if self.kind == "bool":
            return "true or false"
        if self.kind == "string":
            return "any string"
        spec = self.spec if with_unit else dataclasses.replace(self.spec, unit="")
        return spec.range_text() + (" or .inf (unset)" if self.optional else "")

    def description(self) -> str:
        """One line: the doc, the unit and the allowed values."""
        unit = f" [{self.spec.unit}]" if self.spec.unit else ""
        return f"{self.spec.doc}{unit}; allowed: {self.range_text(with_unit=False)}"

    def default_text(self) -> str:
        """The default as written in a parameter file (``.inf`` for an optional double left unset)."""
        return ".inf" if self.default is None and self.kind == "double" else format_value(self.default)


def format_value(value: Any) -> str:
    """A config value as text: enums by value, booleans lower case, floats with ``g``, None as ``unset``."""
    if value is None:
        return "unset"
    if isinstance(value, Enum):
        return str(value.value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):  # short where that is exact (0.002), else every digit (a radian value)
        short = f"{value:g}"
        return short if float(short) == value else repr(value)
    return str(value)


def _unwrap_optional(hint: Any) -> tuple[Any, bool]:
    """``X | None`` -> ``(X, True)``; anything else -> ``(hint, False)``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(hint)) == 2:
            return args[0], True
    return hint, False


def leaves(config: Any, prefix: str = "") -> list[Leaf]:
    """The leaf fields of config class or instance ``config``, nested configs flattened with dots.

    ``prefix`` (``"solver"`` or ``"solver."``) is put in front of every name.

    Defaults come from ``config`` itself when it is an instance, else from ``config()``.
    Raises :class:`TypeError` for a field without a :class:`ParamSpec` (declare it with ``param``)
    or of a type that has no parameter type.
    """
    if prefix and not prefix.endswith("."):
        prefix += "."
    obj = config() if isinstance(config, type) else config
    cls = type(obj)
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls.__name__} is not a config dataclass")
    hints = typing.get_type_hints(cls)
    out: list[Leaf] = []
    for f in dataclasses.fields(cls):
        name = f"{prefix}{f.name}"
        spec = f.metadata.get("spec")
        if not isinstance(spec, ParamSpec):
            raise TypeError(f"{cls.__name__}.{f.name} has no ParamSpec (declare it with config.param)")
        value = getattr(obj, f.name)
        hint, optional = _unwrap_optional(hints.get(f.name, type(value)))
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            out.extend(leaves(value, name + "."))
        elif isinstance(hint, type) and issubclass(hint, Enum):
            out.append(Leaf(name, spec, value, "string", enum=hint, optional=optional))
        elif hint in _KINDS:
            out.append(Leaf(name, spec, value, _KINDS[hint], optional=optional))
        else:
            raise TypeError(f"{cls.__name__}.{f.name}: type {hint!r} has no parameter type")
    return out


def _cell(text: str) -> str:
    return text.replace("|", r"\|").replace("\n", " ")


def parameter_table_markdown(config_cls: Any, prefix: str = "") -> str:
    """A Markdown table of the parameters of a config class: name, type, default, unit, range, description."""
    rows = ["| name | type | default | unit | range | description |", "| --- | --- | --- | --- | --- | --- |"]
    for leaf in leaves(config_cls, prefix):
        cells = [f"`{leaf.name}`", leaf.kind, f"`{leaf.default_text()}`", leaf.spec.unit or "—",
                 leaf.range_text(with_unit=False), leaf.spec.doc]
        rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(rows) + "\n"


# --- generated blocks of msgs_doc/ ---------------------------------------------------------------------

BEGIN_MARK = "<!-- BEGIN GENERATED {name}: python -m exo_core.docs --write (do not edit) -->"
END_MARK = "<!-- END GENERATED {name} -->"


def _brake_parameters() -> str:
    from exo_core.brake.machine import NODE_DEFAULTS

    return parameter_table_markdown(NODE_DEFAULTS)


def _policy_parameters() -> str:
    from exo_core.brake.policies import PolicyConfig

    return parameter_table_markdown(PolicyConfig)


def _heartbeat_parameters() -> str:
    from exo_core.brake.watchdog import HeartbeatConfig

    return parameter_table_markdown(HeartbeatConfig)


def _driver_parameters() -> str:
    from exo_core.brake.watchdog import DriverConfig

    return parameter_table_markdown(DriverConfig)


def _recorder_parameters() -> str:
    from exo_core.bag.record_args import RecordConfig

    return parameter_table_markdown(RecordConfig)


#: msgs_doc file -> generated block name -> what it holds.
GENERATED: dict[str, dict[str, Callable[[], str]]] = {
    "brake_logic.md": {"parameters": _brake_parameters, "policy": _policy_parameters,
                       "heartbeat": _heartbeat_parameters,
                       "driver": _driver_parameters},
    "recorder.md": {"parameters": _recorder_parameters},
}


def splice(text: str, name: str, content: str) -> str:
    """``text`` with the block between the markers of ``name`` replaced by ``content``.

    Raises ValueError when the markers are missing (or out of order).
    """
    begin, end = BEGIN_MARK.format(name=name), END_MARK.format(name=name)
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"no block {name!r} ({begin} ... {end})")
    return text[:i + len(begin)] + "\n" + content + text[j:]


def regenerate(doc_dir: str | Path, write: bool = False) -> list[str]:
    """The ``msgs_doc`` files in ``doc_dir`` with out-of-date generated blocks (rewritten if ``write``)."""
    stale = []
    for filename, blocks in GENERATED.items():
        path = Path(doc_dir) / filename
        text = path.read_text(encoding="utf-8")
        new = text
        for name, make in blocks.items():
            new = splice(new, name, make())
        if new != text:
            stale.append(str(path))
            if write:
                path.write_text(new, encoding="utf-8")
    return stale


def parameter_file(config: Any, prefix: str, header: str) -> str:
    """A ``--params-file`` (``/**: ros__parameters:``, dotted names nested) of config instance ``config``'s
    leaves under ``prefix``, after the comment lines ``header``."""
    nested: dict[str, Any] = {}
    for leaf in leaves(config, prefix):
        *head, last = leaf.name.split(".")
        d = nested
        for key in head:
            d = d.setdefault(key, {})
        d[last] = leaf.default.value if isinstance(leaf.default, Enum) else leaf.default
    import yaml

    comments = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return comments + yaml.safe_dump({"/**": {"ros__parameters": nested}}, sort_keys=False)


def profile_files() -> dict[str, str]:
    """``config/<kind>/<name>.yaml`` -> text: each shipped device profile as the plant's parameters (for
    ``launch/walk.launch.yaml``'s ``sensors:=`` and ``brakes:=``, and any ``--params-file``)."""
    from exo_core.devices.profiles import load_brakes, load_sensors, profile_names

    out = {}
    for kind, load in (("sensors", load_sensors), ("brakes", load_brakes)):
        for name in profile_names(kind):
            header = (f"The {kind} profile {name} (exo_core/data/devices/{kind}/{name}.yaml, with its "
                      "sources) as the plant's\nparameters. Generated by `python -m exo_core.docs --write`; "
                      "do not edit.")
            out[f"{kind}/{name}.yaml"] = parameter_file(load(name), kind, header)
    return out


def regenerate_config(config_dir: str | Path, write: bool = False) -> list[str]:
    """The generated files of ``config_dir`` (:func:`profile_files`) that are missing or out of date
    (written if ``write``)."""
    stale = []
    for rel, text in profile_files().items():
        path = Path(config_dir) / rel
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            stale.append(str(path))
            if write:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text, encoding="utf-8")
    return stale


def main(argv: list[str] | None = None) -> int:
    """``python -m exo_core.docs [--write] [DIR]``: check (or rewrite) the generated blocks of msgs_doc/ and
    the generated parameter files of config/ next to it."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m exo_core.docs", description=main.__doc__)
    p.add_argument("--write", action="store_true", help="rewrite the out-of-date files")
    p.add_argument("dir", nargs="?", default=str(Path(__file__).resolve().parents[1] / "msgs_doc"))
    args = p.parse_args(argv)
    stale = regenerate(args.dir, args.write)
    stale += regenerate_config(Path(args.dir).resolve().parent / "config", args.write)
    for path in stale:
        print(f"{'rewrote' if args.write else 'out of date'}: {path}")
    return 1 if stale and not args.write else 0


if __name__ == "__main__":
    raise SystemExit(main())
