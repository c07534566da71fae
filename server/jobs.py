"""The CPU-heavy work behind some requests, as plain functions run in worker processes.

Each function takes picklable inputs and returns the response body as JSON bytes (or
raises a ``VgcError``, which pickles with its sentence), so the web process neither
computes nor serialises anything big: planning a 60 s trial, a workspace map of 200,000
configurations or a comparison of two 30-minute recordings can take a second of
compiled code that never releases the interpreter lock. Run here, in another process,
they cannot delay an emergency stop (``work.py`` runs them; docs/safety.md).
"""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import orjson
from pydantic import BaseModel, ValidationError

from vgc_core import plan_trial, velocity_sensitivity, workspace_map
from vgc_core.geometry import Geometry
from vgc_core.paths import decimate_points, parse_waypoints_csv
from vgc_core.recording import Recording, compare_recordings, comparison_figure, trial_series
from vgc_core.spec import TrialSpec

from .errors import InvalidRequest, validation_message
from .experiment_models import ExperimentCreate
from .models import RecordingPatch, TrialCreate

__all__ = [
    "plan_preview", "parse_trial", "parse_csv", "sensitivity", "workspace", "compare",
    "series", "control_trial", "warm_up", "PREVIEW_POINTS",
]  # fmt: skip

M = TypeVar("M", bound=BaseModel)
R = TypeVar("R")

INLINE_BODY_BYTES = 64_000
"""A body up to this size is parsed on the event loop (~1-3 ms here); a larger one in a
worker process (2 MB takes 60-150 ms, which an emergency stop would wait for)."""

PREVIEW_POINTS = 1000
"""Desired-path points in a plan preview."""
_OPTIONS = orjson.OPT_SERIALIZE_NUMPY


def _json(value: object) -> bytes:
    """Strict JSON: NaN and infinity (numbers or in arrays) are written as null."""
    return orjson.dumps(value, option=_OPTIONS)


def warm_up() -> bool:
    """Load the compiled kernels in a fresh worker (from the on-disk cache)."""
    geometry = Geometry()
    velocity_sensitivity(geometry, np.zeros(4), "x")
    plan_trial(geometry, TrialSpec(path="step", duration_s=0.02).build_path(), 1000.0, 0.02)
    return True


def parse_body(model: type[M], body: bytes) -> M:
    """A JSON request body as ``model``, or InvalidRequest with the same sentence the
    API gives for any bad body (bad JSON, wrong types, values out of range)."""
    try:
        return model.model_validate_json(body)
    except ValidationError as err:
        raise InvalidRequest(validation_message(err.errors(include_url=False))) from None
    except RecursionError:
        raise InvalidRequest("the request body nests too deeply") from None


async def run_parse(work: Any, parse: Callable[[bytes], R], body: bytes) -> R:
    """``parse(body)`` here when the body is small, else in the work pool: a first
    trial must not wait for worker processes to start just to read 200 bytes."""
    if len(body) <= INLINE_BODY_BYTES:
        return parse(body)
    return await work.run(parse, body)


def parse_trial(body: bytes) -> tuple[TrialSpec, bool]:
    """POST /api/trials's body as (the core's TrialSpec, whether to record it)."""
    create = parse_body(TrialCreate, body)
    return create.to_spec(), create.record


def parse_recording_patch(body: bytes) -> RecordingPatch:
    """PATCH /api/recordings/{name}'s body (notes and tags)."""
    return parse_body(RecordingPatch, body)


def parse_tune(body: bytes):
    """POST /api/tune's body (a TuneCreate)."""
    from .tuning import TuneCreate

    return parse_body(TuneCreate, body)


def parse_experiment(body: bytes) -> ExperimentCreate:
    """POST /api/experiments's body, checked against its schema."""
    return parse_body(ExperimentCreate, body)


def experiment_figure(name: str, summary: dict) -> bytes:
    """The condition means with their 95 % intervals (PNG), as `vgc experiment report
    --figure` draws them."""
    from vgc_core.experiment_report import report_figure_png

    return report_figure_png(name, summary)


def plan_preview(geometry: Geometry, body: bytes) -> bytes:
    """The desired tip path (at most PREVIEW_POINTS points), its length and duration,
    for POST /api/plan's body (a TrialCreate)."""
    spec = parse_body(TrialCreate, body).to_spec()
    plan = plan_trial(geometry, spec.build_path(), spec.rate_hz, spec.duration)
    controller = spec.build_controller(geometry, plan)  # checks the gains; matched on the plan
    pts = decimate_points(plan.x_desired, PREVIEW_POINTS)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return _json({"x_desired": pts, "duration_s": plan.duration_s, "steps": plan.steps,
                  "length_m": length, "start_config": plan.start_config,
                  "controller": controller.to_dict()})  # fmt: skip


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


