"""Desired tip paths and their time parameterisation.

Each path is a frozen description that knows where it starts (a configuration the
arm is put in before the trial) and how to ``sample`` itself at given times into
desired positions, velocities and a unit moving direction. The direction is the
path's geometric tangent, so it stays defined where the path is at rest: before the
motion it is the first tangent, during holds and after the end the last one
(the VG controller needs it there; see docs/model.md).

Motion follows a minimum-jerk time law s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero
velocity and acceleration at both ends) over the path's motion time.

The paper's protocols (start configurations in rad, positions in m):

* ``StepPath``: Sec. 3.3.2/3.3.3, move 0.01 m in 0.1 s along X or Y, then hold.
* ``LinePath``: Sec. 4.2.1, the straight line between the tips of
  [0, -pi/24, 0, -pi/24] and [0, pi/24, 0, pi/24] (along X in the X-Z plane).
* ``CirclePath``: Sec. 4.2.2, an 80 mm circle in the X-Y plane through the tip of
  [-pi/24, 0, pi/8, 0], its centre towards the arm's axis.
* ``SpiralPath``: Sec. 5.2, a spiral over most of the workspace (the paper gives no
  dimensions; ours widens from 20 to 250 mm while descending, 3 turns).
* ``WaypointPath``: the user's points (list or CSV), stopping at each one.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Protocol

import numpy as np

from .errors import InvalidParameter

__all__ = [
    "decimate_points",
    "DRAWN_PATH_POINTS",
    "Path",
    "PathSamples",
    "StepPath",
    "LinePath",
    "CirclePath",
    "SpiralPath",
    "WaypointPath",
    "WAYPOINTS_MAX",
    "PATH_KINDS",
    "default_path",
    "min_jerk",
    "load_waypoints_csv",
    "parse_waypoints_csv",
]

_PI = math.pi


def min_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s and ds/dtau of the minimum-jerk law for tau in [0, 1] (clipped outside)."""
    t = np.clip(tau, 0.0, 1.0)
    s = t**3 * (10.0 - 15.0 * t + 6.0 * t * t)
    ds = 30.0 * t**2 * (1.0 - t) ** 2
    inside = (tau > 0.0) & (tau < 1.0)
    return s, np.where(inside, ds, 0.0)


@dataclass(frozen=True)
class PathSamples:
    """A path sampled at times ``t`` (s): positions and velocities of the tip."""

    t: np.ndarray
    position: np.ndarray
    """Desired tip position, m (N, 3)."""
    velocity: np.ndarray
    """Desired tip velocity, m/s (N, 3)."""
    direction: np.ndarray
    """Unit moving direction, defined everywhere (N, 3)."""


class Path(Protocol):
    """What every path offers to the planner."""

    @property
    def kind(self) -> str:
        """The path's kind ('step', 'line', ...): read-only on the frozen paths."""

    def start_config(self) -> np.ndarray | None:
        """The configuration to start from, or None to solve it from the first point."""

    def sample(self, t: np.ndarray, duration_s: float, tip_of) -> PathSamples:
        """Sample the path at times t for a trial of ``duration_s``.

        ``tip_of(psi)`` gives the tip position of a configuration (paths that are
        defined relative to their start configuration use it).
        """

    def to_dict(self) -> dict[str, object]:
        """JSON-ready description (for recordings and the API)."""


