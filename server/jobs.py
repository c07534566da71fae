"""The CPU-heavy work behind some requests, as plain functions run in worker processes.

Each function takes picklable inputs and returns the response body as JSON bytes (or
raises a ``VgcError``, which pickles with its sentence), so the web process neither
computes nor serialises anything big: planning a 60 s trial, a workspace map of 200,000
configurations or a comparison of two 30-minute recordings can take a second of
compiled code that never releases the interpreter lock. Run here, in another process,
they cannot delay an emergency stop (``work.py`` runs them; docs/safety.md).
"""

from __future__ import annotations

import math

import numpy as np
import orjson

from vgc_core import plan_trial, velocity_sensitivity, workspace_map
from vgc_core.geometry import Geometry
from vgc_core.paths import parse_waypoints_csv
from vgc_core.spec import TrialSpec

__all__ = ["plan_preview", "parse_csv", "sensitivity", "workspace", "warm_up", "PREVIEW_POINTS"]

PREVIEW_POINTS = 1000
"""Desired-path points in a plan preview."""
_OPTIONS = orjson.OPT_SERIALIZE_NUMPY


def _json(value: object) -> bytes:
    return orjson.dumps(value, option=_OPTIONS)


def warm_up() -> bool:
    """Load the compiled kernels in a fresh worker (from the on-disk cache)."""
    geometry = Geometry()
    velocity_sensitivity(geometry, np.zeros(4), "x")
    plan_trial(geometry, TrialSpec(path="step", duration_s=0.02).build_path(), 1000.0, 0.02)
    return True


def plan_preview(geometry: Geometry, spec: TrialSpec) -> bytes:
    """The desired tip path (at most PREVIEW_POINTS points), its length and duration."""
    spec.build_controller()  # gains are checked too
    plan = plan_trial(geometry, spec.build_path(), spec.rate_hz, spec.duration)
    stride = max(1, int(math.ceil(plan.steps / PREVIEW_POINTS)))
    pts = np.vstack([plan.x_desired[::stride], plan.x_desired[-1:]])
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return _json({"x_desired": pts, "duration_s": plan.duration_s, "steps": plan.steps,
                  "length_m": length, "start_config": plan.start_config})  # fmt: skip


def parse_csv(data: bytes) -> bytes:
    """A waypoints CSV as points for a trial (line-numbered errors)."""
    path = parse_waypoints_csv(data.decode("utf-8", errors="replace"))
    return _json({"points_m": [list(p) for p in path.points_m],
                  "times_s": None if path.times_s is None else list(path.times_s),
                  "count": len(path.points_m)})  # fmt: skip


def sensitivity(geometry: Geometry, config: list[float], direction: str) -> bytes:
    s = velocity_sensitivity(geometry, config, direction)
    return _json({"config": config, "direction": s.direction, "lambda": s.vector,
                  "lambda_norm": s.norm})  # fmt: skip


def workspace(geometry: Geometry, direction: str, points: int, plane: str | None) -> bytes:
    m = workspace_map(geometry, direction, points, plane=plane)
    return _json({"direction": m.direction, "tips": m.tips, "lambda_norm": m.lambda_norm})