# -- recordings -------------------------------------------------------------------------
def compare(folder: Path, a: str, b: str, kind: str) -> bytes:
    """B against A, as ``kind``: 'json' (what `vgc compare --json` prints), 'png' (the
    paper's figure layout) or 'csv' (one row per quantity)."""
    with ExitStack() as stack:
        rec_a = stack.enter_context(Recording.open_in(folder, a))
        rec_b = stack.enter_context(Recording.open_in(folder, b))
        comparison = compare_recordings(rec_a, rec_b)
    if kind == "png":
        with tempfile.TemporaryDirectory() as tmp:
            return comparison_figure(comparison, Path(tmp) / "compare.png").read_bytes()
    if kind == "csv":
        return _comparison_csv(comparison.to_dict()).encode()
    return _json(comparison.to_dict())


def _cell(value: object) -> str:
    """A CSV cell; text a spreadsheet would run as a formula is prefixed with '."""
    if value is None:
        return ""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return str(value)


def _comparison_csv(d: dict) -> str:
    rows = [("quantity", "A", "B")]
    for key in ("name", "controller", "path_kind", "status", "duration_s", "steps", "mean_S",
                "mean_S_osc", "rms_error_m", "max_error_m"):  # fmt: skip
        rows.append((key, d["a"][key], d["b"][key]))
    for key in ("lambda_norm", "kp", "kd"):
        for part in ("min", "max", "mean"):
            rows.append((f"{key}_{part}", d["a"][key].get(part), d["b"][key].get(part)))
    rows.append(("mean_S_reduction_percent", "", d["mean_S_reduction_percent"]))
    rows.append(("mean_S_osc_reduction_percent", "", d["mean_S_osc_reduction_percent"]))
    for key, ratio in d["gain_ratio"].items():
        rows.append((f"gain_ratio_{key}", "", ratio))
    rows.append(("aligned_on", d["aligned_on"], d["aligned_on"]))
    rows.extend(("warning", "", w) for w in d["warnings"])
    buf = io.StringIO()
    # Quoted as needed: controller and path names come from the files and may hold
    # commas, quotes or line breaks.
    csv.writer(buf, lineterminator="\n").writerows([_cell(v) for v in row] for row in rows)
    return buf.getvalue()


_PATH_FIELDS = ("kind", "start", "end", "radius_m", "displacement_m", "points_m", "times_s")
"""The recorded path's fields a trial body takes (the others keep their defaults)."""


def control_trial(folder: Path, name: str) -> bytes:
    """The body of the control trial for a recording (GET
    /api/recordings/{name}/control-trial): a fixed-gain PID at the recording's mean kp
    and kd, with its ki, on the same path, duration and rate. A VG trial that differs
    from it differs by the variation of its gains alone (issue 13)."""
    with Recording.open_in(folder, name) as rec:
        stats, _ = trial_series(rec)
        meta, rate_hz = rec.metadata, rec.rate_hz
    try:
        path = orjson.loads(meta.get("path", "{}"))
        ki = orjson.loads(meta.get("gains", "{}")).get("ki")
        body = {
            "path": {k: path[k] for k in _PATH_FIELDS if path.get(k) is not None},
            "controller": "pid",
            "gains": {"kp": stats.kp.mean, "ki": ki, "kd": stats.kd.mean},
            "duration_s": float(meta.get("duration_s") or stats.duration_s),
            "rate_hz": rate_hz, "record": True,
        }  # fmt: skip
        return _json(TrialCreate.model_validate(body).model_dump(exclude_none=True))
    except (orjson.JSONDecodeError, AttributeError, TypeError, ValueError) as err:
        raise InvalidRequest(
            f"{name} does not describe a trial that can be run again "
            f"({type(err).__name__}): its path or gains metadata is not as vgc-lab writes it"
        ) from None


def samples_file(folder: Path, name: str, fmt: str) -> bytes:
    """A recording's samples at full rate written to a temporary file (CSV or Parquet);
    returns its path (bytes). A 30-minute trial is 1.8 million rows: written to disk
    here, in the worker, and sent from there, never held whole in the web process."""
    from .export import recording_samples, write_table

    with Recording.open_in(folder, name) as rec:
        table = recording_samples(rec.state())
    fd, path = tempfile.mkstemp(prefix="vgc-samples-", suffix=f".{fmt}")
    os.close(fd)
    try:
        write_table(table, path, fmt)
    except BaseException:
        os.unlink(path)
        raise
    return os.fsencode(path)


def series(folder: Path, name: str, points: int) -> bytes:
    """A recording's signals for plotting, at most ``points`` rows each (GET
    /api/recordings/{name}/series)."""
    with Recording.open_in(folder, name) as rec:
        stats, ser = trial_series(rec)
    stride = max(1, math.ceil(len(ser["t"]) / points))
    s_stride = max(1, math.ceil(len(ser["t_S"]) / points))
    out: dict[str, object] = {"name": name, "stats": stats.to_dict()}
    for key in ("t", "x_desired", "x_actual", "lambda_norm", "kp", "kd"):
        out[key] = np.ascontiguousarray(ser[key][::stride], dtype=float)
    out["error_m"] = np.ascontiguousarray(ser["error"][::stride], dtype=float)
    out["t_S"] = np.ascontiguousarray(ser["t_S"][::s_stride], dtype=float)
    out["S"] = np.ascontiguousarray(ser["S"][::s_stride], dtype=float)
    out["S_osc"] = np.ascontiguousarray(ser["S_osc"][::s_stride], dtype=float)
    return _json(out)  # NaN and infinity become null
