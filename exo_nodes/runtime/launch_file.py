"""The nodes a ``ros2 launch`` YAML file starts, read the way launch_ros reads its YAML frontend.

``exo launch`` runs ``launch/walk.launch.yaml`` (installed as ``share/exo_nodes/launch/walk.launch.yaml``,
what ``ros2 launch exo_nodes walk.launch.yaml`` runs on a full ROS 2 install) through :func:`read`, so the
two start the same graph. ``ros2 launch`` cannot be installed here; this reads the part of the frontend
the file uses: ``arg`` (``default``, overridden by ``name:=value``), ``node`` (``pkg``, ``exec``, ``name``,
``namespace``, ``if``, ``param`` name/value or ``from`` a parameter file), the substitutions ``$(var NAME)``,
``$(find-pkg-share exo_nodes)`` and ``$(eval EXPR)``, and parameter values typed as launch_ros types them
(a YAML scalar, else the text itself)::

    for node in read(installed(), {"steps": "4", "policy": "predictive"}):
        print(node.executable, node.namespace, node.name, node.parameters)
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from exo_core.common.errors import ExoError

NAME = "walk.launch.yaml"
VAR = re.compile(r"\$\(var ([A-Za-z_][A-Za-z0-9_]*)\)")
SHARE = re.compile(r"\$\(find-pkg-share ([A-Za-z_][A-Za-z0-9_]*)\)")
EVAL = re.compile(r"^\$\(eval (.*)\)$", re.S)


class LaunchFileError(ExoError):
    """A launch file this reader cannot take (one sentence)."""


@dataclass(frozen=True)
class LaunchNode:
    """One ``node`` action: what ``ros2 run`` starts, with ``-r __node:=name -r __ns:=namespace``."""

    package: str
    executable: str
    name: str
    namespace: str
    parameters: dict[str, Any]


def share_directory(package: str = "exo_nodes") -> Path:
    """``$(find-pkg-share exo_nodes)``: ``<prefix>/share/exo_nodes`` of this install, else the source tree
    (whose ``launch/`` and ``config/`` are what is installed there)."""
    share = Path(sys.prefix) / "share" / package
    if package != "exo_nodes":
        raise LaunchFileError(f"$(find-pkg-share {package}): only exo_nodes is known to this reader.")
    return share if (share / "launch" / NAME).is_file() else Path(__file__).resolve().parents[2]


def installed() -> Path:
    """The walking graph's launch file of this install (``<prefix>/share/exo_nodes/launch/``), else the
    source tree's (``launch/``)."""
    return share_directory() / "launch" / NAME


def sections(doc: Mapping[Any, Any], node: str) -> list[str]:
    """The keys of a parameter file's mapping that apply to ``node``: the wildcards first, then the node by
    its name in any namespace (``plant``, ``/plant``, ``/exo/plant``)."""
    keys = [k for k in ("/**", "**") if k in doc]
    named = [k for k in doc if isinstance(k, str) and k not in keys and k.strip("/").split("/")[-1] == node]
    return keys + named


def flat(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``ros__parameters`` with nested mappings as dotted names (``sensors: {insole: {rate: 200}}`` ->
    ``sensors.insole.rate``), as rcl reads them."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            out.update(flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def parameter_file(path: Path, node: str) -> dict[str, Any]:
    """The parameters a ``--params-file`` gives ``node`` (:func:`sections`), dotted names flat."""
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise LaunchFileError(f"parameter file {path} cannot be read: {exc}") from None
    out: dict[str, Any] = {}
    for key in sections(doc, node) if isinstance(doc, dict) else []:
        section = doc[key]
        if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
            out.update(flat(section["ros__parameters"]))
    return out


def _substitute(text: str, args: Mapping[str, str], path: Path) -> str:
    def var(m: re.Match[str]) -> str:
        if m.group(1) not in args:
            raise LaunchFileError(f"{path}: $(var {m.group(1)}) names no launch argument.")
        return args[m.group(1)]

    text = SHARE.sub(lambda m: str(share_directory(m.group(1))), VAR.sub(var, text))
    m = EVAL.match(text)
    if m is None:
        return text
    expression = yaml.safe_load(m.group(1))  # the frontend's quoting: $(eval "'a' == 'b'")
    try:  # launch's PythonExpression: the file's own expression, with the math module's names
        return str(eval(str(expression), {"__builtins__": {}}, vars(math)))  # noqa: S307
    except Exception as exc:
        raise LaunchFileError(f"{path}: $(eval {expression}) failed: {exc}.") from None


def _typed(text: str) -> Any:
    """A substituted parameter value as launch_ros types it: a YAML scalar, else the text itself."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return value if type(value) in (bool, int, float, str) else text


def read(path: Path, arguments: Mapping[str, str]) -> list[LaunchNode]:
    """The nodes ``path`` starts with these ``name:=value`` launch arguments, in the file's order."""
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise LaunchFileError(f"launch file {path} cannot be read: {exc}") from None
    actions = doc.get("launch") if isinstance(doc, dict) else None
    if not isinstance(actions, list):
        raise LaunchFileError(f"{path} is not a ros2 launch YAML file (no top-level 'launch' list).")
    declared = [a["arg"]["name"] for a in actions if isinstance(a, dict) and "arg" in a]
    unknown = sorted(set(arguments) - set(declared))
    if unknown:
        raise LaunchFileError(f"{path} declares no launch argument {unknown[0]!r} (it has: "
                              f"{', '.join(declared)}).")
    args: dict[str, str] = {}
    nodes = []
    for action in actions:
        (kind, body), = action.items()
        if kind == "arg":
            args[body["name"]] = str(arguments.get(body["name"], body.get("default", "")))
        elif kind == "node":
            condition = _substitute(str(body.get("if", "true")), args, path).strip().lower()
            if condition not in ("true", "false", "1", "0"):
                raise LaunchFileError(f"{path}: node {body.get('name')}: 'if' must be true or false, got "
                                      f"{condition!r}.")
            if condition in ("false", "0"):
                continue
            params: dict[str, Any] = {}
            for p in body.get("param", []):  # in order: a later value wins
                if "from" in p:
                    params.update(parameter_file(Path(_substitute(p["from"], args, path)), body["name"]))
                else:
                    value = p["value"]
                    params[p["name"]] = (_typed(_substitute(value, args, path)) if isinstance(value, str)
                                         else value)
            namespace = _substitute(str(body.get("namespace", "/")), args, path)
            nodes.append(LaunchNode(body["pkg"], body["exec"], body.get("name", body["exec"]),
                                    "/" + namespace.strip("/"), params))
        else:
            raise LaunchFileError(f"{path}: this reader does not take the action {kind!r} (arg, node).")
    return nodes
