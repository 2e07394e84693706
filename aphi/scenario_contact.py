"""Scenario overrides of the contact prediction (issue 13): ``scenario.overrides.contact_prediction``,
``.impact_model`` and ``.contact_model.{switch_width, switch_lead, stiffness, damping}``.

Each is checked against the schema entry of the ``nmpc`` parameter it replaces (config/schema/nmpc.yaml)
and held by the Scenario as (flat ``nmpc.*`` key, value) pairs."""
from __future__ import annotations

from aphi_base.schema import load_schema
from aphi_control.core.contact_prediction import FLAT_KEYS, contact_model_from_values, contact_model_to_flat

KEYS = {"contact_prediction", "impact_model", "contact_model"}
"""The ``scenario.overrides`` keys of this module."""
_MODEL_KEYS = ("switch_width", "switch_lead", "stiffness", "damping", "impact_force_allowed",
               "release_distance", "impact_weight")


def parse(o, source: str) -> tuple[tuple[str, object], ...]:
    """The (``nmpc.*`` key, value) pairs of the overrides Reader ``o`` (ConfigError on a bad value)."""
    schema = load_schema()
    out = []
    for key in ("contact_prediction", "impact_model"):
        if o.has(key):
            out.append((f"nmpc.{key}", schema.check_value(f"nmpc.{key}", o.raw(key), source, o.key(key))))
    if o.has("contact_model"):
        cm = o.section("contact_model")
        for k in cm.keys():
            if k not in _MODEL_KEYS:
                raise cm.error(k, cm.raw(k), f"one of {list(_MODEL_KEYS)}")
            out.append((f"nmpc.contact_model.{k}",
                        schema.check_value(f"nmpc.contact_model.{k}", cm.raw(k), source, cm.key(k))))
    return tuple(out)


def apply(nmpc, pairs, source: str) -> dict:
    """``{"contact_model": ContactModelParams}`` for NmpcParams.with_overrides (empty without pairs)."""
    if not pairs:
        return {}
    flat = contact_model_to_flat(nmpc.contact_model)
    flat.update(dict(pairs))
    return {"contact_model": contact_model_from_values(flat, nmpc.controller, source)}


def node_parameters(pairs) -> dict:
    """The pairs as nested ``nmpc`` node parameters (``contact_model.<k>`` nested)."""
    out: dict = {}
    for key, value in pairs:
        parts = key.split(".")[1:]
        d = out
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = value
    return out


assert set(FLAT_KEYS.values()) == {f"nmpc.{k}" for k in ("contact_prediction", "impact_model")} | {
    f"nmpc.contact_model.{k}" for k in _MODEL_KEYS}, "scenario_contact: the keys of contact_prediction.FLAT_KEYS"
