"""Scenario overrides of the issue-13 options (``scenario.overrides``), one module for all of them:

    overrides:
      contact_prediction: true             # nmpc.contact_prediction            (items 1-2)
      impact_model: spring_damper          # nmpc.impact_model
      contact_model:                       # nmpc.contact_model.<key>, each optional
        stiffness: 2000.0
      friction_prediction: true            # nmpc.friction_prediction           (item 3)
      friction_estimation: false           # nmpc.friction_estimation
      friction_direction: intent           # nmpc.friction_direction
      friction_attitude_reference: true    # nmpc.friction_attitude_reference
      interaction_constraints:             # nmpc.interaction_constraints.<key>, each optional (item 4)
        enabled: true
        normal_force_min: 6.0
        normal_force_max: 12.0

Each value is checked against the schema entry of the ``nmpc`` parameter it replaces when the file
is loaded (ConfigError naming ``scenario.overrides.<key>``) and held by the Scenario as
(flat ``nmpc.*`` key, value) pairs; the overridden parameters are validated again, cross-field rules
included, when the scenario applies them (:meth:`aphi.scenario.Scenario.apply_overrides`).
"""
from __future__ import annotations

from aphi_control.core import interaction_constraints as ic
from aphi_control.core.contact_prediction import FLAT_KEYS, contact_model_from_values, contact_model_to_flat

FLAGS = {"contact_prediction": None, "impact_model": None,  # parts of the contact model (field None)
         "friction_prediction": "friction_prediction", "friction_estimation": "friction_estimation",
         "friction_direction": "friction_direction", "friction_attitude_reference": "friction_attitude_reference"}
"""Top-level option keys -> the NmpcParams field they replace (None: a field of ``contact_model``)."""
CONTACT_BLOCK = "contact_model"
CONTACT_KEYS = ("switch_width", "switch_lead", "stiffness", "damping", "impact_force_allowed",
                "release_distance", "impact_weight", "held_force", "touch_push",
                "impact_onset_distance")
IC_BLOCK = "interaction_constraints"
BLOCKS = {CONTACT_BLOCK: CONTACT_KEYS, IC_BLOCK: ic.KEYS}
"""Nested blocks -> their keys (each ``nmpc.<block>.<key>``)."""
KEYS = tuple(FLAGS) + tuple(BLOCKS)
"""The ``scenario.overrides`` keys of this module."""
_CONTACT_FLAT = set(FLAT_KEYS.values())


def parse(o, schema, source: str) -> tuple[tuple[str, object], ...]:
    """((``nmpc.*`` key, value), ...) from the overrides Reader ``o`` (ConfigError on a bad value)."""
    out = []
    for key in FLAGS:
        if o.has(key):
            out.append((f"nmpc.{key}", schema.check_value(f"nmpc.{key}", o.raw(key), source, o.key(key))))
    for block, keys in BLOCKS.items():
        if not o.has(block):
            continue
        sec = o.section(block)
        for k in sec.keys():
            if k not in keys:
                raise sec.error(k, sec.raw(k), f"one of {list(keys)}")
            out.append((f"nmpc.{block}.{k}", schema.check_value(f"nmpc.{block}.{k}", sec.raw(k), source, sec.key(k))))
    return tuple(out)


def changes(nmpc, items: tuple, source: str) -> dict:
    """NmpcParams.with_overrides changes for ``items`` (of :func:`parse`): the flags' fields, and
    ``contact_model`` / ``interaction`` rebuilt from the flat values when any of their keys is set
    (ConfigError naming the ``nmpc.*`` key from their rules: an impact model without the prediction,
    a force floor not below the ceiling)."""
    if not items:
        return {}
    given = dict(items)
    out: dict = {}
    for key, field in FLAGS.items():
        if field is not None and f"nmpc.{key}" in given:
            out[field] = given[f"nmpc.{key}"]
    if _CONTACT_FLAT & set(given):
        flat = {**contact_model_to_flat(nmpc.contact_model), **{k: v for k, v in given.items() if k in _CONTACT_FLAT}}
        out["contact_model"] = contact_model_from_values(flat, nmpc.controller, source)
    if any(k.startswith(f"{ic.PREFIX}.") for k in given):
        flat = {**ic.params_to_flat(nmpc.interaction), **{k: v for k, v in given.items() if k.startswith(f"{ic.PREFIX}.")}}
        out["interaction"] = ic.params_from_values(flat, source)
    return out


def node_parameters(items: tuple) -> dict:
    """The ``nmpc`` node parameters of ``items``, nested as in config/controllers.yaml."""
    out: dict = {}
    for key, value in items:
        parts = key.split(".")[1:]
        d = out
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = value
    return out


assert _CONTACT_FLAT == {f"nmpc.{k}" for k in FLAGS if FLAGS[k] is None} | {
    f"nmpc.{CONTACT_BLOCK}.{k}" for k in CONTACT_KEYS}, "predictive_overrides: the keys of contact_prediction.FLAT_KEYS"
