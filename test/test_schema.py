"""The parameter schema (config/schema/, aphi_base.schema): the validator, the schema against the
packaged config (each parameter once, each default once, nothing defaulted elsewhere) and the
generated reference docs/PARAMETERS.md."""
from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from aphi_base.config_reader import CONFIG_FILES, flatten, packaged_parameters
from aphi_base.errors import ConfigError
from aphi_base.param_rules import RULES
from aphi_base.schema import Entry, Schema, load_schema

from conftest import CONFIG, REPO


def entry(name="s.x", type="double", **kw) -> Entry:
    return Entry(name=name, type=type, unit=kw.pop("unit", "m"), description="d", read_only=True, **kw)


def schema(*entries: Entry) -> Schema:
    return Schema(entries)


def rejects(s: Schema, flat: dict, key: str, expected: str) -> ConfigError:
    with pytest.raises(ConfigError) as e:
        s.validate(flat, "src.yaml")
    assert e.value.key == key, str(e.value)
    assert expected in e.value.expected, str(e.value)
    assert "src.yaml" in str(e.value) and f"'{key}'" in str(e.value)
    return e.value


# --------------------------------------------------------------------------- the validator


@pytest.mark.parametrize("kw, bad, good, expected", [
    (dict(gt=0.0), 0.0, 1e-9, "a number > 0"),
    (dict(ge=0.0), -1e-9, 0.0, "a number >= 0"),
    (dict(lt=1.0), 1.0, 0.999, "a number < 1"),
    (dict(le=1.0), 1.5, 1.0, "a number <= 1"),
    (dict(gt=0.0, le=0.1), 0.2, 0.1, "a number in (0, 0.1]"),
    (dict(ge=-1.0, lt=1.0), -2.0, -1.0, "a number in [-1, 1)"),
])
def test_each_bound_rejects_naming_the_key(kw, bad, good, expected):
    s = schema(entry(**kw))
    rejects(s, {"s.x": bad}, "s.x", expected)
    assert s.validate({"s.x": good}, "src") == {"s.x": good}


@pytest.mark.parametrize("type_, value, expected", [
    ("double", "fast", "a number"), ("double", True, "a number"), ("double", None, "a number"),
    ("double", math.nan, "a finite number"), ("double", math.inf, "a finite number"),
    ("double", 10 ** 400, "a finite number"),
    ("integer", 6.5, "an integer"), ("integer", 6.0, "an integer"), ("integer", True, "an integer"),
    ("integer", 2 ** 63, "64-bit"),
    ("bool", 1, "true or false"), ("bool", "true", "true or false"),
    ("string", 3, "a string"),
    ("double_array", 3.0, "a list of numbers"), ("double_array", "1, 2", "a list of numbers"),
    ("double_array", {"a": 1.0}, "a list of numbers"),
    ("string_array", "abc", "a list of strings"), ("integer_array", [1.5], "an integer"),
])
def test_types_are_checked(type_, value, expected):
    rejects(schema(entry(type=type_)), {"s.x": value}, "s.x" if not isinstance(value, list) else "s.x[0]", expected)


def test_values_are_normalised():
    s = schema(entry("s.a"), entry("s.b", "double_array"), entry("s.c", "integer"), entry("s.d", "string_array"))
    out = s.validate({"s.a": 3, "s.b": (1, 2.5), "s.c": 4, "s.d": ("x",)}, "src")
    assert out == {"s.a": 3.0, "s.b": [1.0, 2.5], "s.c": 4, "s.d": ["x"]}
    assert isinstance(out["s.a"], float) and all(isinstance(x, float) for x in out["s.b"])


def test_array_validations_name_the_element():
    s = schema(entry(type="double_array", length=3, ge=0.0))
    rejects(s, {"s.x": [1.0, 2.0]}, "s.x", "a list of exactly 3 numbers (got 2)")
    rejects(s, {"s.x": [1.0, -2.0, 0.0]}, "s.x[1]", ">= 0")
    rejects(s, {"s.x": [1.0, "a", 0.0]}, "s.x[1]", "a number")
    s = schema(entry(type="double_array", min_length=1, increasing=True, unit="s"))
    rejects(s, {"s.x": []}, "s.x", "a non-empty list of numbers")
    rejects(s, {"s.x": [0.0, 1.0, 1.0]}, "s.x", "strictly increasing times")
    assert s.validate({"s.x": [0.0, 0.5]}, "src") == {"s.x": [0.0, 0.5]}


