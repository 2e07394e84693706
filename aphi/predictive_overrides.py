"""Scenario overrides of the issue-13 options of items 3-4 (``scenario.overrides``):

    overrides:
      friction_prediction: true            # nmpc.friction_prediction
      friction_estimation: false           # nmpc.friction_estimation
      interaction_constraints:             # nmpc.interaction_constraints.<key>, each optional
        enabled: true
        normal_force_min: 6.0
        normal_force_max: 12.0

Each value is checked against the schema entry of the ``nmpc`` parameter it replaces when the file
is loaded (ConfigError naming ``scenario.overrides.<key>``), and the overridden parameters are
validated again, cross-field rules included, when the scenario applies them.
"""
from __future__ import annotations

from aphi_control.core import interaction_constraints as ic

FLAGS = ("friction_prediction", "friction_estimation")
BLOCK = "interaction_constraints"
KEYS = FLAGS + (BLOCK,)
"""The ``scenario.overrides`` keys of this module."""
_FLAG_FIELDS = {"friction_prediction": "friction_prediction", "friction_estimation": "friction_estimation"}
_IC_FIELDS = {"enabled": "enabled", "normal_force_min": "normal_force_min_n", "normal_force_max": "normal_force_max_n",
              "tilt_max": "tilt_max_deg", "force_l1": "force_l1", "force_l2": "force_l2", "tilt_l1": "tilt_l1",
              "tilt_l2": "tilt_l2"}


def parse(o, schema, source: str) -> tuple:
    """((nmpc key without the ``nmpc.`` prefix, value), ...) from the overrides Reader ``o``."""
    out = []
    for key in FLAGS:
        if o.has(key):
            out.append((key, schema.check_value(f"nmpc.{key}", o.raw(key), source, o.key(key))))
    if o.has(BLOCK):
        sec = o.section(BLOCK)
        for k in sec.keys():
            if k not in ic.KEYS:
                raise sec.error(k, sec.raw(k), f"one of {list(ic.KEYS)}")
            out.append((f"{BLOCK}.{k}", schema.check_value(f"{ic.PREFIX}.{k}", sec.raw(k), source, sec.key(k))))
    return tuple(out)


def changes(nmpc, items: tuple) -> dict:
    """NmpcParams.with_overrides changes for ``items`` (of :func:`parse`)."""
    import dataclasses

    out: dict = {}
    block = {}
    for key, value in items:
        if key in _FLAG_FIELDS:
            out[_FLAG_FIELDS[key]] = value
        else:
            block[_IC_FIELDS[key.split(".", 1)[1]]] = value
    if block:
        out["interaction"] = dataclasses.replace(nmpc.interaction, **block)
    return out


def node_parameters(items: tuple) -> dict:
    """The ``nmpc`` node parameters of ``items``, nested as in config/controllers.yaml."""
    out: dict = {}
    for key, value in items:
        if key in _FLAG_FIELDS:
            out[key] = value
        else:
            out.setdefault(BLOCK, {})[key.split(".", 1)[1]] = value
    return out
