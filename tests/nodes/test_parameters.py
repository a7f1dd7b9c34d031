"""exo_nodes.runtime.parameters with real rclpy: descriptors, overrides, reading back, refusing bad values."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from _harness import Processes, wait_for
from _probe_client import Probe, ping_until
from _probe_node import Mode, ProbeConfig
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from exo_core.common.config import check, param
from exo_core.common.errors import ParameterError
from exo_core.gait.solver import GaitSpec
from exo_nodes.runtime.parameters import config_from_node, declare_config, on_set_parameters


@dataclass(frozen=True)
class Window:
    """A table with a cross-field rule (checked in __post_init__, like ModelParams)."""

    low: float = param(0.2, "lower edge", "m", 0.0, 1.0)
    high: float = param(0.8, "upper edge", "m", 0.0, 1.0)

    def __post_init__(self) -> None:
        check(self)
        if self.low >= self.high:
            raise ParameterError(f"low must be below high ({self.high:g} m), got {self.low:g}.")


def set_one(node, name: str, value) -> tuple[bool, str]:
    result = node.set_parameters([Parameter(name, value=value)])[0]
    return result.successful, result.reason


def test_descriptors(ros) -> None:
    node = ros.node("descriptors")
    declare_config(node, ProbeConfig)
    gain, retries, mode, limit = node.describe_parameters(["gain", "retries", "mode", "limit"])
    assert gain.type == ParameterType.PARAMETER_DOUBLE
    assert gain.description == "a gain [N*m/rad]; allowed: (0, 10]"
    assert gain.additional_constraints == "(0, 10] N*m/rad"
    assert (gain.floating_point_range[0].from_value, gain.floating_point_range[0].to_value) == (0.0, 10.0)
    assert retries.type == ParameterType.PARAMETER_INTEGER
    assert (retries.integer_range[0].from_value, retries.integer_range[0].to_value) == (1, 5)
    assert mode.type == ParameterType.PARAMETER_STRING and mode.additional_constraints == "one of: hold, free"
    assert limit.type == ParameterType.PARAMETER_DOUBLE and not limit.floating_point_range  # hi is inf
    assert limit.additional_constraints == "[0, inf) N*m or .inf (unset)"
    assert not any(d.read_only or d.dynamic_typing for d in (gain, retries, mode, limit))
    assert node.get_parameter("limit").value == math.inf  # unset is a value: ros2 param dump writes it
    assert config_from_node(node, ProbeConfig) == ProbeConfig()  # limit unset -> None


def test_numbers_given_as_text_or_integers_are_doubles(ros) -> None:
    """ros2 param load re-guesses types from text: 1e-05 and inf of a dumped file arrive as strings."""
    node = ros.node("as_text")
    declare_config(node, ProbeConfig)
    assert set_one(node, "gain", "1e-05") == (True, "") and node.get_parameter("gain").value == 1e-05
    assert set_one(node, "gain", 2) == (True, "") and node.get_parameter("gain").value == 2.0
    assert set_one(node, "limit", "3.5") == (True, "") and config_from_node(node, ProbeConfig).limit == 3.5
    assert set_one(node, "limit", "inf") == (True, "") and config_from_node(node, ProbeConfig).limit is None
    ok, reason = set_one(node, "gain", "strong")
    assert not ok and "Wrong parameter type" in reason
    assert set_one(node, "mode", "1") == (False, "mode must be one of: hold, free, got '1'.")


def test_integer_range_of_open_bounds(ros) -> None:
    @dataclass(frozen=True)
    class Open:
        n: int = param(3, "count", "", 0, 10, lo_open=True, hi_open=True)

    node = ros.node("open_int")
    declare_config(node, Open)
    r = node.describe_parameter("n").integer_range[0]
    assert (r.from_value, r.to_value, r.step) == (1, 9, 1)


def test_float_field_with_an_integer_default_is_a_double(ros) -> None:
    @dataclass(frozen=True)
    class IntDefault:
        offset: float = param(0, "offset", "m", -1.0, 1.0)

    node = ros.node("int_default")
    declare_config(node, IntDefault)
    assert node.get_parameter("offset").type_ == Parameter.Type.DOUBLE
    assert set_one(node, "offset", 0.5) == (True, "")


def test_set_through_the_node_api(ros) -> None:
    node = ros.node("set_api")
    declare_config(node, ProbeConfig)
    assert set_one(node, "gain", 2.5) == (True, "")
    assert set_one(node, "mode", "free") == (True, "")
    assert set_one(node, "limit", 40.0) == (True, "")
    assert config_from_node(node, ProbeConfig) == ProbeConfig(gain=2.5, mode=Mode.FREE, limit=40.0)
    # refused, with a sentence naming the parameter and the range:
    assert set_one(node, "gain", 0.0) == (False, "gain must be in (0, 10] N*m/rad, got 0.0.")  # open bound
    assert set_one(node, "limit", math.nan) == (False, "limit must be in [0, inf) N*m, got nan.")
    assert set_one(node, "limit", -1.0) == (False, "limit must be in [0, inf) N*m, got -1.0.")
    assert set_one(node, "mode", "loose") == (False, "mode must be one of: hold, free, got 'loose'.")
    # outside a closed descriptor range rclpy refuses before our callback, with its own sentence:
    ok, reason = set_one(node, "gain", 11.0)
    assert not ok and reason.startswith("Parameter gain out of range") and "Max: 10.0" in reason
    ok, reason = set_one(node, "gain", math.nan)
    assert not ok and "gain" in reason and "nan" in reason
    ok, reason = set_one(node, "retries", 9)
    assert not ok and "retries" in reason and "Max: 5" in reason
    ok, reason = set_one(node, "retries", 2.0)  # static typing: a double for an integer, refused everywhere
    assert not ok and reason.startswith("Wrong parameter type")
    assert config_from_node(node, ProbeConfig) == ProbeConfig(gain=2.5, mode=Mode.FREE, limit=40.0)
    assert set_one(node, "gain", 3) == (True, "")  # an integer for a double: as on the command line
    gain = node.get_parameter("gain")
    assert gain.type_ == Parameter.Type.DOUBLE and gain.value == 3.0


def test_cross_field_rule_and_prefix(ros) -> None:
    node = ros.node("window")
    declare_config(node, Window, prefix="window")
    declare_config(node, GaitSpec, prefix="gait.")
    assert node.has_parameter("window.low") and node.has_parameter("gait.step_length")
    assert set_one(node, "window.low", 0.9) == (False, "low must be below high (0.8 m), got 0.9.")
    assert set_one(node, "window.high", 0.95) == (True, "")
    assert set_one(node, "window.low", 0.9) == (True, "")
    assert config_from_node(node, Window, "window") == Window(0.9, 0.95)
    assert set_one(node, "gait.step_length", 0.0) == (False, "gait.step_length must be in (0, 2] m, got 0.0.")
    # an atomic change of both edges is judged as a whole
    result = node.set_parameters_atomically([Parameter("window.low", value=0.1), Parameter("window.high",
                                                                                          value=0.2)])
    assert result.successful
    assert config_from_node(node, Window, "window") == Window(0.1, 0.2)


@dataclass(frozen=True)
class Band:
    """A table whose cross-field rule lives outside the class (like
    exo_core.brake.machine.validate_config)."""

    on: float = param(100.0, "upper threshold", "N", 0.0, 1000.0)
    off: float = param(40.0, "lower threshold", "N", 0.0, 1000.0)


def band_rules(band: Band) -> list[str]:
    return [] if band.off < band.on else [f"off must be below on ({band.on:g} N), got {band.off:g} N."]


def test_validator_for_rules_outside_the_class(ros) -> None:
    node = ros.node("band")
    declare_config(node, Band, validator=band_rules)
    assert set_one(node, "off", 150.0) == (False, "off must be below on (100 N), got 150 N.")
    assert set_one(node, "on", 200.0) == (True, "")
    assert set_one(node, "off", 150.0) == (True, "")
    assert config_from_node(node, Band, validator=band_rules) == Band(200.0, 150.0)
    bad_start = ros.node("band_bad", parameter_overrides=[Parameter("off", value=500.0)])
    with pytest.raises(ParameterError, match=r"^off must be below on \(100 N\), got 500 N\.$"):
        declare_config(bad_start, Band, validator=band_rules)


def test_on_set_parameters_helper_alone(ros) -> None:
    node = ros.node("helper")
    declare_config(node, ProbeConfig, validate_changes=False)
    check_change = on_set_parameters(node, ProbeConfig)
    assert check_change([Parameter("gain", value=3.0)]).successful
    assert check_change([Parameter("other", value="anything")]).successful  # not ours
    assert check_change([Parameter("limit", value=math.inf)]).successful  # .inf: unset
    bad = check_change([Parameter("limit", value=-1.0)])
    assert not bad.successful and bad.reason == "limit must be in [0, inf) N*m, got -1.0."


def test_startup_overrides(ros) -> None:
    overrides = [Parameter("gain", value=2), Parameter("limit", value=5.0), Parameter("mode", value="free")]
    node = ros.node("overrides", parameter_overrides=overrides)
    declare_config(node, ProbeConfig(retries=4))  # an instance's values are the defaults
    assert node.get_parameter("gain").type_ == Parameter.Type.DOUBLE  # the integer 2 became 2.0
    assert config_from_node(node, ProbeConfig) == ProbeConfig(gain=2.0, retries=4, mode=Mode.FREE, limit=5.0)


@pytest.mark.parametrize("override, sentence", [
    (Parameter("gain", value=0.0), "gain must be in (0, 10] N*m/rad, got 0.0."),
    (Parameter("gain", value=math.nan), "gain must be in (0, 10] N*m/rad, got nan."),
    (Parameter("gain", value="big"), "gain must be a number ((0, 10] N*m/rad), got 'big'."),
    (Parameter("retries", value=True), "retries must be an integer ([1, 5]), got True."),
    (Parameter("mode", value="loose"), "mode must be one of: hold, free, got 'loose'."),
])
def test_bad_startup_override_declares_nothing(ros, override: Parameter, sentence: str) -> None:
    node = ros.node("bad_override", parameter_overrides=[override])
    with pytest.raises(ParameterError) as err:
        declare_config(node, ProbeConfig)
    assert str(err.value) == sentence
    assert not node.has_parameter("gain")


def test_parameter_client_from_another_node(ros) -> None:
    server = ros.node("param_server")
    declare_config(server, ProbeConfig)
    client = AsyncParameterClient(ros.node("param_client"), "param_server")
    assert client.wait_for_services(timeout_sec=10.0)

    def set_remote(name: str, value) -> tuple[bool, str]:
        future = client.set_parameters([Parameter(name, value=value)])
        wait_for(future.done, 10.0, "set_parameters reply")
        result = future.result().results[0]
        return result.successful, result.reason

    assert set_remote("gain", 4.0) == (True, "")
    assert set_remote("limit", 12) == (True, "")  # as `ros2 param set /param_server limit 12`
    assert set_remote("gain", 0.0) == (False, "gain must be in (0, 10] N*m/rad, got 0.0.")
    assert set_remote("limit", math.nan) == (False, "limit must be in [0, inf) N*m, got nan.")
    assert config_from_node(server, ProbeConfig).gain == 4.0


def test_parameter_client_to_another_process(ros, processes: Processes) -> None:
    probe = Probe(ros, processes, "-p", "gain:=3", "-p", "limit:=7.5", name="param_probe")
    probe.ready()
    client = AsyncParameterClient(probe.node, "probe")
    assert client.wait_for_services(timeout_sec=10.0)
    future = client.set_parameters([Parameter("gain", value=-1.0), Parameter("retries", value=5),
                                    Parameter("gain", value=0.0)])
    wait_for(future.done, 10.0, "set_parameters reply")
    results = [(r.successful, r.reason) for r in future.result().results]
    assert results[1] == (True, "")
    assert not results[0][0] and "gain" in results[0][1]
    assert results[2] == (False, "gain must be in (0, 10] N*m/rad, got 0.0.")
    reply = ping_until(probe.ping, probe.pongs, "config")
    assert reply.startswith("config ProbeConfig(gain=3.0, retries=5, mode=<Mode.HOLD: 'hold'>, limit=7.5) ")
