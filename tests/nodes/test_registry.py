"""The registry, the launchers, pyproject's data-files and the installed ament index agree; ros2-run lookup.

The installed side is what ``make venv`` (a regular ``pip install .``) put into ``sys.prefix``; after
changing a launcher or pyproject.toml, reinstall (``make -C /work/main venv``) before running these.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from _harness import Processes, find_executable, stop, wait_for
from _probe_client import Probe, ping_until

from exo_nodes.runtime import registry

ROOT = Path(__file__).resolve().parents[2]
LAUNCHERS = ROOT / "exo_nodes" / "launchers"
PREFIX = Path(sys.prefix)
LIB = PREFIX / "lib" / registry.PACKAGE
ENTRIES = {e.name: e for e in registry.NODES}


def data_files() -> dict[str, list[str]]:
    with open(ROOT / "pyproject.toml", "rb") as f:
        files: dict[str, list[str]] = tomllib.load(f)["tool"]["setuptools"]["data-files"]
    return files


def source_launchers() -> set[str]:
    if not LAUNCHERS.is_dir():  # git keeps no empty directory
        return set()
    return {p.name for p in LAUNCHERS.iterdir() if not p.name.startswith(".")}


@pytest.fixture
def ament_prefix(monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(PREFIX))
    return PREFIX


def test_registry_names_are_unique_executable_names() -> None:
    assert len(ENTRIES) == len(registry.NODES)
    for entry in registry.NODES:
        assert entry.name == registry.normalize(entry.name) and entry.name.isidentifier()
        assert entry.description and "\n" not in entry.description
    assert set(ENTRIES) <= set(registry.PLANNED), "a new executable: add it to PLANNED (and the issue text)"


def test_lookup_accepts_dashes_and_lists_known_nodes_on_error(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = registry.NodeEntry("brake_logic", "brake_logic", "brake state machine")
    monkeypatch.setattr(registry, "NODES", (fake,))
    assert registry.lookup("brake-logic") is fake and registry.lookup("brake_logic") is fake
    known = r"unknown node 'breaks' \(known nodes: brake_logic\)"
    with pytest.raises(registry.UnknownNodeError, match=known):
        registry.lookup("breaks")


def test_launchers_in_the_source_tree_match_the_registry() -> None:
    assert source_launchers() == set(ENTRIES)
    tracked = subprocess.run(["git", "ls-files", "-s", "exo_nodes/launchers"], cwd=ROOT, capture_output=True,
                             text=True).stdout.splitlines()
    modes = {Path(line.split("\t")[1]).name: line.split()[0] for line in tracked}
    for name, entry in ENTRIES.items():
        path = LAUNCHERS / name
        assert path.read_text() == registry.launcher_script(entry), f"regenerate {path} (launcher_script)"
        assert os.access(path, os.X_OK), f"chmod +x {path}"
        assert modes.get(name) == "100755", f"git update-index --chmod=+x exo_nodes/launchers/{name}"


def test_pyproject_data_files_install_the_index_entries() -> None:
    files = data_files()
    assert files["share/ament_index/resource_index/packages"] == ["resource/exo_nodes"]
    assert files["share/exo_nodes"] == ["package.xml"]
    assert files["share/exo_nodes/launch"] == ["launch/walk.launch.yaml"]
    assert files["share/exo_nodes/rosdep"] == ["rosdep/exo_nodes.yaml"]
    for kind in ("sensors", "brakes"):  # the generated device-profile parameter files (config/)
        shipped = sorted(f"config/{kind}/{p.name}" for p in (ROOT / "config" / kind).glob("*.yaml"))
        assert files[f"share/exo_nodes/config/{kind}"] == shipped
    assert sorted(files.get("lib/exo_nodes", [])) == sorted(f"exo_nodes/launchers/{n}" for n in ENTRIES)
    assert (ROOT / "resource" / "exo_nodes").read_bytes() == b""


def test_package_xml() -> None:
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == registry.PACKAGE
    assert root.findtext("export/build_type") == "ament_python"
    assert "rclpy" in [e.text for e in root.findall("exec_depend")]


#: pyproject.toml dependency -> its rosdep key in package.xml (None: a set of packages listed one by one)
ROSDEP_KEYS = {"numba": "python3-numba-pip", "numpy": "python3-numpy", "scipy": "python3-scipy",
               "matplotlib": "python3-matplotlib", "pyyaml": "python3-yaml", "mcap": "python3-mcap-pip",
               "mcap-ros2-support": "python3-mcap-ros2-support-pip",
               "threadpoolctl": "python3-threadpoolctl-pip", "ros-jazzy-rclpy": "rclpy",
               "ros-jazzy-common-interfaces": None}
#: The keys of ros/rosdistro's rosdep/python.yaml that resolve on Ubuntu noble (rosdep/exo_nodes.yaml says
#: where that was read); every other python3-* key must be defined in rosdep/exo_nodes.yaml.
ROSDISTRO_KEYS = {"python3-matplotlib", "python3-numpy", "python3-scipy", "python3-yaml"}
IMPORT = re.compile(r"^\s*(?:from|import) ([a-z_]+)(?:\.(?:msg|srv)\b| import|$)", re.M)


def test_package_xml_names_every_dependency_as_a_rosdep_key() -> None:
    """rosdep (and a --no-deps install) need every dependency in package.xml: each pyproject dependency
    by its key, each ROS package the code imports, and a definition for every key rosdistro lacks."""
    import yaml

    depends = {e.text for e in ET.parse(ROOT / "package.xml").getroot().findall("exec_depend")}
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    for requirement in project:
        name = re.split(r"[\[<>=!~ ;]", requirement, maxsplit=1)[0].lower()
        assert name in ROSDEP_KEYS, f"{name}: a new dependency needs its rosdep key in package.xml"
        assert ROSDEP_KEYS[name] is None or ROSDEP_KEYS[name] in depends, (name, ROSDEP_KEYS[name])
    ros = set()
    for path in [*ROOT.glob("exo_nodes/**/*.py"), *ROOT.glob("exo_cli/**/*.py")]:
        for module in IMPORT.findall(path.read_text(encoding="utf-8")):
            if module.endswith(("_msgs", "_srvs", "_interfaces")) or module == "rclpy":
                ros.add(module)
    assert ros and ros <= depends, sorted(ros - depends)
    own = yaml.safe_load((ROOT / "rosdep" / "exo_nodes.yaml").read_text(encoding="utf-8"))
    for key in sorted(k for k in depends if k.startswith("python3-") and k not in ROSDISTRO_KEYS):
        assert key in own, f"{key} is neither a rosdistro key nor defined in rosdep/exo_nodes.yaml"
        assert own[key]["ubuntu"]["pip"]["packages"], key


@pytest.mark.parametrize("entry", registry.NODES, ids=lambda e: e.name)
def test_registered_module_imports_and_has_main(entry: registry.NodeEntry) -> None:
    main = registry.load_main(entry)
    assert callable(main)


def test_installed_ament_index_matches_the_source(ament_prefix: Path) -> None:
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    hint = "; reinstall with `make -C /work/main venv`"
    assert Path(get_package_prefix(registry.PACKAGE)) == ament_prefix, "not on the ament index" + hint
    share = Path(get_package_share_directory(registry.PACKAGE))
    source_xml = (ROOT / "package.xml").read_text()
    assert (share / "package.xml").read_text() == source_xml, "stale package.xml" + hint
    installed = {p.name for p in LIB.iterdir()} if LIB.is_dir() else set()
    assert installed == set(ENTRIES), "installed launchers differ from the registry" + hint
    for name in ENTRIES:
        assert find_executable(registry.PACKAGE, name).read_text() == (LAUNCHERS / name).read_text()


@pytest.mark.parametrize("via", ["launcher", "cli"])
@pytest.mark.parametrize("entry", registry.NODES, ids=lambda e: e.name)
def test_registered_node_starts_and_stops_cleanly(ros, processes: Processes, ament_prefix: Path,
                                                  entry: registry.NodeEntry, via: str) -> None:
    node = ros.node("graph_watcher")
    proc = processes.node(entry.name, "-r", f"__node:=test_{entry.name}", via=via)
    wait_for(lambda: f"test_{entry.name}" in node.get_node_names(), 10.0, f"{entry.name} in the graph")
    report = stop(proc)
    assert report.clean, str(report)


def test_launcher_text_runs_from_its_prefix_as_ros2_run_does(ros, processes: Processes, tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """The launcher mechanism on a throw-away prefix: ament marker, ``lib/exo_nodes/<exe>``, ``bin/python``.

    The launcher is :func:`registry.launcher_script` for a test entry, pointed at the test-only probe node,
    and ``bin/python`` is a shim for this interpreter, so what runs is the launcher's own sh logic: find
    the prefix from ``$0``, exec ``<prefix>/bin/python -m MODULE "$@"`` with the arguments intact.
    """
    prefix = tmp_path / "prefix"
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / registry.PACKAGE).touch()
    (prefix / "bin").mkdir()
    shim = prefix / "bin" / "python"
    shim.write_text(f'#!/bin/sh\nexec {sys.executable} "$@"\n')
    shim.chmod(0o755)
    text = registry.launcher_script(registry.NodeEntry("probe", "probe", "test probe"))
    assert text.startswith("#!/bin/sh\n") and text.count("exo_nodes.probe") == 1
    (prefix / "lib" / registry.PACKAGE).mkdir(parents=True)
    launcher = prefix / "lib" / registry.PACKAGE / "probe"
    launcher.write_text(text.replace("exo_nodes.probe", "_probe_node"))
    launcher.chmod(0o755)
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{prefix}{os.pathsep}{PREFIX}")
    exe = find_executable(registry.PACKAGE, "probe")
    assert exe == launcher

    path = os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])
    probe = Probe(ros, processes, "-r", "__node:=probe", "-p", "autostart:=true", "-p", "gain:=2.5",
                  name="via_launcher", argv=[str(exe)], env={"PYTHONPATH": path})
    assert probe.ready().startswith("hello active ")
    assert "gain=2.5" in ping_until(probe.ping, probe.pongs, "config")
    report = stop(probe.proc)
    assert report.clean, str(report)
    assert [m.data for m in probe.exits.wait(1)] == ["exit SIGINT active"]


@pytest.mark.parametrize("exe", ["planner", "replay"])
def test_a_missing_dependency_is_one_line_naming_it(exe: str, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """``ros2 run exo_nodes <exe>`` where a dependency is not installed (here rclpy, shadowed by a package
    that fails as a missing one does): one line naming the node and the module, no traceback, status 1."""
    shadow = tmp_path / "shadow" / "rclpy"
    shadow.mkdir(parents=True)
    fail = "raise ModuleNotFoundError(\"No module named 'rclpy'\", name='rclpy')\n"
    (shadow / "__init__.py").write_text(fail)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(PREFIX))
    env = {**os.environ, "PYTHONPATH": str(shadow.parent)}
    done = subprocess.run([str(find_executable(registry.PACKAGE, exe))], capture_output=True, text=True,
                          env=env, timeout=120)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr
    assert lines[0].startswith(f"{exe}: error: the Python module 'rclpy' is not installed;"), lines[0]
    assert "rosdep install" in lines[0]
