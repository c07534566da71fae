"""The recording format (version 2): topics, metadata keys and message builders.

docs/recording-format.md describes it for people; this module is its definition for
code. Messages are JSON (encoded with orjson, which writes NaN as null) with the
JSON schemas of ``schemas.py``. Every message's log_time equals its publish_time:
integer nanoseconds on one clock, the wall clock at the trial's start plus the
trial time ``t`` (so never 0, and files from different trials do not collide in
time). Readers align trials on ``t`` (log_time - start_time_ns), not on log_time.

Version 2 keeps every number at a fixed resolution in SI units (``STATE_DECIMALS``,
``VIEW_DECIMALS``; ``ticks``), and leaves out of /control/state what a reader
recomputes exactly: ``t`` (the log time), ``ki`` (the trial's gains), and the plan's
``rods_desired`` and ``lambda`` (= |Lambda| times the plan's moving direction), which
the ``plan.npz`` attachment holds from before the first step. Version 1 files are read
by ``legacy``.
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
from .ticks import quantized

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
    "STATE_DECIMALS",
    "VIEW_DECIMALS",
    "PLAN_ATTACHMENT",
    "SAMPLE_TIMES_ATTACHMENT",
    "PLAN_DECIMALS",
    "COLUMN_DECIMALS",
    "PATH_TOLERANCE_M",
    "drawn_path",
]

FORMAT_NAME = "vgc-lab-recording"
FORMAT_VERSION = 2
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
"""Attachment written at a clean end: the signals a comparison needs as columns, so
that comparing long trials does not decode millions of JSON messages. Readers fall
back to /control/state without it. Version 1: float64 arrays (uncompressed .npz);
version 2: the same numbers as the messages, as ticks (``ticks.encode_column``,
compressed .npz)."""
COLUMNS = {
    "t": "t", "x_desired": "x_desired", "x_actual": "x_actual",
    "lambda_norm": "lambda_norm", "kp": "kp", "kd": "kd",
}  # fmt: skip
SAMPLE_TIMES_ATTACHMENT = "sample_times.npz"
"""Attachment written at the end of a trial on a backend that timestamps its samples
(the serial robot): per control step, ``tip_time_s`` (host ``perf_counter`` seconds of
the tip sample the step used, from the board's or the host's tracker; NaN where none
was valid, and throughout with ``--tracker none``) and ``encoder_time_s`` (the board's
clock, ``board_time_us`` / 1e6, of the encoder sample). Two clocks: within each, the
differences tell how old a tip was against the rods and at what rate each source
sampled. float64, compressed .npz; readers that do not know it ignore it."""
PLAN_ATTACHMENT = "plan.npz"
"""Attachment written before the first step (format 2): the plan's rod lengths and
unit moving direction at every planned step, as ticks (``ticks.encode_column``). The
messages leave them out: rods_desired is the plan's, and the servo's Lambda is |Lambda|
times the plan's direction (``sensitivity._sensitivity`` writes exactly that)."""

STATE_DECIMALS: dict[str, int] = {
    "x_desired": 8, "x_actual": 8, "rods_actual": 8, "voltage": 5, "config": 6,
    "lambda_norm": 5, "kp": 3, "kd": 6,
}  # fmt: skip
"""Decimal places kept per /control/state field, in its SI unit (docs/recording-format.md
says why each). x_desired and x_actual are exact at the fluctuation index's sample steps,
a PID's kp and kd (its constant gains) always; S and S_osc are always exact."""
PLAN_DECIMALS: dict[str, int] = {"rods_desired": 8, "direction": 8}
"""Decimal places of the plan.npz columns (m; the direction is a unit vector)."""
PATH_TOLERANCE_M = 5e-5
"""/viz/path draws the fewest of the path's points (at most DRAWN_PATH_POINTS of them,
as before) whose line stays within this of every one: half the views' resolution, so
the line drawn is the one drawn before (the 80 mm circle: 2000 points become 129, and
its repeats 0.04 MB per minute instead of 0.2)."""
COLUMN_DECIMALS: dict[str, int] = {"t": 9, **{k: STATE_DECIMALS[k] for k in COLUMNS if k != "t"}}
"""Decimal places of the columns.npz columns: those of the messages (t: the log time's ns)."""
VIEW_DECIMALS = 4
"""Decimal places of every number of /viz/arm and /viz/path: 0.1 mm for positions and
sizes, 1e-4 for quaternion components and colours. A pixel of the Foxglove layout's
default view (1.6 m away, 45 degrees) is about 1.3 mm."""