def test_choices_and_strings():
    s = schema(entry(type="string", one_of=("lockstep", "realtime"), unit="-"))
    rejects(s, {"s.x": "fast"}, "s.x", "one of ['lockstep', 'realtime']")
    s = schema(entry(type="integer", one_of=(1, 3, 4, 6), unit="1"))
    rejects(s, {"s.x": 2}, "s.x", "one of [1, 3, 4, 6]")
    s = schema(entry(type="string_array", one_of=("a", "b"), unit="-"))
    rejects(s, {"s.x": ["a", "c"]}, "s.x[1]", "one of ['a', 'b']")
    s = schema(entry(type="string_array", not_empty=True, unit="-"))
    rejects(s, {"s.x": ["a", " "]}, "s.x[1]", "a non-empty string")
    assert s.validate({"s.x": []}, "src") == {"s.x": []}


def test_missing_unknown_and_misplaced_keys():
    s = schema(entry("a.b.x"), entry("a.b.y"), entry("a.z"))
    good = {"a.b.x": 1.0, "a.b.y": 2.0, "a.z": 3.0}
    rejects(s, {"a.b.x": 1.0, "a.z": 3.0}, "a.b.y", "this key to be present")
    rejects(s, {"a.z": 3.0}, "a.b", "this key to be present")  # a whole missing section is named
    rejects(s, {**good, "a.w": 1.0}, "a.w", "a known parameter")
    rejects(s, {"a.b": 5.0, "a.z": 3.0}, "a.b", "a mapping")
    assert s.validate({"a.z": 3.0}, "src", partial=True) == {"a.z": 3.0}


def test_a_custom_rule_runs_once_its_keys_are_present():
    full = load_schema()
    s = full.select(("robot.rotors.thrust_min", "robot.rotors.thrust_max"))
    with pytest.raises(ConfigError) as e:
        s.validate({"robot.rotors.thrust_min": 2.0, "robot.rotors.thrust_max": 1.0}, "src")
    assert e.value.key == "robot.rotors.thrust_max" and "reversed" in str(e.value)
    # nmpc.T_s alone (the admittance node): the T_s / contact.timestep rule does not run
    assert full.select(("nmpc.T_s",)).validate({"nmpc.T_s": 0.0045}, "src") == {"nmpc.T_s": 0.0045}
    with pytest.raises(ConfigError) as e:
        full.select(("nmpc.T_s", "contact.timestep")).validate({"nmpc.T_s": 0.0045, "contact.timestep": 0.001}, "src")
    assert e.value.key == "nmpc.T_s" and "multiple of contact.timestep" in str(e.value)
    with pytest.raises(ConfigError, match="multiple of contact.timestep"):  # T_s / dt = inf (hypothesis found it)
        full.select(("nmpc.T_s", "contact.timestep")).validate({"nmpc.T_s": 0.004, "contact.timestep": 1e-320}, "src")


def test_ros_ranges_are_inclusive_and_strictness_is_stated():
    e = entry(gt=0.0, le=0.1)
    assert e.range() == (0.0, 0.1) and "(0, 0.1]" in e.constraints()
    assert entry(type="integer", gt=0, lt=10).range() == (1, 9)
    assert entry(gt=0.0).range() is None and "> 0" in entry(gt=0.0).constraints()
    assert entry(type="double_array", ge=0.0, le=1.0).range() is None  # ROS ranges are for scalars


def test_schema_files_are_checked(tmp_path):
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"s": {"x": {"type": "double", "unit": "m"}}}))
    with pytest.raises(ConfigError, match="s.x.description"):
        load_schema(tmp_path)
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"s": {"x": {"type": "float", "unit": "m", "description": "d"}}}))
    with pytest.raises(ConfigError, match="s.x.type"):
        load_schema(tmp_path)
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(
        {"s": {"x": {"type": "double", "unit": "m", "description": "d", "validation": {"custom": ["nope"]}}}}))
    with pytest.raises(ConfigError, match="custom"):
        load_schema(tmp_path)


# --------------------------------------------------------------------------- schema and config


def _packaged_values() -> dict[str, list[str]]:
    """Every packaged parameter value: dotted name -> ['file:node key', ...]."""
    seen: dict[str, list[str]] = {}
    for fname in CONFIG_FILES:
        doc = yaml.safe_load((CONFIG / fname).read_text())
        for node_key, section in doc.items():
            for name in flatten(section["ros__parameters"]):
                seen.setdefault(name, []).append(f"{fname}:{node_key}")
    return seen


