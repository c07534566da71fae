"""Recordings: list, summary and metadata, download, delete.

The recordings folder is hostile input (``vgc_core.recording.names``): entries are
opened by name without following links, a file that is not a readable recording is
NotARecording (422) with a sentence naming it, one that is gone is UnknownRecording
(404). Downloads serve one consistent snapshot of the file (``server.snapshot``), and
never the recording the running trial is still writing (409).
"""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response

from vgc_core.errors import RecordingWriteError, UnknownRecording
from vgc_core.recording import Recording, list_recordings, resolve_recording, trial_series
from vgc_core.recording.names import open_recording_file

from ..errors import ErrorBody, TrialConflict
from ..models import RecordingPublic
from ..security import require_token
from ..snapshot import Snapshot, snapshot_response

router = APIRouter(prefix="/api/recordings", tags=["recordings"])
_404 = {404: {"model": ErrorBody, "description": "no such recording, or an unsafe name"},
        422: {"model": ErrorBody, "description": "not a readable recording"}}  # fmt: skip


class RecordingInUse(TrialConflict):
    """The running trial is still writing this recording (409, like any trial conflict)."""

    def __init__(self, trial_id: str, name: str) -> None:
        super().__init__(trial_id)
        self.args = (
            f"recording {name} is still being written by the running trial {trial_id}: "
            "download it when the trial has ended",
        )


def _public(summary) -> dict[str, object]:
    d = summary.to_dict()
    d.pop("path", None)
    return d


def _folder(request: Request):
    return request.app.state.settings.recordings


@router.get("", response_model=list[RecordingPublic])
def recordings(request: Request) -> list[dict[str, object]]:
    """Every entry of the recordings folder with its summary, newest first; entries
    that cannot be read are listed as 'unreadable' with the problem."""
    return [_public(s) for s in list_recordings(_folder(request))]


@router.get("/{name}", responses=_404)
def recording(name: str, request: Request) -> dict[str, object]:
    """One recording's summary, its `trial` metadata and its `trial_end` record."""
    with Recording.open_in(_folder(request), name, verify=True) as rec:
        return {"summary": _public(rec.summary()), "metadata": rec.metadata, "end": rec.end}


def _decimated(values: np.ndarray, stride: int) -> list:
    """Every stride-th value; None for NaN or infinity (JSON has neither)."""
    out = values[::stride]
    return [None if isinstance(v, float) and not math.isfinite(v) else v for v in out.tolist()]


def _nested(values: np.ndarray, stride: int) -> list:
    if values.ndim == 1:
        return _decimated(values, stride)
    rows = values[::stride].tolist()
    return [[None if not math.isfinite(v) else v for v in row] for row in rows]


@router.get("/{name}/series", responses=_404)
def series(
    name: str, request: Request, points: Annotated[int, Query(ge=10, le=100_000)] = 2000
) -> dict[str, object]:
    """A recording's signals for plotting, at most ``points`` rows each: t, x_desired,
    x_actual, error_m, lambda_norm, kp, kd; and S(k) at its own times t_S (null where
    undefined). The numbers are those `vgc compare` uses."""
    with Recording.open_in(_folder(request), name) as rec:
        stats, ser = trial_series(rec)
    stride = max(1, math.ceil(len(ser["t"]) / points))
    s_stride = max(1, math.ceil(len(ser["t_S"]) / points))
    out: dict[str, object] = {"name": name, "stats": stats.to_dict()}
    for key in ("t", "x_desired", "x_actual", "lambda_norm", "kp", "kd"):
        out[key] = _nested(ser[key], stride)
    out["error_m"] = _decimated(ser["error"], stride)
    out["t_S"] = _decimated(ser["t_S"], s_stride)
    out["S"] = _decimated(ser["S"], s_stride)
    return out


def _refuse_if_being_written(request: Request, name: str) -> None:
    current = request.app.state.manager.current
    if current is not None and current.recording == name:
        raise RecordingInUse(current.id, name)


_DOWNLOAD = {
    **_404, 409: {"model": ErrorBody, "description": "the running trial is writing it"},
    200: {"content": {"application/octet-stream": {}}, "description": "the MCAP file"},
    206: {"description": "one byte range of the file (Range: bytes=a-b)"},
}  # fmt: skip


@router.get("/{name}/download", response_class=Response, responses=_DOWNLOAD)
def download(name: str, request: Request) -> Response:
    """The MCAP file itself (opens in Foxglove), as it was when the request came: a
    file deleted or replaced meanwhile is still sent whole. Any regular file of the
    folder is served, damaged or not (`vgc recordings recover` can rescue it)."""
    path = resolve_recording(_folder(request), name)
    _refuse_if_being_written(request, name)
    file, st = open_recording_file(path, name)
    return snapshot_response(Snapshot(file, st.st_size), name, request.headers.get("range"))


_DELETE_ERRORS = {**_404, 409: {"model": ErrorBody}, 401: {"model": ErrorBody}}


@router.delete(
    "/{name}", status_code=204, dependencies=[Depends(require_token)], responses=_DELETE_ERRORS
)
def delete(name: str, request: Request) -> None:
    """Delete a recording (not the one of the running trial)."""
    path = resolve_recording(_folder(request), name)
    current = request.app.state.manager.current
    if current is not None and current.recording == path.name:
        raise TrialConflict(current.id)
    try:
        path.unlink()
    except FileNotFoundError:
        raise UnknownRecording(f"no recording named {name!r}") from None
    except OSError as err:
        raise RecordingWriteError(f"cannot delete {name}: {err.strerror}") from None
