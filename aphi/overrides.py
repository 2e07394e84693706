"""``-p NAME:=VALUE`` (repeatable) of ``aphi run``, ``campaign``, ``launch`` and ``faults``.

NAME is a dotted parameter name of config/ (``world.surfaces.high.friction``, ``nmpc.N``,
``robot.mass``: any entry of config/schema/, a named map's NAME included) or of the scenario
(``scenario.wall``, ``scenario.duration``: the keys of a scenario file under ``scenario``).  VALUE
is YAML (``0.5``, ``north``, ``[0, 1, 0]``, ``true``), as ``ros2 run ... -p`` takes it.

:func:`parse` checks each one like the files: a config name must be in the schema and its value
pass the entry (ConfigError naming ``-p NAME``); :func:`install` puts them in force in this process
(config: :func:`aphi_base.config_reader.set_overrides`, read by every packaged loader; scenario:
:func:`aphi.scenario.set_scenario_overrides`, read by ``load_scenario``); :func:`check_all` then
builds every parameter object and the scenario once, so a bad combination (a cross-field rule, a
``scenario.wall`` no surface has) is an error before any run starts.  The graph gets the config
part as ``-p`` of every node (:func:`node_parameters`), the scenario part through the launcher's
scenario parameters, so both run the same values; metrics.json lists them (``overrides``).

``world.wall`` is the scenario's (``scenario.wall``): ``-p world.wall`` is refused, naming the key
to use.
"""
from __future__ import annotations

from typing import Any, Iterable

from aphi_base.config_reader import flatten, set_overrides, unflatten
from aphi_base.errors import ConfigError

SOURCE = "-p"
SCENARIO_PREFIX = "scenario."

_ACTIVE: dict[str, Any] = {}
"""The overrides in force in this process (flat, in the order given)."""


def parse_one(text: str) -> tuple[str, Any]:
    """(NAME, VALUE) of ``NAME:=VALUE``; ConfigError on bad syntax (no ``:=``, empty name, bad YAML)."""
    import yaml

    from aphi_base.config_reader import safe_load

    if not isinstance(text, str) or ":=" not in text:
        raise ConfigError(SOURCE, str(text), text, "NAME:=VALUE (e.g. world.surfaces.high.friction:=0.5)")
    name, value = text.split(":=", 1)
    parts = name.split(".")
    if not name or any(not p or not p.replace("_", "").replace("-", "").isalnum() for p in parts):
        raise ConfigError(SOURCE, name, value, "a dotted parameter name (e.g. scenario.wall)")
    try:
        parsed = safe_load(value) if value.strip() else ""
    except yaml.YAMLError:
        raise ConfigError(SOURCE, name, value, "a YAML value (number, string, [list], true/false)") from None
    return name, parsed


def parse(texts: Iterable[str]) -> dict[str, Any]:
    """The flat overrides of ``texts``, each checked (:func:`check_name`); later ones win."""
    out: dict[str, Any] = {}
    for t in texts:
        name, value = parse_one(t)
        out[name] = check_name(name, value)
    return out


def check_name(name: str, value: Any) -> Any:
    """``value`` checked against the schema entry of the config parameter ``name`` (normalised);
    scenario names pass here (the scenario loader checks them, :func:`check_all`)."""
    from aphi_base.schema import load_schema

    if name.startswith(SCENARIO_PREFIX):
        if name == "scenario.name":
            raise ConfigError(SOURCE, name, value, "another scenario key (the name is the file's)")
        return value
    if name == "use_sim_time":  # the ROS parameter every node has (the nodes check it against the clock)
        if not isinstance(value, bool):
            raise ConfigError(SOURCE, name, value, "true or false")
        return value
    if name == "world.wall":
        raise ConfigError(SOURCE, name, value, "scenario.wall (the surface of a run is the scenario's)")
    schema = load_schema()
    entry = schema.entries.get(name) or schema.template_of(name)
    if entry is None:
        section = name.split(".")[0]
        what = "a section of config/ or scenario" if section not in schema.sections else f"a parameter of '{section}'"
        raise ConfigError(SOURCE, name, value, f"a known parameter name ({what}; see aphi params)")
    return entry.check(value, SOURCE, name)


def config_part(flat: dict) -> dict:
    return {k: v for k, v in flat.items() if not k.startswith(SCENARIO_PREFIX)}


def scenario_part(flat: dict) -> dict:
    return {k[len(SCENARIO_PREFIX):]: v for k, v in flat.items() if k.startswith(SCENARIO_PREFIX)}


def install(flat: dict) -> None:
    """Put ``flat`` in force in this process (replacing any earlier overrides)."""
    from aphi.scenario import set_scenario_overrides

    _ACTIVE.clear()
    _ACTIVE.update(flat)
    set_overrides(unflatten(config_part(flat)))
    set_scenario_overrides(unflatten(scenario_part(flat)))


def active() -> dict[str, Any]:
    """The overrides in force (flat; metrics.json's ``overrides``)."""
    return dict(_ACTIVE)


def node_parameters(flat: dict) -> dict[str, Any]:
    """The config part as ``-p`` parameters of every node (flat names)."""
    return flatten(unflatten(config_part(flat)))


def check_all(scenario_names: Iterable[str]) -> None:
    """Build every packaged parameter object and each scenario with its world under the installed
    overrides: a value that only a cross-field rule or the world rejects is a ConfigError now."""
    from aphi_base.params import load_robot, load_sensors, load_world
    from aphi_control.core.estimator import load_estimator_params
    from aphi_control.core.ft_filter import load_ft_filter_params
    from aphi_control.core.nmpc_config import load_admittance, load_nmpc
    from aphi_control.core.rotorcraft import load_rotorcraft_params
    from aphi_control.core.safety import load_safety_params
    from aphi.scenario import load_scenario, scenario_world

    load_robot(), load_sensors(), load_world(), load_admittance()
    load_estimator_params(), load_ft_filter_params(), load_safety_params(), load_rotorcraft_params()
    for name in scenario_names:
        sc = load_scenario(name)
        load_nmpc(controller=sc.controller)
        scenario_world(sc)


def add_argument(parser) -> None:
    """``-p NAME:=VALUE`` (repeatable) on an argparse parser (dest ``param``)."""
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                        help="override a parameter of config/ or of the scenario by its dotted name "
                             "(repeatable; e.g. -p world.surfaces.high.friction:=0.5 -p scenario.wall:=high)")


def from_args(texts: Iterable[str], scenario_names: Iterable[str]) -> dict[str, Any]:
    """Parse, install and check (:func:`check_all` on ``scenario_names``) the ``-p`` texts; the flat
    overrides.  ConfigError naming the key on any bad one (nothing stays installed then)."""
    flat = parse(texts)
    install(flat)
    try:
        check_all(scenario_names)
    except ConfigError:
        install({})
        raise
    return flat
