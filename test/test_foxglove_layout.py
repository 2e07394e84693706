"""docs/foxglove/aphi_layout.json: a Foxglove layout (3D panel, force and thrust plots) whose
topics, message paths and frames are the contract's and the scene's."""
from __future__ import annotations

import json
import re

from conftest import REPO
from aphi.tools import scene
from aphi_msgs_doc.contract import CONTRACT, TOPICS

LAYOUT = REPO / "docs" / "foxglove" / "aphi_layout.json"


def _panels(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def test_layout_panels_exist_and_cover_3d_force_and_thrust():
    doc = json.loads(LAYOUT.read_text())
    panels = _panels(doc["layout"])
    assert sorted(panels) == sorted(doc["configById"])
    kinds = {p.split("!")[0] for p in panels}
    assert {"3D", "Plot"} <= kinds
    plotted = [path["value"] for p in panels if p.startswith("Plot")
               for path in doc["configById"][p]["paths"]]
    assert any(v.startswith(TOPICS.contact_wrench + ".wrench.force") for v in plotted)
    assert any(v.startswith(TOPICS.rotor_measured + ".velocity") for v in plotted)


def _field_exists(cls, fields: str) -> bool:
    """Walk a Foxglove message path (``wrench.force.y``, ``points[0].transforms[1]``) through the
    rosidl slot types of ``cls``."""
    import importlib

    parts = fields.split(".")
    for k, part in enumerate(parts):
        m = re.fullmatch(r"(\w+)(\[\d+\])?", part)
        names = list(cls.get_fields_and_field_types())
        if m is None or m[1] not in names:
            return False
        t = cls.SLOT_TYPES[names.index(m[1])]
        if m[2] is not None:
            if not hasattr(t, "value_type"):
                return False
            t = t.value_type
        if hasattr(t, "namespaces"):
            cls = getattr(importlib.import_module(".".join(t.namespaces)), t.name)
        elif k != len(parts) - 1:
            return False
    return True


def test_layout_names_only_contract_topics_fields_and_scene_frames():
    from aphi.tools.ros_env import import_message_type

    doc = json.loads(LAYOUT.read_text())
    known = set(CONTRACT.topic_names) | set(CONTRACT.visualization)
    types = {n: CONTRACT.expected()[n].type for n in CONTRACT.expected()}
    for cfg in doc["configById"].values():
        for topic in cfg.get("topics", {}):
            assert topic in known, topic
        for path in cfg.get("paths", []):
            topic, fields = path["value"].split(".", 1)
            assert topic in types, topic
            assert _field_exists(import_message_type(types[topic]), fields), path["value"]
    assert not _field_exists(import_message_type(types[TOPICS.contact_wrench]), "wrench.force.w")
    follow = doc["configById"]["3D!aphi"]["followTf"]
    assert follow in {scene.EE, scene.BODY, scene.WORLD}