def test_every_packaged_value_has_a_schema_entry_and_every_entry_exactly_one_value():
    values = _packaged_values()
    s = load_schema().instantiate(values)  # the named maps (world.surfaces.NAME) as packaged
    assert not sorted(set(values) - set(s.entries)), "packaged values without a schema entry"
    missing = sorted(n for n in set(s.entries) - set(values) if not s[n].optional)
    assert not missing, f"schema entries without a packaged value: {missing}"
    twice = {k: v for k, v in values.items() if len(v) != 1}
    assert not twice, f"parameters with more than one packaged value: {twice}"


def test_every_entry_has_a_description_a_unit_and_a_validation():
    s = load_schema()
    assert len(s) > 150
    for e in s:
        assert e.description and e.unit and e.constraints(), e.name
    assert set(s.sections) == {p.stem for p in (CONFIG / "schema").glob("*.yaml")}


def test_rules_are_used_and_read_known_keys():
    s = load_schema()
    used = {name for e in s for name in e.custom}
    assert used == set(RULES), f"unused rules: {set(RULES) - used}"
    for rule in RULES.values():
        assert all(k in s for k in rule.keys), rule.name


def _node_classes():
    from aphi.tools.params import node_classes

    return node_classes()


def test_each_node_has_a_packaged_value_for_every_parameter_and_they_validate():
    from aphi_ros.node import descriptor

    classes = _node_classes()
    assert set(classes) == {"simulator", "rotorcraft", "pom", "ft_bridge", "maneuver", "admittance", "nmpc"}
    for name, cls in classes.items():
        packaged = flatten(packaged_parameters(name))
        node_schema = load_schema().select(cls.declared_sections()).instantiate(packaged)
        missing = [e.name for e in node_schema if e.name not in packaged and not e.optional]
        assert not missing, f"{name}: no packaged value for {missing}"
        values = node_schema.validate({e.name: packaged[e.name] for e in node_schema if e.name in packaged},
                                      f"{name} packaged")
        for e in node_schema:
            d = descriptor(e, values)
            assert d.description.endswith(f"[{e.unit}]") and d.additional_constraints and not d.dynamic_typing


def test_loaders_read_the_packaged_config():
    from aphi_control.core.estimator import load_estimator_params
    from aphi_control.core.ft_filter import load_ft_filter_params
    from aphi_control.core.nmpc_config import load_admittance, load_nmpc
    from aphi_control.core.rate_watchdog import load_rate_watchdog_params
    from aphi_control.core.rotorcraft import load_rotorcraft_params
    from aphi_control.core.safety import load_safety_params
    from aphi_base.params import load_robot, load_sensors, load_world

    load_robot(), load_sensors(), load_world(), load_nmpc(), load_admittance()
    load_estimator_params(), load_ft_filter_params()
    nodes = yaml.safe_load((CONFIG / "nodes.yaml").read_text())
    own = nodes["/**"]["ros__parameters"]
    q = own["nmpc_node"]
    sp = load_safety_params()
    assert (sp.max_estimate_age_s, sp.hold_time_s, sp.retract_distance_m) == (q["max_estimate_age"], q["hold_time"],
                                                                             q["retract_distance"])
    assert sp.control_period_s == load_nmpc().T_s
    r = own["rotorcraft"]
    rc = load_rotorcraft_params()
    assert (rc.watchdog_timeout_s, rc.ramp_down_s) == (r["watchdog_timeout"], r["ramp_down_duration"])
    assert rc.control_period_s == load_nmpc().T_s and rc.physics_step_s == load_world().contact.timestep_s
    assert rc.failure.residual_threshold_hz == r["failure_residual_threshold"]
    assert rc.failure.persistence_s == r["failure_persistence"]
    assert load_rate_watchdog_params(1000.0).window_s == r["rate_window"]


