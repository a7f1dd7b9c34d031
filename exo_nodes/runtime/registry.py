"""The one list of the suite's ROS 2 executables: name -> module, one-line description.

Everything that names a node reads this table: ``exo run NODE``, the launchers that ``ros2 run
exo_nodes NODE`` finds in ``<prefix>/lib/exo_nodes/`` and the test harness. ``tests/nodes/test_registry.py``
checks that the table, the launcher files in ``exo_nodes/launchers/``, the ``lib/exo_nodes`` entry of
``[tool.setuptools.data-files]`` in pyproject.toml and the installed ament index agree.

Adding a node (its module ``exo_nodes/nodes/<name>.py`` has ``main(args: list[str] | None = None) -> int``
and ``if __name__ == "__main__": sys.exit(main())``):

1. add a :class:`NodeEntry` to :data:`NODES`; list only modules that exist (a launcher for a missing
   module is a defect, and the tests import every module listed here);
2. write ``exo_nodes/launchers/<name>`` with the text of :func:`launcher_script` and make it executable
   in git (``git update-index --chmod=+x exo_nodes/launchers/<name>``);
3. add ``"exo_nodes/launchers/<name>"`` to ``"lib/exo_nodes"`` in ``[tool.setuptools.data-files]``.

The executables planned by the issues are ``brake_logic``, ``brake_driver``, ``planner``, ``plant``,
``energy_monitor``, ``replay`` and ``recorder`` (issue 16; :data:`PLANNED`); each joins :data:`NODES`
when its module lands.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

PACKAGE = "exo_nodes"  # the ament package name (package.xml, resource/exo_nodes)

PLANNED = ("brake_logic", "brake_driver", "planner", "plant", "energy_monitor", "replay", "recorder")


@dataclass(frozen=True)
class NodeEntry:
    """One executable of the suite."""

    name: str  # executable name: `ros2 run exo_nodes <name>`, `exo run <name>`
    module: str  # module under exo_nodes (``nodes.<name>``), run as `python -m exo_nodes.<module>`
    description: str  # one line, shown by `exo run --list`

    @property
    def qualified_module(self) -> str:
        """``exo_nodes.<module>``."""
        return f"{PACKAGE}.{self.module}"


NODES: tuple[NodeEntry, ...] = (
    NodeEntry("brake_logic", "nodes.brake_logic",
              "knee-brake state machine: foot contact in, brake commands out"),
    NodeEntry("brake_driver", "nodes.brake_driver",
              "reference knee-brake driver: follows the heartbeat commands, "
              "locks a knee whose command is older than its deadline"),
    NodeEntry("energy_monitor", "nodes.energy_monitor",
              "the human's energy per step from the published data; "
              "records every topic to a rosbag2 MCAP bag"),
    NodeEntry("planner", "nodes.planner",
              "solves the gait; latched joint references and double-support plan, "
              "re-planned by parameter"),
    NodeEntry("plant", "nodes.plant", "the simulated walker: /clock, joint states, foot wrenches, markers; "
              "obeys the knee brakes"),
    NodeEntry("replay", "nodes.replay", "publishes a bag's messages with their recorded timing and QoS "
              "(as ros2 bag play)"),
    NodeEntry("recorder", "nodes.recorder", "records topics into a rosbag2 MCAP bag (as ros2 bag record)"),
)


class UnknownNodeError(LookupError):
    """No node of that name; the message is one line listing the known nodes."""


def normalize(name: str) -> str:
    """Executable name for user input: ``brake-logic`` and ``brake_logic`` are the same node."""
    return name.strip().replace("-", "_")


def names() -> list[str]:
    """The executable names, in table order."""
    return [n.name for n in NODES]


def lookup(name: str) -> NodeEntry:
    """The entry for ``name`` (dashes accepted); :class:`UnknownNodeError` if there is none."""
    wanted = normalize(name)
    for entry in NODES:
        if entry.name == wanted:
            return entry
    known = ", ".join(names()) or "none yet"
    raise UnknownNodeError(f"unknown node {name!r} (known nodes: {known})")


def load_main(entry: NodeEntry) -> Callable[[list[str] | None], int]:
    """The ``main(args)`` function of the node's module."""
    module = importlib.import_module(entry.qualified_module)
    main: Callable[[list[str] | None], int] = module.main
    return main


def launcher_script(entry: NodeEntry) -> str:
    """Text of ``exo_nodes/launchers/<name>``, installed as ``<prefix>/lib/exo_nodes/<name>``.

    Data files get no shebang rewrite, so the launcher finds the interpreter from its own location:
    ``<prefix>/lib/exo_nodes/<name>`` -> ``<prefix>/bin/python``.
    """
    return (
        "#!/bin/sh\n"
        f"# `ros2 run {PACKAGE} {entry.name}`: {entry.description}\n"
        f"# Generated from exo_nodes/runtime/registry.py (launcher_script); installed as "
        f"<prefix>/lib/{PACKAGE}/.\n"
        'prefix="$(cd "$(dirname "$0")/../.." && pwd)"\n'
        f'exec "$prefix/bin/python" -m {entry.qualified_module} "$@"\n'
    )
