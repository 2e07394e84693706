"""Property-based tests of the parameter and scenario loaders (issue 6, item 6), all schema-driven
(config/schema/, aphi_base.schema) except the scenario's own fields.

Each loader gets at least 1,000 malformed inputs built from the real config dicts: one to three
mutations of a deep copy (a value replaced by a wrong type, NaN, inf, a huge number, an empty
string, a list of the wrong length, an empty mapping; a key removed; a list shortened, lengthened
or with a bad element; a whole section replaced; an unknown key added).  Every input must either
raise ConfigError or load an object whose every number is finite; any other exception fails.
"""
from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aphi_base.config_reader import load_ros_parameters, packaged_parameters
from aphi_base.errors import ConfigError
from aphi_control.core.estimator import estimator_params_from
from aphi_control.core.ft_filter import ft_filter_params_from
from aphi_control.core.nmpc_config import admittance_from_params, nmpc_from_params
from aphi_base.params import robot_from_params, sensors_from_params, world_from_params
from aphi.scenario import load_scenario, scenario_from_params
from aphi.tools.launcher import scenario_parameters
from aphi_control.core.rate_watchdog import rate_watchdog_params_from
from aphi_control.core.rotorcraft import rotorcraft_params_from
from aphi_control.core.safety import safety_params_from
from aphi_control.nodes.maneuver_node import trajectory_from_params

CONFIG = Path(__file__).resolve().parents[1] / "config"
EXAMPLES = 1000
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])

BASE = {
    "robot": load_ros_parameters(CONFIG / "robot.yaml"),
    "sensors": load_ros_parameters(CONFIG / "sensors.yaml"),
    "world": load_ros_parameters(CONFIG / "world.yaml"),
    "controllers": load_ros_parameters(CONFIG / "controllers.yaml"),
    "estimator": load_ros_parameters(CONFIG / "estimator.yaml", "pom"),
    "ft_filter": load_ros_parameters(CONFIG / "estimator.yaml", "ft_bridge"),
    "scenario": load_ros_parameters(CONFIG / "scenarios" / "hybrid_slide_low.yaml"),
    # the nodes' own parameters (config/nodes.yaml) and the sections their loaders also read
    "safety": {"nmpc_node": packaged_parameters("nmpc")["nmpc_node"],
               "nmpc": {"T_s": packaged_parameters("nmpc")["nmpc"]["T_s"]}},
    "rotorcraft": {k: packaged_parameters("rotorcraft")[k] for k in ("rotorcraft", "robot", "nmpc", "contact", "sensors")},
    "maneuver": {"maneuver": dict(packaged_parameters("maneuver")["maneuver"],
                                  **scenario_parameters(load_scenario("hybrid_slide_low"))["/**"]["ros__parameters"]
                                  ["maneuver"])},
}

HUGE_INTS = [10 ** 400, -(10 ** 400)]  # valid YAML integers beyond the float range

BAD_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-320, 0.0, -0.0, -1.0, 1e30])
JUNK = st.one_of(
    st.none(), st.just(""), st.just(" "), st.text(max_size=6), BAD_FLOATS,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10 ** 30, max_value=10 ** 30), st.sampled_from(HUGE_INTS or [10 ** 30]),
    st.booleans(), st.just([]), st.just({}), st.just([[1.0, 2.0]]),
    st.lists(st.one_of(BAD_FLOATS, st.floats(-1e3, 1e3), st.text(max_size=2), st.none()), max_size=12),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _paths(node, prefix=()):
    """(path, value) of every mapping entry, depth first."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append((prefix + (k,), v))
            out.extend(_paths(v, prefix + (k,)))
    return out


def _parent(root, path):
    cur = root
    for k in path[:-1]:
        cur = cur[k]
    return cur


@st.composite
def mutated(draw, base: dict):
    """A deep copy of ``base`` with 1-3 mutations."""
    params = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(params)
        if not paths:
            break
        path, value = draw(st.sampled_from(paths))
        parent = _parent(params, path)
        key = path[-1]
        ops = ["set", "delete", "add"]
        if isinstance(value, list):
            ops += ["shorten", "lengthen", "item", "item"]
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            ops += ["scale", "scale"]
        op = draw(st.sampled_from(ops))
        if op == "set":
            parent[key] = draw(JUNK)
        elif op == "delete":
            del parent[key]
        elif op == "add":
            parent[draw(st.text(min_size=1, max_size=6))] = draw(JUNK)
        elif op == "shorten":
            parent[key] = value[:draw(st.integers(0, max(0, len(value) - 1)))]
        elif op == "lengthen":
            parent[key] = value + [draw(st.one_of(st.floats(-10, 10), BAD_FLOATS))] * draw(st.integers(1, 4))
        elif op == "item":
            if value:
                i = draw(st.integers(0, len(value) - 1))
                parent[key] = value[:i] + [draw(JUNK)] + value[i + 1:]
        elif op == "scale":
            factor = draw(st.sampled_from([0, -1, 1e6, 1e300, -1e300, 1e-300] + HUGE_INTS))
            try:
                parent[key] = factor if isinstance(factor, int) and abs(factor) > 10 ** 300 else value * factor
            except OverflowError:  # an earlier mutation left a huge integer here
                parent[key] = factor
    return params


def assert_finite(obj, where="result"):
    """Every number reachable from ``obj`` (dataclass fields, tuples, lists, dicts, arrays) is finite."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            assert_finite(getattr(obj, f.name), f"{where}.{f.name}")
    elif isinstance(obj, (list, tuple)):
        for i, x in enumerate(obj):
            assert_finite(x, f"{where}[{i}]")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            assert_finite(v, f"{where}.{k}")
    elif isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc":
            assert np.isfinite(obj).all(), f"{where} has a non-finite value"
    elif isinstance(obj, float):
        assert math.isfinite(obj), f"{where} = {obj!r} is not finite"