LOG_INFO = 2
LOG_WARNING = 3
LOG_ERROR = 4

_STATE_FIELDS = ("x_desired", "x_actual", "rods_actual", "voltage", "config", "lambda_norm",
                 "kp", "kd")  # fmt: skip
"""The /control/state fields in message order (SampleBlock attributes of the same name)."""
_WIDTHS = {"x_desired": 3, "x_actual": 3, "rods_actual": 6, "voltage": 6, "config": 4,
           "lambda_norm": 1, "kp": 1, "kd": 1}  # fmt: skip
_EXACT_AT_SAMPLES = ("x_desired", "x_actual")
_GAINS = ("kp", "kd")
_TICK_LIMIT = 2.0**50
"""Values of this many ticks or more are written exactly (``ticks``)."""


def state_columns(block: SampleBlock, stride: int, exact_gains: bool) -> dict[str, np.ndarray]:
    """The numbers of ``block`` as /control/state carries them: each field rounded to
    its ``STATE_DECIMALS``, except x_desired and x_actual at the fluctuation index's
    sample steps (step % ``stride`` == 0), kept exact so that S and S_osc recomputed
    from a recording equal what the loop computed, and kp and kd when ``exact_gains``
    (a PID's: constants, which compress to nothing whatever their digits)."""
    steps = np.arange(block.first, block.first + len(block))
    sampled = steps % stride == 0
    out: dict[str, np.ndarray] = {}
    for name in _STATE_FIELDS:
        raw = getattr(block, name)
        decimals = None if exact_gains and name in _GAINS else STATE_DECIMALS[name]
        values = quantized(raw, decimals)
        if name in _EXACT_AT_SAMPLES:
            values[sampled] = raw[sampled]
        out[name] = values
    return out


def _state_template(exact_x: bool, exact_gains: bool) -> str:
    """A %-format for one /control/state message whose numbers are all finite: every
    rounded number with exactly its decimal places (fixed width: consecutive messages
    then differ only in a few digits at the same offsets, which zstd codes in far fewer
    bytes than shortest-form numbers: 0.37 MB per minute less, measured), exact ones in
    shortest round-trip form (repr); the last %s takes S and S_osc."""
    parts = []
    for name in _STATE_FIELDS:
        exact = (exact_x and name in _EXACT_AT_SAMPLES) or (exact_gains and name in _GAINS)
        spec = "%r" if exact else f"%.{STATE_DECIMALS[name]}f"
        width = _WIDTHS[name]
        parts.append(f'"{name}":' + (spec if width == 1 else "[" + ",".join([spec] * width) + "]"))
    return "{" + ",".join(parts) + "%s}"


def _indices(s: float, s_osc: float) -> str:
    """The S and S_osc members (exact; absent while NaN: Foxglove's parsers take no
    nullable types; an infinite value, which JSON cannot write, as null)."""
    out = ""
    for key, value in (("S", s), ("S_osc", s_osc)):
        if not math.isnan(value):
            out += f',"{key}":' + (repr(value) if math.isfinite(value) else "null")
    return out


