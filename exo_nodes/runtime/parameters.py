"""ROS 2 parameters from the core's config tables (frozen dataclasses built with
``exo_core.common.config.param``).

``declare_config(node, SolverOptions)`` declares one parameter per leaf field (nested configs as
``outer.inner``), with a :class:`ParameterDescriptor` saying what it means and what it allows;
``config_from_node(node, SolverOptions)`` reads them back into a validated instance. By default
``declare_config`` also registers :func:`on_set_parameters`, so a bad ``ros2 param set`` is refused with a
one-sentence reason and the node's values always form a valid config. Cross-field rules are those the
class checks in ``__post_init__`` plus an optional ``validator`` (a function returning one sentence per
problem, e.g. ``exo_core.brake.machine.validate_config``).

Types (see :mod:`exo_core.docs`): ``float`` -> double (an integer is taken as the double it is, the same
way everywhere: on the command line, in a parameter file, ``-p gain:=2``, and at run time, ``ros2 param set
/node gain 2``, through a pre-set callback), ``int`` -> integer (a double is refused everywhere),
``bool`` -> bool, ``Enum`` -> string holding a member value, ``str`` -> string. An optional ``float |
None`` field whose default is ``None`` is a double left *unset*: ``None`` until given a value (``-p
friction:=0.6``). rclpy cannot unset a statically typed parameter at run time, so once set it stays a
number until the node restarts; NaN is refused everywhere (it would pass most comparisons silently).

Ranges: ``floating_point_range`` / ``integer_range`` are set when both bounds are finite (integer bounds
are tightened to the integers inside an open interval). ROS ranges are closed, so a value on an open
bound (``(0, 2]`` and 0) passes rclpy's own check and is refused here. rclpy checks a descriptor's range
*before* any on-set callback runs, so a run-time value outside a closed range is refused with rclpy's
reason ("Parameter x out of range Min: .., Max: .., value: ..."); every other refusal, and every bad
start-up value, carries the core's sentence ("x must be in (0, 2] m, got 0.0.").

Start-up values (``--ros-args -p``, ``--params-file``) are checked before anything is declared, with the
core's sentences (:class:`~exo_core.common.errors.ParameterError`); this reads rclpy's parameter overrides
from
``Node._parameter_overrides`` (present from Dashing to Jazzy). Without that attribute rclpy applies the
overrides itself and its errors are re-raised as ParameterError.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Collection, Mapping, Sequence
from enum import Enum
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from exo_core.common.config import validate
from exo_core.common.errors import ParameterError
from exo_core.docs import UNSET, Leaf, leaves

T = TypeVar("T")
Validator = Callable[[Any], Sequence[str]]  # extra checks of a whole config: one sentence per problem

_TYPES = {"double": Parameter.Type.DOUBLE, "integer": Parameter.Type.INTEGER, "bool": Parameter.Type.BOOL,
          "string": Parameter.Type.STRING}


def _dotted(prefix: str) -> str:
    return prefix + "." if prefix and not prefix.endswith(".") else prefix


def descriptor(leaf: Leaf) -> ParameterDescriptor:
    """The descriptor of one leaf: description, allowed values, and a range when both bounds are finite."""
    d = ParameterDescriptor(description=leaf.description(), additional_constraints=leaf.range_text(),
                            type=_TYPES[leaf.kind].value)
    lo, hi = leaf.spec.lo, leaf.spec.hi
    if leaf.optional:  # .inf (unset) lies outside the range: checked by the config table, not rclpy
        return d
    if lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi):
        if leaf.kind == "double":
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        elif leaf.kind == "integer":
            ilo = math.ceil(lo) + (1 if leaf.spec.lo_open and float(lo).is_integer() else 0)
            ihi = math.floor(hi) - (1 if leaf.spec.hi_open and float(hi).is_integer() else 0)
            d.integer_range = [IntegerRange(from_value=ilo, to_value=ihi, step=1)]
    return d


def to_config_value(leaf: Leaf, value: Any) -> Any:
    """A parameter value (None or, for an optional double, .inf = unset) as the config field's value;
    ParameterError if it cannot be one."""
    if value is None or (leaf.optional and leaf.kind == "double" and value == UNSET):
        if leaf.optional:
            return None
        raise ParameterError(f"{leaf.name} must be set ({leaf.range_text()}).")
    if leaf.enum is not None:
        try:
            return leaf.enum(value)
        except ValueError:
            raise ParameterError(f"{leaf.name} must be {leaf.range_text()}, got {value!r}.") from None
    ok = {"double": isinstance(value, int | float) and not isinstance(value, bool),
          "integer": isinstance(value, int) and not isinstance(value, bool),
          "bool": isinstance(value, bool), "string": isinstance(value, str)}[leaf.kind]
    if not ok:
        what = {"double": "a number", "integer": "an integer", "bool": "true or false", "string": "a string"}
        raise ParameterError(f"{leaf.name} must be {what[leaf.kind]} ({leaf.range_text()}), got {value!r}.")
    return float(value) if leaf.kind == "double" else value


def to_parameter_value(leaf: Leaf, value: Any) -> Any:
    """A config field's value as a parameter value (enums by value; None: .inf for a double, else unset)."""
    if value is None and leaf.kind == "double":
        return UNSET
    return value.value if isinstance(value, Enum) else value