def test_choice_lists_agree_with_the_code():
    from aphi.tools.launcher import CONFIG_FILES as LAUNCHED, NODES
    from aphi_msgs_doc.contract import load_contract
    from aphi_control.core.nmpc_config import CONTROLLERS, WEIGHT_GROUPS

    s = load_schema()
    assert s["nmpc.controller"].one_of == CONTROLLERS
    assert s["sim.graph_nodes"].custom == ("contract_nodes",) and s["sim.graph_nodes"].one_of is None
    assert NODES == load_contract().nodes  # the launcher's list is the contract's
    for controller, groups in WEIGHT_GROUPS.items():
        assert [e.name.split(".")[-1] for e in s.select((f"nmpc.weights.{controller}",))] == list(groups)
    assert LAUNCHED is CONFIG_FILES


# --------------------------------------------------------------------------- no defaults elsewhere

PARAMETER_MODULES = sorted(str(p.relative_to(REPO)) for d in ("aphi_base", "aphi_control/core", "aphi_sim/core",
                                                              "aphi_faults") for p in (REPO / d).rglob("*.py"))
"""Every pure module: a *Params dataclass anywhere in them is held to the rule."""
NODE_FILES = sorted((REPO / "aphi_control" / "nodes").glob("*_node.py")) + [REPO / "aphi_sim" / "nodes" /
                                                                            "simulator_node.py",
                                                                            REPO / "aphi_ros" / "node.py"]


def _is_dataclass(cls: ast.ClassDef) -> bool:
    for d in cls.decorator_list:
        target = d.func if isinstance(d, ast.Call) else d
        if (isinstance(target, ast.Name) and target.id == "dataclass") or \
                (isinstance(target, ast.Attribute) and target.attr == "dataclass"):
            return True
    return False


def test_parameter_dataclasses_have_no_field_defaults():
    """Values come from config/ only: a *Params dataclass field with a default would be a second copy
    (``source``, where the values were read from, is no parameter)."""
    offenders, checked = [], 0
    for rel in PARAMETER_MODULES:
        tree = ast.parse((REPO / rel).read_text())
        for cls in [n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and _is_dataclass(n)
                    and n.name.endswith("Params")]:
            checked += 1
            for stmt in cls.body:
                if isinstance(stmt, ast.AnnAssign) and stmt.value is not None and stmt.target.id != "source":
                    offenders.append(f"{rel}:{cls.name}.{stmt.target.id}")
    assert checked >= 20
    assert not offenders, f"parameter dataclass fields with defaults: {offenders}"


def test_nodes_carry_no_defaults():
    """No OWN_DEFAULTS (or any module-level dict of parameter values) in the node modules; the node base
    and the Reader take no default either."""
    for path in NODE_FILES:
        tree = ast.parse(path.read_text())
        names = {t.id for n in ast.walk(tree) if isinstance(n, (ast.Assign, ast.AnnAssign))
                 for t in (n.targets if isinstance(n, ast.Assign) else [n.target]) if isinstance(t, ast.Name)}
        assert not names & {"OWN_DEFAULTS", "DEFAULT_MANEUVER", "SIM_DEFAULTS", "LIVE", "OWNED"}, path
    from aphi_base.config_reader import Reader
    import inspect

    for method in ("number", "integer", "boolean", "string", "vector"):
        assert "default" not in inspect.signature(getattr(Reader, method)).parameters, method


def test_dataclass_introspection_agrees():
    """The same rule seen at run time, for the dataclasses the ast test found."""
    from aphi_control.core import estimator, ft_filter, nmpc_config, rate_watchdog, safety
    from aphi_base import params

    for module in (params, nmpc_config, estimator, ft_filter, safety, rate_watchdog):
        for obj in vars(module).values():
            if isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__name__.endswith("Params") \
                    and obj.__module__ == module.__name__:
                for f in dataclasses.fields(obj):
                    if f.name != "source":
                        assert f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING, \
                            f"{obj.__name__}.{f.name}"


# --------------------------------------------------------------------------- the generated reference


def test_parameter_reference_is_up_to_date():
    from aphi.tools.params import node_classes, render

    text = render(node_classes(), markdown=True)
    doc = REPO / "docs" / "PARAMETERS.md"
    assert doc.is_file() and doc.read_text() == text, \
        "docs/PARAMETERS.md is out of date: aphi params --markdown > docs/PARAMETERS.md"


def test_params_command(capsys):
    from aphi.cli import main

    assert main(["params", "--node", "rotorcraft"]) == 0
    out = capsys.readouterr().out
    assert "rotorcraft.watchdog_timeout (double, live) = 0.5 [s]: finite, > 0" in out
    assert "nmpc.N" not in out
    assert main(["params", "--node", "nope"]) == 2