def state_payloads(block: SampleBlock, stride: int = 10, exact_gains: bool = False) -> list[bytes]:
    """One encoded /control/state message per row of ``block``: the numbers of
    ``state_columns``, then S and S_osc. A row holding a number that is not finite or
    too large for its resolution is written by orjson instead (NaN as null, the large
    one exactly), as format 1 wrote every row."""
    cols = state_columns(block, stride, exact_gains)
    n = len(block)
    table = np.hstack([cols[name].reshape(n, -1) for name in _STATE_FIELDS])
    limit = np.concatenate([np.full(_WIDTHS[k], _TICK_LIMIT / 10.0 ** STATE_DECIMALS[k])
                            for k in _STATE_FIELDS])  # fmt: skip
    with np.errstate(invalid="ignore"):
        plain = (np.abs(table) < limit).all(axis=1).tolist()
    sampled = (np.arange(block.first, block.first + n) % stride == 0).tolist()
    templates = (_state_template(False, exact_gains), _state_template(True, exact_gains))
    s, s_osc = block.S.tolist(), block.S_osc.tolist()
    out = []
    for i, row in enumerate(table.tolist()):
        if plain[i]:
            out.append((templates[sampled[i]] % (*row, _indices(s[i], s_osc[i]))).encode())
            continue
        msg: dict[str, Any] = {name: cols[name][i].tolist() for name in _STATE_FIELDS}
        msg.update({k: v for k, v in (("S", s[i]), ("S_osc", s_osc[i])) if not math.isnan(v)})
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


_VIEW_FLOAT = f"%.{VIEW_DECIMALS}f"
_POINT = '{"x":%s,"y":%s,"z":%s}'.replace("%s", _VIEW_FLOAT)
_QUATERNION = '{"x":%s,"y":%s,"z":%s,"w":%s}'.replace("%s", _VIEW_FLOAT)


class _Json(str):
    """JSON text already written (``_view_json`` copies it as it is)."""


def _view_json(obj: object) -> str:
    """The JSON text of a view message, every float with exactly ``VIEW_DECIMALS``
    places (fixed width: 0.16 MB per minute less than shortest-form numbers, measured);
    NaN and infinities as null, as orjson writes them. Keys are plain names."""
    if isinstance(obj, _Json):
        return obj
    if isinstance(obj, float):
        return _VIEW_FLOAT % obj if math.isfinite(obj) else "null"
    if isinstance(obj, dict):
        return "{" + ",".join(f'"{k}":{_view_json(v)}' for k, v in obj.items()) + "}"
    if isinstance(obj, (list, tuple)):
        return "[" + ",".join(_view_json(v) for v in obj) + "]"
    return orjson.dumps(obj).decode()  # int, bool, str


def _fixed(template: str, keys: str, values: tuple[float, ...]) -> _Json:
    """``values`` through ``template`` (all finite), else as an object of ``keys``."""
    if all(math.isfinite(v) for v in values):
        return _Json(template % values)
    return _Json(_view_json(dict(zip(keys, values, strict=True))))


def _xyz(p) -> _Json:
    return _fixed(_POINT, "xyz", (float(p[0]), float(p[1]), float(p[2])))


def _color(r: float, g: float, b: float, a: float = 1.0) -> _Json:
    return _Json(_view_json({"r": r, "g": g, "b": b, "a": a}))


_IDENTITY_ORIENTATION = _fixed(_QUATERNION, "xyzw", (0.0, 0.0, 0.0, 1.0))
_IDENTITY_POSE = _Json(_view_json({"position": _xyz((0, 0, 0)),
                                   "orientation": _IDENTITY_ORIENTATION}))  # fmt: skip
_ORANGE, _BLUE = _color(0.95, 0.55, 0.1), _color(0.2, 0.6, 0.95)
_BACKBONE, _DISK, _TIP, _PATH = (_color(0.85, 0.85, 0.9), _color(0.6, 0.62, 0.68, 0.9),
                                 _color(0.9, 0.2, 0.25), _color(0.3, 0.85, 0.4))  # fmt: skip


