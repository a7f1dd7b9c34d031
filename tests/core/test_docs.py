"""exo_core.docs: leaf fields with parameter types, and the Markdown parameter tables."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import pytest

from exo_core.common import config
from exo_core.common.config import param
from exo_core.docs import leaves, parameter_table_markdown
from exo_core.gait.solver import GaitSpec, SolverOptions
from exo_core.model.params import ModelParams


class Side(Enum):
    LEFT = "left"
    RIGHT = "right"


@dataclass(frozen=True)
class Inner:
    gain: float = param(2.0, "loop gain |K|", "N*m/rad", 0.0, 10.0, lo_open=True)


@dataclass(frozen=True)
class Table:
    rate: float = param(100.0, "command rate", "Hz", 1.0, 1000.0)
    count: int = param(3, "retries", "", 1, 5)
    side: Side = param(Side.LEFT, "which knee")
    enabled: bool = param(True, "brake enabled")
    limit: float | None = param(None, "torque limit (None: no limit)", "N*m", 0.0)
    inner: Inner = param(Inner(), "inner loop")


@dataclass(frozen=True)
class NoSpec:
    x: float = 1.0


def test_leaves_types_defaults_and_nesting() -> None:
    got = {leaf.name: leaf for leaf in leaves(Table, prefix="brake")}
    assert list(got) == ["brake.rate", "brake.count", "brake.side", "brake.enabled", "brake.limit",
                         "brake.inner.gain"]
    assert [got[n].kind for n in got] == ["double", "integer", "string", "bool", "double", "double"]
    assert got["brake.side"].enum is Side and got["brake.side"].default is Side.LEFT
    assert got["brake.limit"].optional and got["brake.limit"].default is None
    assert not got["brake.rate"].optional
    assert got["brake.inner.gain"].range_text() == "(0, 10] N*m/rad"
    assert got["brake.limit"].range_text() == "[0, inf) N*m or .inf (unset)"
    assert got["brake.side"].range_text() == "one of: left, right"
    assert got["brake.rate"].description() == "command rate [Hz]; allowed: [1, 1000]"
    # an instance's values are the defaults described
    assert leaves(Table(count=4), "")[1].default == 4


def test_leaves_rejects_fields_without_spec() -> None:
    with pytest.raises(TypeError, match="NoSpec.x has no ParamSpec"):
        leaves(NoSpec)


def test_markdown_table() -> None:
    md = parameter_table_markdown(Table)
    lines = md.splitlines()
    assert lines[0] == "| name | type | default | unit | range | description |"
    assert lines[2] == "| `rate` | double | `100` | Hz | [1, 1000] | command rate |"
    assert "| `side` | string | `left` | — | one of: left, right | which knee |" in lines
    assert "| `enabled` | bool | `true` | — | true or false | brake enabled |" in lines
    assert ("| `limit` | double | `.inf` | N*m | [0, inf) or .inf (unset) | torque limit (None: no limit) |"
            in lines)
    # a '|' in a doc line is escaped, so every row keeps its 6 columns
    assert r"| `inner.gain` | double | `2` | N*m/rad | (0, 10] | loop gain \|K\| |" in lines
    assert all(line.replace(r"\|", "").count("|") == 7 for line in lines)


@pytest.mark.parametrize("cls", [GaitSpec, SolverOptions, ModelParams])
def test_core_tables_render_every_leaf(cls: type) -> None:
    md = parameter_table_markdown(cls)
    names = [name for name, _, _ in config.iter_specs(cls())]
    assert len(md.splitlines()) == 2 + len(names)
    for name in names:
        assert f"| `{name}` |" in md


def test_field_default_factory_is_described() -> None:
    @dataclass(frozen=True)
    class WithFactory:
        inner: Inner = field(default_factory=Inner, metadata={"spec": config.ParamSpec("inner")})

    assert [leaf.name for leaf in leaves(WithFactory)] == ["inner.gain"]