def build_config(config_cls: type[T], values: Mapping[str, Any], prefix: str = "",
                 validator: Validator | None = None) -> T:
    """Instance of ``config_cls`` from parameter values by dotted name (missing names keep defaults).

    Raises ParameterError with the core's sentence: a value out of range or NaN
    (``exo_core.common.config.validate``), a rule checked by the class itself (``__post_init__``) or by
    ``validator`` (e.g. ``exo_core.brake.machine.validate_config``: cross-field rules kept outside the class).
    """
    prefix = _dotted(prefix)

    def make(cls: type, obj: Any, path: str) -> Any:
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            current = getattr(obj, f.name)
            name = path + f.name
            if dataclasses.is_dataclass(current) and not isinstance(current, type):
                kwargs[f.name] = make(type(current), current, name + ".")
            elif name in values:
                kwargs[f.name] = values[name]
        return dataclasses.replace(obj, **kwargs) if kwargs else obj

    obj: T = make(config_cls, config_cls(), prefix)
    problems = validate(obj, prefix)
    if not problems and validator is not None:
        problems = list(validator(obj))
    if problems:
        raise ParameterError(problems[0])
    return obj


def _converted(leaf_list: list[Leaf], raw: Mapping[str, Any]) -> dict[str, Any]:
    by_name = {leaf.name: leaf for leaf in leaf_list}
    return {name: to_config_value(by_name[name], value) for name, value in raw.items() if name in by_name}


def declare_config(node: Node, config: Any, prefix: str = "", *, validator: Validator | None = None,
                   validate_changes: bool = True, read_only: bool = False,
                   runtime: Collection[str] | None = None) -> None:
    """Declare one parameter per leaf field of config class or instance ``config`` (its values: defaults).

    Start-up overrides are validated first (ParameterError with the core's sentence, nothing declared).
    With ``validate_changes`` the :func:`on_set_parameters` check of this table (with ``validator``) is
    registered on ``node``, so the node's values stay a valid config. ``read_only``: the descriptors say
    so, and rclpy refuses every run-time change (values read at start-up); ``runtime``: the names that may
    change at run time, every other one read-only.
    """
    prefix = _dotted(prefix)
    config_cls = config if isinstance(config, type) else type(config)
    leaf_list = leaves(config, prefix)
    overrides: Mapping[str, Parameter] | None = getattr(node, "_parameter_overrides", None)
    renamed_check(config_cls, overrides or {})
    values = {leaf.name: to_config_value(leaf, leaf.default) for leaf in leaf_list}  # e.g. 0 -> 0.0
    if overrides is not None:
        values.update(_converted(leaf_list, {n: p.value for n, p in overrides.items()}))
        build_config(config_cls, values, prefix, validator)
    ours = overrides is not None  # the overrides are already in `values`
    for leaf in leaf_list:
        value = to_parameter_value(leaf, values[leaf.name])
        initial = _TYPES[leaf.kind] if value is None else value
        d = descriptor(leaf)
        d.read_only = read_only or (runtime is not None and leaf.name not in runtime)
        try:
            node.declare_parameter(leaf.name, initial, d, ignore_override=ours)
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise ParameterError(f"{leaf.name}: {exc}") from None
    if not ours:
        config_from_node(node, config_cls, prefix, validator)
    doubles = {leaf.name for leaf in leaf_list if leaf.kind == "double"}
    known: set[str] | None = getattr(node, "_exo_doubles", None)
    if known is None:  # one callback per node: rclpy concatenates what every pre-set callback returns
        node._exo_doubles = known = set()  # type: ignore[attr-defined]
        node.add_pre_set_parameters_callback(numbers_as_doubles(known))
    known |= doubles
    if validate_changes:
        node.add_on_set_parameters_callback(on_set_parameters(node, config_cls, prefix, validator))


def renamed_check(config_cls: type, overrides: Mapping[str, Parameter]) -> None:
    """ParameterError for a start-up parameter that an earlier version had (the table's ``RENAMED``: old
    name -> new name and the factor from the old unit to the new), naming the new one and the value."""
    for old, (new, factor) in getattr(config_cls, "RENAMED", {}).items():
        if old in overrides:
            given = overrides[old].value
            hint = (f": -p {new}:={float(given) * factor:.6g} for {old}:={given:g}"
                    if isinstance(given, int | float) and not isinstance(given, bool) else "")
            raise ParameterError(f"{old} is no longer a parameter: it is {new}, in SI units (radians, "
                                 f"REP 103){hint}.")


