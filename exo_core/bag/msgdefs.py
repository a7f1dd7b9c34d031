"""ROS 2 message definitions as rosbag2 stores them in MCAP schemas (no ROS imports).

``message_definition("sensor_msgs/msg/JointState")`` returns the ``ros2msg`` schema text that
rosbag2 (``rosbag2_cpp::LocalMessageDefinitionSource::get_full_text``, Jazzy) writes for that
type, and its RIHS01 type hash. The text is built from the ``.msg`` files installed under
``<prefix>/share/<pkg>/msg/`` exactly as rosbag2 builds it (a service event type ``pkg/srv/Name_Event``,
what rosbag2 Jazzy records for a service, from the service's ``share/<pkg>/srv/Name.srv``: see
:mod:`exo_core.bag.services`):

* the root type's ``.msg`` text, verbatim (comments and all), then
* for each dependency not seen before: ``"\\n"`` + 80 ``=`` + ``"\\nMSG: "`` + the dependency's
  name **as written in the field** (``std_msgs/Header``, not ``std_msgs/msg/Header``; a bare
  ``Marker`` becomes ``<own package>/Marker``) + ``"\\n"`` + that type's text, recursively
  (depth first). The dependencies of one ``.msg`` file are visited in sorted (``std::set``)
  order of those names, and each name is emitted once per schema.

Field types are found with rosbag2's regular expression
``(?:^|\\n)\\s*([a-zA-Z0-9_/]+)(?:\\[[^\\]]*\\])?\\s+``; primitive types are skipped. This was
checked byte for byte against a real rosbag2 recording (``tests/fixtures/rosbag2/cdr_test``,
``test_msgs/msg/Arrays`` and ``test_msgs/msg/BasicTypes``).

Prefixes searched, in order: ``sys.prefix`` (where the ``ros-jazzy-*`` wheels that the running
interpreter uses are installed), then each entry of ``AMENT_PREFIX_PATH``. A package is taken
from the first prefix that has ``share/<pkg>/``.
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from exo_core.common.errors import ExoError

__all__ = [
    "MessageDefinition",
    "MessageDefinitionError",
    "MissingMessagePackageError",
    "message_definition",
    "message_prefixes",
    "wheel_for_package",
]

SEPARATOR = "=" * 80
"""The 80 ``=`` line that precedes each dependency in a ``ros2msg`` schema."""

# rosbag2_cpp local_message_definition_source.cpp (Jazzy), MSG_FIELD_TYPE_REGEX.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
     "int32", "uint32", "int64", "uint64", "string"}
)
_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_2 = re.compile(rf"^({_NAME})/({_NAME})$")
_TYPE_3 = re.compile(rf"^({_NAME})/({_NAME})/({_NAME})$")
_MAX_DEPTH = 50


class MessageDefinitionError(ExoError):
    """A message type name is malformed, or its ``.msg`` file cannot be read or parsed."""


class MissingMessagePackageError(MessageDefinitionError):
    """The ROS 2 package that defines a message type is not installed in any prefix.

    Attributes: ``package`` (e.g. ``test_msgs``) and ``wheel`` (the PyPI distribution that
    provides it, e.g. ``ros-jazzy-test-msgs``).
    """

    def __init__(self, package: str, type_name: str, prefixes: Sequence[str]) -> None:
        self.package = package
        self.wheel = wheel_for_package(package)
        self.type_name = type_name
        where = ", ".join(f"{p}/share" for p in prefixes) or "(no prefix)"
        super().__init__(
            f"message package {package!r} (needed for {type_name}) is not installed: no "
            f"{package}/ under {where}; install it with `pip install {self.wheel}` "
            "or add its prefix to AMENT_PREFIX_PATH"
        )


def wheel_for_package(package: str) -> str:
    """The PyPI wheel providing ROS 2 Jazzy package ``package`` (``ros-jazzy-<pkg-with-dashes>``)."""
    return "ros-jazzy-" + package.replace("_", "-")


@dataclass(frozen=True)
class MessageDefinition:
    """A message type's full definition as rosbag2 writes it into an MCAP Schema record.

    ``name`` is the ROS 2 type name ``pkg/msg/Type`` (the MCAP schema name), ``encoding`` is
    ``ros2msg``, ``text`` the concatenated schema text, ``type_hash`` the RIHS01 hash string
    (``RIHS01_<64 hex>``; empty when the package ships no ``.json`` type description),
    ``dependencies`` the dependency names in the order they appear in ``text``, and ``files``
    the ``.msg`` files read (root first).
    """

    name: str
    encoding: str
    text: str
    type_hash: str
    dependencies: tuple[str, ...]
    files: tuple[Path, ...]

    @property
    def data(self) -> bytes:
        """The schema text as UTF-8 bytes (the MCAP Schema record's ``data``)."""
        return self.text.encode()


def message_prefixes() -> tuple[str, ...]:
    """Install prefixes searched for ``share/<pkg>/msg``: ``sys.prefix``, then ``AMENT_PREFIX_PATH``."""
    out: list[str] = []
    for p in [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]:
        if p and p not in out:
            out.append(p)
    return tuple(out)


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``(package, namespace, type)`` of ``pkg/Type`` (namespace ``msg``) or ``pkg/ns/Type``."""
    m = _TYPE_2.match(type_name)
    if m:
        return m.group(1), "msg", m.group(2)
    m = _TYPE_3.match(type_name)
    if m:
        return m.group(1), m.group(2), m.group(3)
    raise MessageDefinitionError(
        f"message type name {type_name!r} is not of the form pkg/msg/Type (or pkg/Type)"
    )


def parse_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, rosbag2's way: sorted, unique.

    A bare ``Type`` is qualified with ``package`` (``package/Type``); a qualified name is kept
    as written.
    """
    deps: set[str] = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


def _find_package(package: str, type_name: str, prefixes: tuple[str, ...]) -> Path:
    for prefix in prefixes:
        share = Path(prefix) / "share" / package
        if share.is_dir():
            return share
    raise MissingMessagePackageError(package, type_name, prefixes)


def _event_service(namespace: str, name: str) -> str | None:
    """The service ``Name`` of a service event type ``pkg/srv/Name_Event`` (None for another type)."""
    return name[:-len("_Event")] if namespace == "srv" and name.endswith("_Event") else None


def _read_msg(type_name: str, prefixes: tuple[str, ...]) -> tuple[str, str, Path]:
    package, namespace, name = split_type_name(type_name)
    share = _find_package(package, type_name, prefixes)
    service = _event_service(namespace, name)  # a service event's schema is its service's .srv text
    path = share / namespace / (f"{service}.srv" if service else f"{name}.msg")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise MessageDefinitionError(
            f"message type {type_name}: package {package!r} is installed at {share} but has no "
            f"{namespace}/{name}.msg (misspelt type, or an .idl-only type, which is not supported)"
        ) from None
    except OSError as exc:
        raise MessageDefinitionError(f"message type {type_name}: cannot read {path}: {exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MessageDefinitionError(f"message type {type_name}: {path} is not UTF-8: {exc}") from None
    return text, package, path


def _type_hash(type_name: str, prefixes: tuple[str, ...]) -> str:
    package, namespace, name = split_type_name(type_name)
    share = _find_package(package, type_name, prefixes)
    path = share / namespace / f"{_event_service(namespace, name) or name}.json"
    if not path.exists():
        return ""
    full = f"{package}/{namespace}/{name}"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        for entry in doc["type_hashes"]:
            if entry["type_name"] == full:
                h = str(entry["hash_string"])
                if not re.fullmatch(r"RIHS01_[0-9a-f]{64}", h):
                    raise ValueError(f"malformed hash {h!r}")
                return h
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise MessageDefinitionError(f"type description {path} is unreadable: {exc}") from None
    raise MessageDefinitionError(f"type description {path} has no type_hashes entry for {full}")


@lru_cache(maxsize=256)
def _definition(type_name: str, prefixes: tuple[str, ...]) -> MessageDefinition:
    package, namespace, name = split_type_name(type_name)
    root = f"{package}/{namespace}/{name}"
    seen: set[str] = set()
    order: list[str] = []
    files: list[Path] = []

    def full_text(t: str, depth: int) -> str:
        if depth <= 0:
            raise MessageDefinitionError(
                f"reached the maximum recursion depth ({_MAX_DEPTH}) resolving the definition of {root}"
            )
        text, pkg, path = _read_msg(t, prefixes)
        files.append(path)
        out = text
        for dep in parse_dependencies(text, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            order.append(dep)
            out += f"\n{SEPARATOR}\nMSG: {dep}\n" + full_text(dep, depth - 1)
        return out

    text = full_text(root, _MAX_DEPTH)
    return MessageDefinition(
        name=root,
        encoding="ros2msg",
        text=text,
        type_hash=_type_hash(root, prefixes),
        dependencies=tuple(order),
        files=tuple(files),
    )


def message_definition(type_name: str, *, prefixes: Sequence[str] | None = None) -> MessageDefinition:
    """The rosbag2 ``ros2msg`` schema and RIHS01 hash of ``type_name`` (``pkg/msg/Type``).

    ``prefixes`` overrides :func:`message_prefixes`. Results are cached per (type, prefixes).
    Raises :class:`MissingMessagePackageError` naming the package and its wheel when a package is
    not installed, and :class:`MessageDefinitionError` for any other problem.
    """
    return _definition(type_name, tuple(prefixes) if prefixes is not None else message_prefixes())
