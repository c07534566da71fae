"""JSON Schemas of every channel in a vgc-lab recording (format version 2).

All schemas are fully inlined (no ``$ref``), and every property has an explicit
``type`` with no nullable types: Foxglove and Lichtblick choose their panels by the
schema name and parse JSON messages against these. The ``foxglove.*`` schemas are
our own statement of the subset of Foxglove's well-known messages that we write;
the tests validate our messages against Foxglove's published schemas too.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "STATE_SCHEMA",
    "SCENE_UPDATE_SCHEMA",
    "LOG_SCHEMA",
    "STATE_SCHEMA_NAME",
    "SCENE_UPDATE_SCHEMA_NAME",
    "LOG_SCHEMA_NAME",
]

STATE_SCHEMA_NAME = "vgc.ControlState"
SCENE_UPDATE_SCHEMA_NAME = "foxglove.SceneUpdate"
LOG_SCHEMA_NAME = "foxglove.Log"


def _num(description: str) -> dict[str, Any]:
    return {"type": "number", "description": description}


def _vec(n: int, description: str) -> dict[str, Any]:
    return {
        "type": "array",
        "items": {"type": "number"},
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


STATE_SCHEMA: dict[str, Any] = {
    "title": STATE_SCHEMA_NAME,
    "description": (
        "One control step of a vgc-lab trial (SI units; format 2: the time is the log "
        "time, ki is the trial's, rods_desired and Lambda are the plan's: see "
        "docs/recording-format.md)."
    ),
    "type": "object",
    "properties": {
        "x_desired": _vec(3, "desired tip position, m (1e-8 m; exact at the S samples)"),
        "x_actual": _vec(3, "measured tip position, m (1e-8 m; exact at the S samples)"),
        "rods_actual": _vec(6, "measured rod lengths, m (1e-8 m)"),
        "voltage": _vec(6, "motor voltages sent, V (1e-5 V)"),
        "config": _vec(4, "configuration [alpha1, beta1, alpha2, beta2], rad (1e-6 rad)"),
        "lambda_norm": _num("|Lambda|, the velocity sensitivity (Eq. 8) (1e-5)"),
        "kp": _num("proportional gain used, V/m (1e-3 V/m; a PID's exact)"),
        "kd": _num("derivative gain used, V s/m (1e-6 V s/m; a PID's exact)"),
        "S": _num("fluctuation index at this step, m^2 (exact); absent until defined"),
        "S_osc": _num(
            "oscillation index at this step (S of the residuals after each window's "
            "least-squares line), m^2 (exact); absent until defined"
        ),
    },
    "required": [
        "x_desired",
        "x_actual",
        "rods_actual",
        "voltage",
        "config",
        "lambda_norm",
        "kp",
        "kd",
    ],  # fmt: skip
}

_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
    "required": ["sec", "nsec"],
}
_XYZ = {
    "type": "object",
    "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}},
    "required": ["x", "y", "z"],
}
_QUAT = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")},
    "required": ["x", "y", "z", "w"],
}
_POSE = {
    "type": "object",
    "properties": {"position": _XYZ, "orientation": _QUAT},
    "required": ["position", "orientation"],
}
_COLOR = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in ("r", "g", "b", "a")},
    "required": ["r", "g", "b", "a"],
}
_LINE = {
    "type": "object",
    "properties": {
        "type": {"type": "integer", "description": "0 strip, 1 loop, 2 list"},
        "pose": _POSE,
        "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": _XYZ},
        "color": _COLOR,
        "colors": {"type": "array", "items": _COLOR},
        "indices": {"type": "array", "items": {"type": "integer"}},
    },
    "required": [
        "type",
        "pose",
        "thickness",
        "scale_invariant",
        "points",
        "color",
        "colors",
        "indices",
    ],  # fmt: skip
}
_SPHERE = {
    "type": "object",
    "properties": {"pose": _POSE, "size": _XYZ, "color": _COLOR},
    "required": ["pose", "size", "color"],
}
_CYLINDER = {
    "type": "object",
    "properties": {
        "pose": _POSE,
        "size": _XYZ,
        "bottom_scale": {"type": "number"},
        "top_scale": {"type": "number"},
        "color": _COLOR,
    },
    "required": ["pose", "size", "bottom_scale", "top_scale", "color"],
}
_UNUSED = {"type": "array", "items": {"type": "object"}, "description": "not written (empty)"}
_ENTITY = {
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _TIME,
        "frame_locked": {"type": "boolean"},
        "metadata": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
                "required": ["key", "value"],
            },
        },
        "arrows": _UNUSED,
        "cubes": _UNUSED,
        "spheres": {"type": "array", "items": _SPHERE},
        "cylinders": {"type": "array", "items": _CYLINDER},
        "lines": {"type": "array", "items": _LINE},
        "triangles": _UNUSED,
        "texts": _UNUSED,
        "models": _UNUSED,
    },
    "required": [
        "timestamp",
        "frame_id",
        "id",
        "lifetime",
        "frame_locked",
        "metadata",
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ],  # fmt: skip
}
SCENE_UPDATE_SCHEMA: dict[str, Any] = {
    "title": SCENE_UPDATE_SCHEMA_NAME,
    "description": "Entities to add or replace in a 3-D scene (Foxglove well-known schema).",
    "type": "object",
    "properties": {
        "deletions": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "type": {"type": "integer"},
                    "id": {"type": "string"},
                },
                "required": ["timestamp", "type", "id"],
            },
        },
        "entities": {"type": "array", "items": _ENTITY},
    },
    "required": ["deletions", "entities"],
}
LOG_SCHEMA: dict[str, Any] = {
    "title": LOG_SCHEMA_NAME,
    "description": "A log message (Foxglove well-known schema).",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}
