"""docs/foxglove/vgc-layout.json: every panel its mosaic places is configured, and every
topic and message path it names is one a recording has (a drift test: renaming a field
of /control/state without the layout fails here)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from vgc_core.recording import format as fmt
from vgc_core.recording.schemas import STATE_SCHEMA

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "vgc-layout.json"


def _leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) >= {"first", "second", "direction"}, node
    assert node["direction"] in ("row", "column")
    return _leaves(node["first"]) + _leaves(node["second"])


def test_the_layout_places_every_panel_it_configures_and_only_those():
    doc = json.loads(LAYOUT.read_text(encoding="utf-8"))
    placed = _leaves(doc["layout"])
    assert sorted(placed) == sorted(doc["configById"])
    kinds = {p.split("!")[0] for p in placed}
    assert kinds == {"3D", "Plot", "RosOut"}


def test_every_topic_and_field_it_names_is_in_the_recordings():
    doc = json.loads(LAYOUT.read_text(encoding="utf-8"))
    fields = STATE_SCHEMA["properties"]
    plotted = set()
    for pid, cfg in doc["configById"].items():
        if pid.startswith("Plot!"):
            for path in cfg["paths"]:
                m = re.fullmatch(r"(/[\w/]+)\.(\w+)(?:\[(\d+)\])?", path["value"])
                assert m, path["value"]
                topic, field, index = m.groups()
                assert topic == fmt.TOPIC_STATE and field in fields, path["value"]
                if index is not None:  # an element of a vector: within its length
                    assert int(index) < fields[field]["maxItems"], path["value"]
                plotted.add(field)
        elif pid.startswith("3D!"):
            assert set(cfg["topics"]) == {fmt.TOPIC_ARM, fmt.TOPIC_PATH}
        else:
            assert cfg["topicToRender"] == fmt.TOPIC_LOG
    # The list: error (as desired vs actual), S, |Lambda|, kp, kd.
    assert {"x_desired", "x_actual", "S", "lambda_norm", "kp", "kd"} <= plotted
