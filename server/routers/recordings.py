"""Recordings: list, summary and metadata, download, delete."""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Query, Request
from fastapi.responses import FileResponse

from vgc_core.recording import Recording, list_recordings, resolve_recording, trial_series

from ..errors import ErrorBody, TrialConflict
from ..models import RecordingPublic

router = APIRouter(prefix="/api/recordings", tags=["recordings"])
_404 = {404: {"model": ErrorBody, "description": "no such recording, or an unsafe name"}}


def _public(summary) -> dict[str, object]:
    d = summary.to_dict()
    d.pop("path", None)
    return d


@router.get("", response_model=list[RecordingPublic])
def recordings(request: Request) -> list[dict[str, object]]:
    """Every recording in the recordings folder with its summary, newest first."""
    return [_public(s) for s in list_recordings(request.app.state.settings.recordings)]


@router.get("/{name}", responses=_404)
def recording(name: str, request: Request) -> dict[str, object]:
    """One recording's summary, its `trial` metadata and its `trial_end` record."""
    path = resolve_recording(request.app.state.settings.recordings, name)
    with Recording.open(path) as rec:
        return {"summary": _public(rec.summary()), "metadata": rec.metadata, "end": rec.end}


def _decimated(values: np.ndarray, stride: int) -> list:
    out = values[::stride]
    return [None if isinstance(v, float) and math.isnan(v) else v for v in out.tolist()]


@router.get("/{name}/series", responses=_404)
def series(
    name: str, request: Request, points: Annotated[int, Query(ge=10, le=100_000)] = 2000
) -> dict[str, object]:
    """A recording's signals for plotting, at most ``points`` rows each: t, x_desired,
    x_actual, error_m, lambda_norm, kp, kd; and S(k) at its own times t_S (null where
    undefined). The numbers are those `vgc compare` uses."""
    path = resolve_recording(request.app.state.settings.recordings, name)
    with Recording.open(path) as rec:
        stats, ser = trial_series(rec)
    stride = max(1, math.ceil(len(ser["t"]) / points))
    s_stride = max(1, math.ceil(len(ser["t_S"]) / points))
    out: dict[str, object] = {"name": path.name, "stats": stats.to_dict()}
    for key in ("t", "x_desired", "x_actual", "lambda_norm", "kp", "kd"):
        out[key] = _decimated(ser[key], stride)
    out["error_m"] = _decimated(ser["error"], stride)
    out["t_S"] = _decimated(ser["t_S"], s_stride)
    out["S"] = _decimated(ser["S"], s_stride)
    return out


@router.get("/{name}/download", response_class=FileResponse, responses=_404)
def download(name: str, request: Request) -> FileResponse:
    """The MCAP file itself (opens in Foxglove)."""
    path = resolve_recording(request.app.state.settings.recordings, name)
    return FileResponse(path, media_type="application/octet-stream", filename=path.name)


_DELETE_ERRORS = {**_404, 409: {"model": ErrorBody}, 401: {"model": ErrorBody}}


@router.delete("/{name}", status_code=204, responses=_DELETE_ERRORS)
def delete(name: str, request: Request) -> None:
    """Delete a recording (not the one of the running trial)."""
    path = resolve_recording(request.app.state.settings.recordings, name)
    current = request.app.state.manager.current
    if current is not None and current.recording == path.name:
        raise TrialConflict(current.id)
    path.unlink()