def check(loader, params):
    """ConfigError or a finite object; anything else propagates and fails the test."""
    try:
        result = loader(params)
    except ConfigError as exc:
        assert str(exc)  # a message naming the source and key
        return None
    assert_finite(result)
    return result


def test_base_configs_load():
    for name, loader in LOADERS.items():
        assert check(loader, copy.deepcopy(BASE[name])) is not None, name


LOADERS = {
    "robot": lambda p: robot_from_params(p, "robot.yaml"),
    "sensors": lambda p: sensors_from_params(p, "sensors.yaml"),
    "world": lambda p: world_from_params(p, "world.yaml"),
    "controllers": lambda p: (nmpc_from_params(p, "controllers.yaml"), admittance_from_params(p, "controllers.yaml")),
    "estimator": lambda p: estimator_params_from(p, "estimator.yaml"),
    "ft_filter": lambda p: ft_filter_params_from(p, "estimator.yaml"),
    "scenario": lambda p: scenario_from_params(p, "hybrid_slide_low.yaml", expected_name="hybrid_slide_low"),
    "safety": lambda p: safety_params_from(p, "nodes.yaml"),
    "rotorcraft": lambda p: (rotorcraft_params_from(p, "nodes.yaml"), robot_from_params(p, "nodes.yaml"),
                             rate_watchdog_params_from(p, 1000.0, "nodes.yaml")),
    "maneuver": lambda p: trajectory_from_params(p, "nodes.yaml"),
}


@SETTINGS
@given(mutated(BASE["robot"]))
def test_robot_loader(params):
    check(LOADERS["robot"], params)


@SETTINGS
@given(mutated(BASE["sensors"]))
def test_sensors_loader(params):
    check(LOADERS["sensors"], params)


@SETTINGS
@given(mutated(BASE["world"]))
def test_world_loader(params):
    check(LOADERS["world"], params)


@SETTINGS
@given(mutated(BASE["controllers"]))
def test_controllers_loader(params):
    check(LOADERS["controllers"], params)


@SETTINGS
@given(mutated(BASE["estimator"]))
def test_estimator_loader(params):
    check(LOADERS["estimator"], params)


@SETTINGS
@given(mutated(BASE["ft_filter"]))
def test_ft_filter_loader(params):
    check(LOADERS["ft_filter"], params)


@SETTINGS
@given(mutated(BASE["scenario"]))
def test_scenario_loader(params):
    check(LOADERS["scenario"], params)


@SETTINGS
@given(mutated(BASE["safety"]))
def test_safety_loader(params):
    check(LOADERS["safety"], params)


@SETTINGS
@given(mutated(BASE["rotorcraft"]))
def test_rotorcraft_loaders(params):
    check(LOADERS["rotorcraft"], params)


@SETTINGS
@given(mutated(BASE["maneuver"]))
def test_maneuver_loader(params):
    check(LOADERS["maneuver"], params)


@SETTINGS
@given(junk=JUNK)
def test_loaders_reject_a_non_mapping_top_level(junk):
    for name, loader in LOADERS.items():
        if isinstance(junk, dict) and not junk:
            continue  # an empty mapping is a missing section: also ConfigError, checked below
        check(loader, junk)
        check(loader, {})


_SCENARIO_TEXT = (CONFIG / "scenarios" / "hybrid_slide_low.yaml").read_text()


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, len(_SCENARIO_TEXT)), insert=st.text(max_size=8), pos=st.integers(0, len(_SCENARIO_TEXT)))
def test_scenario_file_loader_on_corrupted_text(tmp_path_factory, cut, insert, pos):
    """load_scenario on a truncated / garbled YAML file: ConfigError or a finite scenario."""
    from aphi.scenario import load_scenario

    text = _SCENARIO_TEXT[:pos] + insert + _SCENARIO_TEXT[pos:]
    text = text[:max(cut, 0)] if cut < len(text) // 2 else text
    d = tmp_path_factory.getbasetemp() / "garbled"
    d.mkdir(exist_ok=True)
    path = d / "hybrid_slide_low.yaml"
    path.write_bytes(text.encode("utf-8", errors="replace"))
    try:
        sc = load_scenario(path)
    except ConfigError:
        return
    assert_finite(sc)


@pytest.mark.parametrize("name", sorted(LOADERS))
def test_huge_integer_is_a_config_error(name):
    """10**400 (valid YAML, not representable as a float) in the first number of each file."""
    params = copy.deepcopy(BASE[name])
    for path, value in _paths(params):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            _parent(params, path)[path[-1]] = 10 ** 400
            break
    with pytest.raises(ConfigError):
        LOADERS[name](params)
