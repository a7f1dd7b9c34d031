"""The layers of exo_core, enforced: what each subpackage may import, no ROS, no import cycles.

Static (every import statement of every module, those inside functions included) and at run time
(importing every module outside ``exo_core.studies`` loads neither matplotlib nor dask, nor any ROS).
The drawing (README, docs/architecture.md): ``common`` <- ``model`` <- ``dynamics`` <- ``gait``;
``common`` <- ``devices`` <- ``brake``; ``gait``, ``brake`` <- ``sim`` <- ``monitor``; ``common`` <- ``bag``;
``gait``, ``model`` <- ``studies``. The top-level modules (``exo_core.docs``) may import any of them.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CORE = ROOT / "exo_core"
DRAWN = {"common": set(), "model": {"common"}, "dynamics": {"model"}, "gait": {"dynamics"},
         "devices": {"common"}, "brake": {"devices"}, "sim": {"gait", "brake"}, "monitor": {"sim"},
         "bag": {"common"}, "studies": {"gait", "model", "sim"}}
FORBIDDEN = ("rclpy", "exo_nodes", "exo_cli", "rosidl", "rcl_interfaces")
STUDIES_ONLY = ("matplotlib", "dask", "distributed")


def below(pkg: str) -> set[str]:
    """The subpackages ``pkg`` may import: itself and everything under it in the drawing."""
    seen, todo = {pkg}, [pkg]
    while todo:
        for lower in DRAWN[todo.pop()]:
            if lower not in seen:
                seen.add(lower)
                todo.append(lower)
    return seen


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> list[tuple[int, str, bool]]:
    """(line, imported module, at module level) of every import in ``path``, relative ones resolved."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    top = {id(n) for n in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for a in node.names:  # `from pkg import module`: the module itself, else the package
                sub = ROOT / Path(*f"{base}.{a.name}".split("."))
                is_module = sub.with_suffix(".py").exists() or (sub / "__init__.py").exists()
                out.append((node.lineno, f"{base}.{a.name}" if is_module else base, id(node) in top))
    return out


MODULES = sorted(CORE.rglob("*.py"))


def test_every_module_is_in_a_drawn_subpackage_or_at_the_top() -> None:
    stray = [module_name(p) for p in MODULES if len(p.relative_to(CORE).parts) > 1
             and p.relative_to(CORE).parts[0] not in DRAWN]
    assert stray == [], "subpackages not in the drawing (add them to DRAWN and to docs/architecture.md)"
    assert {p.parent.name for p in MODULES if p.parent != CORE} == set(DRAWN)


@pytest.mark.parametrize("path", MODULES, ids=module_name)
def test_imports_go_down_only(path: Path) -> None:
    name = module_name(path)
    parts = name.split(".")
    pkg = parts[1] if len(parts) > 2 or (path.name == "__init__.py" and len(parts) == 2) else None
    bad = []
    for line, target, _ in imports(path):
        root = target.split(".")[0]
        if root in FORBIDDEN:
            bad.append(f"line {line}: {target} (exo_core never imports ROS, exo_nodes or exo_cli)")
        if root in STUDIES_ONLY and pkg != "studies":
            bad.append(f"line {line}: {target} (only exo_core.studies imports {root})")
        if root == "exo_core" and pkg is not None:
            tparts = target.split(".")
            if len(tparts) == 1 or tparts[1] not in DRAWN:
                bad.append(f"line {line}: {target} (a subpackage imports no top-level module of exo_core)")
            elif tparts[1] not in below(pkg):
                bad.append(f"line {line}: {target} ({pkg} may import {', '.join(sorted(below(pkg)))} only)")
    assert bad == [], f"{name}:\n" + "\n".join(bad)


def test_no_import_cycles() -> None:
    """No module of exo_core, exo_nodes or exo_cli imports itself through others, counting every import
    statement, those inside functions included, and exo_cli.main's imports of the command modules by name."""
    paths = [*MODULES, *sorted((ROOT / "exo_nodes").rglob("*.py")), *sorted((ROOT / "exo_cli").rglob("*.py"))]
    names = {module_name(p): p for p in paths}
    graph = {n: sorted({t for _, t, _ in imports(p) if t in names and t != n}) for n, p in names.items()}
    from exo_cli.main import COMMANDS  # imported by name (importlib), the chosen verb's only

    assert set(COMMANDS) <= set(names)
    graph["exo_cli.main"] = sorted({*graph["exo_cli.main"], *COMMANDS})
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in graph[n]:
            if state.get(m) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(m):] + [m]))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in graph:
        if n not in state:
            visit(n)


# Shared concepts with one definition: the name defined at module level (class, function or assignment)
# -> the only module of exo_core, exo_nodes, exo_cli that may define it.
ONE_PLACE = {"Leg": "exo_core.common.types", "JOINTS": "exo_core.common.types",
             "JOINT_NAMES": "exo_core.common.types", "other": None, "SCUFF_DEPTH": "exo_core.gait.solver",
             "QosProfile": "exo_core.bag.qos", "PublisherQos": "exo_core.bag.qos", "qos_profile": None,
             "PlaybackError": "exo_core.bag.errors", "expand_topic": "exo_core.bag.names",
             "PointStatus": "exo_core.studies.status", "chain_order": "exo_core.gait.solver",
             "_chain_order": None, "warm_bvp": None, "BrakeProfile": "exo_core.devices.profiles",
             "SensorProfile": "exo_core.devices.profiles", "Policy": "exo_core.brake.policies",
             "step_span": "exo_core.brake.predictive", "GROUND_TOL": "exo_core.sim.fastplant"}


def test_shared_concepts_are_defined_in_one_place() -> None:
    paths = [*MODULES, *sorted((ROOT / "exo_nodes").rglob("*.py")), *sorted((ROOT / "exo_cli").rglob("*.py"))]
    found: dict[str, list[str]] = {name: [] for name in ONE_PLACE}
    for path in paths:
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ClassDef | ast.FunctionDef):
                names = [node.name]
            elif isinstance(node, ast.Assign):
                names = [t.id for t in node.targets if isinstance(t, ast.Name)]
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                names = [node.target.id]
            else:
                continue
            for name in names:
                if name in found:
                    found[name].append(module_name(path))
    for name, home in ONE_PLACE.items():
        assert found[name] == ([home] if home else []), f"{name} defined in {found[name]}, expected {home}"


def test_at_run_time_only_studies_load_matplotlib_or_dask_and_nothing_loads_ros() -> None:
    outside = [module_name(p) for p in MODULES if module_name(p).split(".")[1:2] != ["studies"]]
    code = ("import importlib, sys\n"
            f"for m in {outside!r}: importlib.import_module(m)\n"
            f"bad = sorted(k for k in sys.modules if k.split('.')[0] in {STUDIES_ONLY + FORBIDDEN!r})\n"
            "assert not bad, bad\n"
            f"for m in {[module_name(p) for p in MODULES]!r}: importlib.import_module(m)\n"
            f"bad = sorted(k for k in sys.modules if k.split('.')[0] in {FORBIDDEN!r})\n"
            "assert not bad, bad\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-2000:]