def _config4(name: str, value: object) -> tuple[float, float, float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise InvalidParameter(name, value, "four finite angles [alpha1, beta1, alpha2, beta2] rad")
    return tuple(float(v) for v in arr)  # type: ignore[return-value]


def _vec3(name: str, value: object) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidParameter(name, value, "three finite numbers [x, y, z] m")
    return tuple(float(v) for v in arr)  # type: ignore[return-value]


def _positive(name: str, value: float, high: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidParameter(name, value, f"a number in (0, {high}]")
    if not math.isfinite(value) or not 0 < value <= high:
        raise InvalidParameter(name, value, f"a number in (0, {high}]")


def _unit_rows(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    out = np.where(norm > 1e-12, v / np.maximum(norm, 1e-300), fallback)
    return out


@dataclass(frozen=True)
class StepPath:
    """A small move: ``displacement_m`` in ``move_time_s`` from the start, then hold."""

    start: tuple[float, float, float, float] = (0.0, -_PI / 64, 0.0, _PI / 60)
    displacement_m: tuple[float, float, float] = (0.01, 0.0, 0.0)
    move_time_s: float = 0.1
    kind: str = field(default="step", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _config4("start", self.start))
        object.__setattr__(self, "displacement_m", _vec3("displacement_m", self.displacement_m))
        _positive("move_time_s", self.move_time_s, 3600.0)
        if np.linalg.norm(self.displacement_m) < 1e-9:
            raise InvalidParameter("displacement_m", self.displacement_m, "a non-zero move")

    def start_config(self) -> np.ndarray:
        return np.array(self.start)

    def sample(self, t: np.ndarray, duration_s: float, tip_of) -> PathSamples:
        x0 = tip_of(np.array(self.start))
        d = np.array(self.displacement_m)
        s, ds = min_jerk(t / self.move_time_s)
        pos = x0 + s[:, None] * d
        vel = (ds / self.move_time_s)[:, None] * d
        direction = np.tile(d / np.linalg.norm(d), (t.size, 1))
        return PathSamples(t, pos, vel, direction)

    def to_dict(self) -> dict[str, object]:
        return {
            "kind": self.kind,
            "start": list(self.start),
            "displacement_m": list(self.displacement_m),
            "move_time_s": self.move_time_s,
        }


@dataclass(frozen=True)
class LinePath:
    """The straight line from the tip of ``start`` to the tip of ``end``."""

    start: tuple[float, float, float, float] = (0.0, -_PI / 24, 0.0, -_PI / 24)
    end: tuple[float, float, float, float] = (0.0, _PI / 24, 0.0, _PI / 24)
    kind: str = field(default="line", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _config4("start", self.start))
        object.__setattr__(self, "end", _config4("end", self.end))

    def start_config(self) -> np.ndarray:
        return np.array(self.start)

    def sample(self, t: np.ndarray, duration_s: float, tip_of) -> PathSamples:
        a = tip_of(np.array(self.start))
        b = tip_of(np.array(self.end))
        if np.linalg.norm(b - a) < 1e-6:
            raise InvalidParameter(
                "end", self.end, "a configuration whose tip differs from start's"
            )
        s, ds = min_jerk(t / duration_s)
        pos = a + s[:, None] * (b - a)
        vel = (ds / duration_s)[:, None] * (b - a)
        direction = np.tile((b - a) / np.linalg.norm(b - a), (t.size, 1))
        return PathSamples(t, pos, vel, direction)

    def to_dict(self) -> dict[str, object]:
        return {"kind": self.kind, "start": list(self.start), "end": list(self.end)}


@dataclass(frozen=True)
class CirclePath:
    """A circle of ``radius_m`` in the horizontal plane through the start tip.

    The centre lies from the start tip towards the arm's axis (or along -X when the
    start tip is on the axis); the tip goes ``turns`` times round, counter-clockwise
    seen from above.
    """

    start: tuple[float, float, float, float] = (-_PI / 24, 0.0, _PI / 8, 0.0)
    radius_m: float = 0.08
    turns: float = 1.0
    kind: str = field(default="circle", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _config4("start", self.start))
        _positive("radius_m", self.radius_m, 1.0)
        _positive("turns", self.turns, 100.0)

    def start_config(self) -> np.ndarray:
        return np.array(self.start)

    def centre(self, tip_of) -> np.ndarray:
        x0 = tip_of(np.array(self.start))
        radial = np.array([x0[0], x0[1], 0.0])
        norm = np.linalg.norm(radial)
        inward = -radial / norm if norm > 1e-9 else np.array([-1.0, 0.0, 0.0])
        return x0 + self.radius_m * inward

    def sample(self, t: np.ndarray, duration_s: float, tip_of) -> PathSamples:
        x0 = tip_of(np.array(self.start))
        c = self.centre(tip_of)
        theta0 = math.atan2(x0[1] - c[1], x0[0] - c[0])
        s, ds = min_jerk(t / duration_s)
        sweep = 2.0 * _PI * self.turns
        th = theta0 + sweep * s
        r = self.radius_m
        pos = np.stack([c[0] + r * np.cos(th), c[1] + r * np.sin(th), np.full(t.size, c[2])], 1)
        tangent = np.stack([-np.sin(th), np.cos(th), np.zeros(t.size)], 1)
        vel = (r * sweep * ds / duration_s)[:, None] * tangent
        return PathSamples(t, pos, vel, tangent)

    def to_dict(self) -> dict[str, object]:
        return {
            "kind": self.kind,
            "start": list(self.start),
            "radius_m": self.radius_m,
            "turns": self.turns,
        }


@dataclass(frozen=True)
class SpiralPath:
    """A conical spiral about the arm's axis, widening while it descends.

    Radius grows linearly from ``radius_start_m`` to ``radius_end_m`` and height
    falls linearly from ``z_start_m`` to ``z_end_m`` over ``turns`` turns.
    """

    radius_start_m: float = 0.02
    radius_end_m: float = 0.25
    z_start_m: float = 0.855
    z_end_m: float = 0.79
    turns: float = 3.0
    kind: str = field(default="spiral", init=False)

    def __post_init__(self) -> None:
        _positive("radius_start_m", self.radius_start_m, 1.0)
        _positive("radius_end_m", self.radius_end_m, 1.0)
        _positive("z_start_m", self.z_start_m, 5.0)
        _positive("z_end_m", self.z_end_m, 5.0)
        _positive("turns", self.turns, 100.0)

    def start_config(self) -> None:
        return None

    def sample(self, t: np.ndarray, duration_s: float, tip_of) -> PathSamples:
        s, ds = min_jerk(t / duration_s)
        sweep = 2.0 * _PI * self.turns
        th = sweep * s
        dr = self.radius_end_m - self.radius_start_m
        dz = self.z_end_m - self.z_start_m
        r = self.radius_start_m + dr * s
        pos = np.stack([r * np.cos(th), r * np.sin(th), self.z_start_m + dz * s], 1)
        # d(pos)/ds
        tangent = np.stack(
            [dr * np.cos(th) - r * sweep * np.sin(th), dr * np.sin(th) + r * sweep * np.cos(th),
             np.full(t.size, dz)], 1,
        )  # fmt: skip
        vel = (ds / duration_s)[:, None] * tangent
        return PathSamples(t, pos, vel, _unit_rows(tangent, np.array([0.0, 1.0, 0.0])))

    def to_dict(self) -> dict[str, object]:
        return {
            "kind": self.kind,
            "radius_start_m": self.radius_start_m,
            "radius_end_m": self.radius_end_m,
            "z_start_m": self.z_start_m,
            "z_end_m": self.z_end_m,
            "turns": self.turns,
        }


WAYPOINTS_MAX = 20_000
"""Most points a waypoint path may have (a CSV of them is about 0.6 MB; the server's
request bodies are capped at 2 MB). Points are interpolated at the control rate, so a
path needs far fewer points than steps."""


@dataclass(frozen=True)
class WaypointPath:
    """The user's points, visited in order with a stop at each one.

    Without ``times_s`` each segment gets a share of the trial proportional to its
    length; with ``times_s`` (one per point, increasing, the first 0) the arm is at
    point i at times_s[i] and holds the last point after it.
    """

    points_m: tuple[tuple[float, float, float], ...]
    times_s: tuple[float, ...] | None = None
    kind: str = field(default="waypoints", init=False)

    def __post_init__(self) -> None:
        pts = np.asarray(self.points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise InvalidParameter(
                "points_m", f"shape {pts.shape}", "at least 2 points [x, y, z] m"
            )
        if pts.shape[0] > WAYPOINTS_MAX:
            raise InvalidParameter(
                "points_m", f"{pts.shape[0]:,} points", f"at most {WAYPOINTS_MAX:,} points"
            )
        if not np.all(np.isfinite(pts)):
            bad = int(np.nonzero(~np.all(np.isfinite(pts), axis=1))[0][0])
            raise InvalidParameter(f"points_m[{bad}]", pts[bad].tolist(), "finite numbers in m")
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(seg < 1e-6):
            bad = int(np.nonzero(seg < 1e-6)[0][0])
            raise InvalidParameter(
                f"points_m[{bad + 1}]",
                pts[bad + 1].tolist(),
                "a point different from the one before",
            )
        object.__setattr__(self, "points_m", tuple(tuple(float(v) for v in p) for p in pts))
        if self.times_s is not None:
            ts = np.asarray(self.times_s, dtype=float)
            if ts.shape != (pts.shape[0],) or not np.all(np.isfinite(ts)):
                raise InvalidParameter("times_s", self.times_s, "one finite time per point")
            if ts[0] != 0.0 or np.any(np.diff(ts) <= 0):
                raise InvalidParameter("times_s", self.times_s, "increasing times starting at 0 s")
            object.__setattr__(self, "times_s", tuple(float(v) for v in ts))

    def start_config(self) -> None:
        return None

    def knot_times(self, duration_s: float) -> np.ndarray:
        if self.times_s is not None:
            return np.array(self.times_s)
        pts = np.array(self.points_m)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(seg) / seg.sum() * duration_s])

    def sample(self, t: np.ndarray, duration_s: float, tip_of) -> PathSamples:
        pts = np.array(self.points_m)
        knots = self.knot_times(duration_s)
        seg_index = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(pts) - 2)
        t0 = knots[seg_index]
        t1 = knots[seg_index + 1]
        s, ds = min_jerk((t - t0) / (t1 - t0))
        a = pts[seg_index]
        b = pts[seg_index + 1]
        pos = a + s[:, None] * (b - a)
        vel = (ds / (t1 - t0))[:, None] * (b - a)
        direction = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
        return PathSamples(t, pos, vel, direction)

    def to_dict(self) -> dict[str, object]:
        return {
            "kind": self.kind,
            "points_m": [list(p) for p in self.points_m],
            "times_s": None if self.times_s is None else list(self.times_s),
        }


def load_waypoints_csv(path: str | FsPath) -> WaypointPath:
    """Waypoints from a CSV file (see ``parse_waypoints_csv`` for the format)."""
    file = FsPath(path)
    if not file.is_file():
        raise InvalidParameter("waypoints", str(path), "a CSV file that exists")
    return parse_waypoints_csv(file.read_text(encoding="utf-8", errors="replace"))


def parse_waypoints_csv(text: str) -> WaypointPath:
    """Waypoints from CSV text: columns ``x,y,z`` (m) or ``t,x,y,z`` (s, m).

    A header row naming the columns is required; blank lines and lines starting with
    ``#`` are ignored. Errors name the line and what was wrong.
    """
    text = text.removeprefix("\ufeff")  # spreadsheets' "CSV UTF-8" starts with a BOM
    rows = [
        (n, line)
        for n, line in enumerate(text.splitlines(), 1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not rows:
        raise InvalidParameter("waypoints", "empty file", "a header x,y,z or t,x,y,z and 2+ rows")
    header_line, header = rows[0]
    cols = [c.strip().lower() for c in next(csv.reader([header]))]
    if cols not in (["x", "y", "z"], ["t", "x", "y", "z"]):
        raise InvalidParameter(
            f"waypoints line {header_line}", header, "the header x,y,z or t,x,y,z"
        )
    values: list[list[float]] = []
    for n, line in rows[1:]:
        cells = next(csv.reader([line]))
        if len(cells) != len(cols):
            raise InvalidParameter(
                f"waypoints line {n}", line, f"{len(cols)} numbers ({','.join(cols)})"
            )
        try:
            nums = [float(c) for c in cells]
        except ValueError:
            raise InvalidParameter(f"waypoints line {n}", line, "numbers only") from None
        if not all(math.isfinite(v) for v in nums):
            raise InvalidParameter(f"waypoints line {n}", line, "finite numbers")
        if values and np.linalg.norm(np.subtract(nums[-3:], values[-1][-3:])) < 1e-6:
            raise InvalidParameter(
                f"waypoints line {n}", line, "a point different from the one before (by >= 1 um)"
            )
        if cols[0] == "t" and (nums[0] < 0 if not values else nums[0] <= values[-1][0]):
            raise InvalidParameter(
                f"waypoints line {n}", line, "times that increase from row to row, from t = 0 s"
            )
        values.append(nums)
    if len(values) < 2:
        raise InvalidParameter("waypoints", f"{len(values)} point(s)", "at least 2 points")
    arr = np.array(values)
    if cols[0] == "t":
        return WaypointPath(points_m=tuple(map(tuple, arr[:, 1:])), times_s=tuple(arr[:, 0]))
    return WaypointPath(points_m=tuple(map(tuple, arr)))


PATH_KINDS = ("step", "line", "circle", "spiral", "waypoints")

_DEFAULTS = {"step": StepPath, "line": LinePath, "circle": CirclePath, "spiral": SpiralPath}


def default_path(kind: str) -> Path:
    """The paper's version of a path kind (``waypoints`` has no default)."""
    if kind not in _DEFAULTS:
        raise InvalidParameter("path", kind, "one of " + ", ".join(_DEFAULTS))
    return _DEFAULTS[kind]()


DRAWN_PATH_POINTS = 2000
"""Most points of a desired path as drawn: the recording's /viz/path and the live
3-D scene (a 10 s trial at 1 kHz has 10,000 steps; a line strip of 2,000 is smooth)."""


def decimate_points(points: np.ndarray, limit: int) -> np.ndarray:
    """At most ``limit`` + 1 rows of ``points``, evenly strided, the last row always
    kept (and never twice), as a contiguous copy: what every drawing and preview of a
    path sends."""
    stride = max(1, int(math.ceil(len(points) / limit)))
    kept = points[::stride]
    if len(points) and (len(points) - 1) % stride:
        kept = np.vstack([kept, points[-1:]])
    return np.ascontiguousarray(kept)  # a strided view would not encode (orjson)
