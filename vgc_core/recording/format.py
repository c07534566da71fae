"""The recording format (version 1): topics, metadata keys and message builders.

docs/recording-format.md describes it for people; this module is its definition for
code. Messages are JSON (encoded with orjson, which writes NaN as null) with the
JSON schemas of ``schemas.py``. Every message's log_time equals its publish_time:
integer nanoseconds on one clock, the wall clock at the trial's start plus the
trial time ``t`` (so never 0, and files from different trials do not collide in
time). Readers align trials on ``t``, not on log_time.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import orjson

from ..backends.base import SampleBlock
from ..geometry import Geometry
from ..kinematics import arm_frames, rod_polylines
from ..paths import DRAWN_PATH_POINTS, decimate_points

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "TOPIC_STATE",
    "TOPIC_ARM",
    "TOPIC_PATH",
    "TOPIC_LOG",
    "ARM_RATE_HZ",
    "PATH_REPEAT_S",
    "state_payloads",
    "arm_scene",
    "path_scene",
    "log_message",
    "LOG_INFO",
    "LOG_WARNING",
    "LOG_ERROR",
    "quaternion_xyzw",
]

FORMAT_NAME = "vgc-lab-recording"
FORMAT_VERSION = 1
TOPIC_STATE = "/control/state"
TOPIC_ARM = "/viz/arm"
TOPIC_PATH = "/viz/path"
TOPIC_LOG = "/log"
ARM_RATE_HZ = 40.0
"""Rate of /viz/arm scene updates (the issue asks for 30-50 Hz)."""
PATH_REPEAT_S = 1.0
"""/viz/path is repeated this often so that it survives a seek in a viewer."""
FRAME_ID = "base"
COLUMNS_ATTACHMENT = "columns.npz"
"""Attachment written at a clean end: the signals a comparison needs as float64
columns (an uncompressed numpy .npz), so that comparing long trials does not decode
millions of JSON messages. Readers fall back to /control/state without it."""
COLUMNS = {
    "t": "t", "x_desired": "x_desired", "x_actual": "x_actual",
    "lambda_norm": "lambda_norm", "kp": "kp", "kd": "kd",
}  # fmt: skip

LOG_INFO = 2
LOG_WARNING = 3
LOG_ERROR = 4

_STATE_FIELDS = (
    ("x_desired", "x_desired"), ("x_actual", "x_actual"), ("rods_desired", "rods_desired"),
    ("rods_actual", "rods_actual"), ("voltage", "voltage"), ("config", "config"),
    ("lambda", "lambda_vec"),
)  # fmt: skip


def state_payloads(block: SampleBlock) -> list[bytes]:
    """One encoded /control/state message per row of ``block`` (S and S_osc omitted
    while NaN: Foxglove's parsers take no nullable types)."""
    cols = {name: getattr(block, attr).tolist() for name, attr in _STATE_FIELDS}
    t = block.t.tolist()
    lam = block.lambda_norm.tolist()
    kp, ki, kd, s = block.kp.tolist(), block.ki.tolist(), block.kd.tolist(), block.S.tolist()
    s_osc = block.S_osc.tolist()
    out = []
    for i in range(len(t)):
        msg: dict[str, Any] = {"t": t[i]}
        for name, _ in _STATE_FIELDS:
            msg[name] = cols[name][i]
        msg["lambda_norm"] = lam[i]
        msg["kp"] = kp[i]
        msg["ki"] = ki[i]
        msg["kd"] = kd[i]
        if not math.isnan(s[i]):
            msg["S"] = s[i]
        if not math.isnan(s_osc[i]):
            msg["S_osc"] = s_osc[i]
        out.append(orjson.dumps(msg))
    return out


def quaternion_xyzw(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    m = rotation
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x, y, z = (
            0.25 * s,
            (m[2, 1] - m[1, 2]) / s,
            (m[0, 2] - m[2, 0]) / s,
            (m[1, 0] - m[0, 1]) / s,
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w, x, y, z = (
            (m[2, 1] - m[1, 2]) / s,
            0.25 * s,
            (m[0, 1] + m[1, 0]) / s,
            (m[0, 2] + m[2, 0]) / s,
        )
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w, x, y, z = (
            (m[0, 2] - m[2, 0]) / s,
            (m[0, 1] + m[1, 0]) / s,
            0.25 * s,
            (m[1, 2] + m[2, 1]) / s,
        )
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w, x, y, z = (
            (m[1, 0] - m[0, 1]) / s,
            (m[0, 2] + m[2, 0]) / s,
            (m[1, 2] + m[2, 1]) / s,
            0.25 * s,
        )
    return float(x), float(y), float(z), float(w)


def _time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _xyz(p) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


_IDENTITY_POSE = {
    "position": _xyz((0, 0, 0)),
    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
}


def _line(points, color, thickness: float, kind: int = 0) -> dict[str, Any]:
    return {
        "type": kind,
        "pose": _IDENTITY_POSE,
        "thickness": thickness,
        "scale_invariant": False,
        "points": [_xyz(p) for p in points],
        "color": color,
        "colors": [],
        "indices": [],
    }


def _entity(ns: int, entity_id: str, **parts: list) -> dict[str, Any]:
    entity: dict[str, Any] = {
        "timestamp": _time(ns),
        "frame_id": FRAME_ID,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
    }
    for key in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        entity[key] = parts.get(key, [])
    return entity


def arm_scene(geometry: Geometry, config: np.ndarray, ns: int) -> bytes:
    """A /viz/arm SceneUpdate: backbone, disks, the six rods and the tip."""
    frames = arm_frames(geometry, config)
    rods = rod_polylines(geometry, config)
    backbone = _line(np.vstack([frames.positions, frames.tip]), _color(0.85, 0.85, 0.9), 0.006)
    rod_lines = [
        _line(rods[j], _color(0.95, 0.55, 0.1) if j < 3 else _color(0.2, 0.6, 0.95), 0.002)
        for j in range(rods.shape[0])
    ]
    disk = 2.0 * (geometry.rod_radius_m + 0.004)
    disks = [
        {
            "pose": {
                "position": _xyz(p),
                "orientation": dict(zip("xyzw", quaternion_xyzw(r), strict=True)),
            },
            "size": {"x": disk, "y": disk, "z": 0.004},
            "bottom_scale": 1.0,
            "top_scale": 1.0,
            "color": _color(0.6, 0.62, 0.68, 0.9),
        }
        for p, r in zip(frames.positions, frames.rotations, strict=True)
    ]
    tip = {
        "pose": {"position": _xyz(frames.tip), "orientation": _IDENTITY_POSE["orientation"]},
        "size": _xyz((0.012, 0.012, 0.012)),
        "color": _color(0.9, 0.2, 0.25),
    }
    entity = _entity(ns, "arm", lines=[backbone, *rod_lines], cylinders=disks, spheres=[tip])
    return orjson.dumps({"deletions": [], "entities": [entity]})


def path_scene(points: np.ndarray, ns: int, max_points: int = DRAWN_PATH_POINTS) -> bytes:
    """A /viz/path SceneUpdate: the desired tip path as one line strip."""
    pts = decimate_points(points, max_points)
    entity = _entity(ns, "desired_path", lines=[_line(pts, _color(0.3, 0.85, 0.4), 0.003)])
    return orjson.dumps({"deletions": [], "entities": [entity]})


def log_message(ns: int, level: int, text: str) -> bytes:
    """A /log message from vgc-lab."""
    return orjson.dumps(
        {
            "timestamp": _time(ns),
            "level": level,
            "message": text,
            "name": "vgc-lab",
            "file": "",
            "line": 0,
        }  # fmt: skip
    )