def _points(points: np.ndarray) -> list[_Json]:
    """Points (N x 3, m) as Foxglove's Point3, at the views' resolution."""
    values = np.asarray(points, dtype=float)
    rows = values.tolist()
    if np.isfinite(values).all():
        return [_Json(_POINT % (x, y, z)) for x, y, z in rows]
    return [_fixed(_POINT, "xyz", (x, y, z)) for x, y, z in rows]


def _line(points: np.ndarray, color, thickness: float, kind: int = 0) -> dict[str, Any]:
    return {
        "type": kind,
        "pose": _IDENTITY_POSE,
        "thickness": thickness,
        "scale_invariant": False,
        "points": _points(points),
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
    """A /viz/arm SceneUpdate: backbone, disks, the six rods and the tip (numbers at
    ``VIEW_DECIMALS``: the view is recomputable from /control/state's config anyway)."""
    frames = arm_frames(geometry, config)
    rods = rod_polylines(geometry, config)
    joints = np.vstack([frames.positions, frames.tip])
    backbone = _line(joints, _BACKBONE, 0.006)
    rod_lines = [_line(rods[j], _ORANGE if j < 3 else _BLUE, 0.002) for j in range(rods.shape[0])]
    disk = 2.0 * (geometry.rod_radius_m + 0.004)
    size = _xyz((disk, disk, 0.004))
    disks = [
        {
            "pose": {"position": p, "orientation": _fixed(_QUATERNION, "xyzw", quaternion_xyzw(r))},
            "size": size,
            "bottom_scale": 1.0,
            "top_scale": 1.0,
            "color": _DISK,
        }
        for p, r in zip(_points(frames.positions), frames.rotations, strict=True)
    ]
    tip = {
        "pose": {"position": _points(joints[-1:])[0], "orientation": _IDENTITY_ORIENTATION},
        "size": _xyz((0.012, 0.012, 0.012)),
        "color": _TIP,
    }
    entity = _entity(ns, "arm", lines=[backbone, *rod_lines], cylinders=disks, spheres=[tip])
    return _view_json({"deletions": [], "entities": [entity]}).encode()


def _simplified(points: np.ndarray, tolerance: float) -> np.ndarray:
    """The fewest rows of the polyline ``points`` (N x 3) whose line passes within
    ``tolerance`` of every one (Ramer-Douglas-Peucker; ends kept; unchanged if any
    point is not finite)."""
    n = len(points)
    if n < 3 or not np.isfinite(points).all():
        return points
    keep = np.zeros(n, dtype=bool)
    keep[[0, -1]] = True
    spans = [(0, n - 1)]
    while spans:
        a, b = spans.pop()
        if b - a < 2:
            continue
        chord, rel = points[b] - points[a], points[a + 1 : b] - points[a]
        length2 = float(chord @ chord)
        along = np.clip(rel @ chord / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(rel))
        far = np.linalg.norm(rel - along[:, None] * chord, axis=1)
        i = int(np.argmax(far))
        if far[i] > tolerance:
            keep[a + 1 + i] = True
            spans += [(a, a + 1 + i), (a + 1 + i, b)]
    return points[keep]


def drawn_path(
    points: np.ndarray, max_points: int = DRAWN_PATH_POINTS, tolerance: float = PATH_TOLERANCE_M
) -> np.ndarray:
    """The points /viz/path draws of the desired path ``points``: at most ``max_points``
    evenly spaced, then only those the line needs within ``tolerance`` (milliseconds
    for a long path: a recorder computes them once)."""
    return _simplified(decimate_points(points, max_points), tolerance)


def path_scene(points: np.ndarray, ns: int, *, drawn: bool = False) -> bytes:
    """A /viz/path SceneUpdate: the desired tip path ``points`` as one line strip (of
    ``drawn_path(points)``, or of ``points`` themselves when they are that already; at
    ``VIEW_DECIMALS``)."""
    pts = points if drawn else drawn_path(points)
    entity = _entity(ns, "desired_path", lines=[_line(pts, _PATH, 0.003)])
    return _view_json({"deletions": [], "entities": [entity]}).encode()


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