def numbers_as_doubles(names: set[str]) -> Callable[[list[Parameter]], list[Parameter]]:
    """A pre-set-parameters callback: for the double parameters ``names``, an integer becomes that double
    (rclpy's static typing would refuse it at run time, where the command line accepts it), and so does a
    string that reads as a number: ``ros2 param load`` (rclpy's ``parameter_dict_from_yaml_file``) sends
    ``1e-05``, ``inf`` and ``.inf`` of a dumped file as strings."""
    def number(text: str) -> float | None:
        word = text.strip().lower()
        word = {".inf": "inf", "+.inf": "inf", "-.inf": "-inf", ".nan": "nan"}.get(word, word)
        try:
            return float(word)
        except ValueError:
            return None

    def convert(params: list[Parameter]) -> list[Parameter]:
        out = []
        for p in params:
            value = (float(p.value) if p.type_ == Parameter.Type.INTEGER
                     else number(p.value) if p.type_ == Parameter.Type.STRING else None)
            out.append(Parameter(p.name, Parameter.Type.DOUBLE, value)
                       if p.name in names and value is not None else p)
        return out

    return convert


def undeclared_overrides(node: Node) -> list[str]:
    """Start-up parameters (``-p``, ``--params-file``) that the node has not declared: typos, mostly."""
    overrides: Mapping[str, Parameter] = getattr(node, "_parameter_overrides", {})
    return sorted(name for name in overrides if not node.has_parameter(name))


def _current(node: Node, leaf_list: list[Leaf]) -> dict[str, Any]:
    raw: dict[str, Any] = {}
    for leaf in leaf_list:
        try:
            raw[leaf.name] = node.get_parameter(leaf.name).value
        except ParameterUninitializedException:
            raw[leaf.name] = None
    return raw


def config_from_node(node: Node, config_cls: type[T], prefix: str = "",
                     validator: Validator | None = None) -> T:
    """The node's current values of a table declared with :func:`declare_config`, as a valid instance."""
    prefix = _dotted(prefix)
    leaf_list = leaves(config_cls, prefix)
    return build_config(config_cls, _converted(leaf_list, _current(node, leaf_list)), prefix, validator)


def on_set_parameters(node: Node, config_cls: type, prefix: str = "", validator: Validator | None = None
                      ) -> Callable[[list[Parameter]], SetParametersResult]:
    """An on-set-parameters callback refusing changes that make ``config_cls`` invalid.

    The proposed values are merged with the node's current ones and the whole config is validated, so
    cross-field rules hold too; parameters outside the table are left to other callbacks.
    """
    prefix = _dotted(prefix)
    leaf_list = leaves(config_cls, prefix)
    names = {leaf.name for leaf in leaf_list}

    def callback(params: list[Parameter]) -> SetParametersResult:
        proposed = {p.name: p.value for p in params if p.name in names}
        if not proposed:
            return SetParametersResult(successful=True)
        try:
            merged = {**_current(node, leaf_list), **proposed}
            build_config(config_cls, _converted(leaf_list, merged), prefix, validator)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    return callback


def string_array(node: Node, name: str, doc: str) -> list[str]:
    """Declare a read-only string-array parameter and return its value, ``[]`` when not given (every
    parameter has a value, so ``ros2 param dump`` writes it; a file's ``name: []`` reaches rclpy as unset and
    is ``[]`` too). ParameterError (one sentence) for a value of another type."""
    kind = Parameter.Type.STRING_ARRAY
    d = ParameterDescriptor(description=doc, type=kind.value)
    try:
        node.declare_parameter(name, kind, d)
    except InvalidParameterTypeException:
        raise ParameterError(f"{name} must be a list of strings, e.g. {name}:=\"['/a']\".") from None
    if node.get_parameter_or(name).type_ is Parameter.Type.NOT_SET:
        node.set_parameters([Parameter(name, kind, [])])
    node.set_descriptor(name, ParameterDescriptor(description=doc, type=kind.value, read_only=True))
    return list(node.get_parameter(name).value)


def options_as_parameters(argv: list[str], description: str, add_arguments: Callable[[Any], None],
                          to_argv: Callable[[Any, str], list[str]]) -> list[str]:
    """``argv`` with a node's own command-line options (the words before ``--ros-args``: ``ros2 bag
    play``'s or ``record``'s) turned into the parameters they stand for by ``to_argv(namespace, prog)``,
    before the ROS arguments given (which win). ``add_arguments(parser)`` declares the options. ExoError
    (one sentence) for a bad value; argparse exits 2 for a malformed option, 0 after ``--help``."""
    from rclpy.utilities import remove_ros_args

    from exo_core.common.cli import Parser

    own = remove_ros_args(argv)[1:]
    if not own:
        return argv
    parser = Parser(prog=argv[0], description=description)
    add_arguments(parser)
    ros = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    return to_argv(parser.parse_args(own), argv[0]) + ros[1:]
