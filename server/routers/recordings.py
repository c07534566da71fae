"""Recordings: list, summary and metadata, download, delete.

The recordings folder is hostile input (``vgc_core.recording.names``): entries are
opened by name without following links, a file that is not a readable recording is
NotARecording (422) with a sentence naming it, one that is gone is UnknownRecording
(404). Downloads serve one consistent snapshot of the file (``server.snapshot``), and
never the recording the running trial is still writing (409).
"""

from __future__ import annotations

import asyncio
import os
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.responses import FileResponse, Response
from starlette.background import BackgroundTask

from vgc_core.errors import RecordingWriteError, UnknownRecording
from vgc_core.recording import Recording, resolve_recording
from vgc_core.recording.index import SORT_KEYS
from vgc_core.recording.index import Query as IndexQuery
from vgc_core.recording.names import open_recording_file

from .. import jobs
from ..errors import ErrorBody, Responses, TrialConflict
from ..models import RecordingPatch, RecordingPublic, json_body
from ..snapshot import Snapshot, snapshot_response
from .trials import _json

router = APIRouter(prefix="/api/recordings", tags=["recordings"])
_404: Responses = {
    404: {"model": ErrorBody, "description": "no such recording, or an unsafe name"},
    422: {"model": ErrorBody, "description": "not a readable recording"},
}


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
def recordings(
    request: Request,
    path: Annotated[str | None, Query(max_length=40, description="path kind")] = None,
    controller: Annotated[str | None, Query(max_length=10)] = None,
    status: Annotated[str | None, Query(max_length=20)] = None,
    tag: Annotated[str | None, Query(max_length=40)] = None,
    experiment: Annotated[str | None, Query(max_length=100)] = None,
    q: Annotated[str | None, Query(max_length=200, description="in name, notes, condition")] = None,
    sort: Annotated[str, Query(description="one of " + ", ".join(SORT_KEYS))] = "start_time",
    order: Annotated[Literal["asc", "desc"], Query()] = "desc",
    limit: Annotated[int | None, Query(ge=1, le=100_000)] = None,
    offset: Annotated[int, Query(ge=0)] = 0,
) -> Response:
    """Every entry of the recordings folder with its summary, notes and tags, newest
    first (or as sorted), through the recordings index; entries that cannot be read are
    listed as 'unreadable' with the problem. Filters combine (AND)."""
    query = IndexQuery(path_kind=path, controller=controller, status=status, tag=tag,
                       experiment=experiment, text=q, sort=sort, descending=order == "desc",
                       limit=limit, offset=offset)  # fmt: skip
    return Response(request.app.state.index.query_json(query), media_type="application/json")


@router.get("/tags")
def tags(request: Request) -> list[dict[str, object]]:
    """Every tag in use, with how many recordings carry it (most used first)."""
    return [{"tag": t, "count": n} for t, n in request.app.state.index.all_tags()]


@router.patch("/{name}", response_model=RecordingPublic, openapi_extra=json_body(RecordingPatch),
              responses={**_404, 401: {"model": ErrorBody}})  # fmt: skip
async def annotate(name: str, request: Request) -> Response:
    """Set a recording's ``notes`` and/or ``tags`` (one left out is kept). Kept in
    ``notes/<name>.json`` beside the recordings, so they survive a rebuilt index."""
    state = request.app.state
    patch = await jobs.run_parse(state.work, jobs.parse_recording_patch, await request.body())
    row = await asyncio.to_thread(state.index.annotate, name, patch.notes, patch.tags)
    return _json(row)


@router.get("/{name}", responses=_404)
def recording(name: str, request: Request) -> dict[str, object]:
    """One recording's summary, its `trial` metadata and its `trial_end` record."""
    with Recording.open_in(_folder(request), name, verify=True) as rec:
        return {"summary": _public(rec.summary()), "metadata": rec.metadata, "end": rec.end}


@router.get("/{name}/series", responses=_404)
async def series(
    name: str, request: Request, points: Annotated[int, Query(ge=10, le=100_000)] = 2000
) -> Response:
    """A recording's signals for plotting, at most ``points`` rows each: t, x_desired,
    x_actual, error_m, lambda_norm, kp, kd; and S(k) at its own times t_S (null where
    undefined). The numbers are those `vgc compare` uses. Read and encoded in a worker
    process (a 30-minute recording is 1.8 million steps)."""
    body = await request.app.state.work.run(jobs.series, _folder(request), name, points)
    return Response(body, media_type="application/json")


@router.get("/{name}/control-trial", responses=_404)
async def control_trial(name: str, request: Request) -> Response:
    """The body of the control trial for this recording, ready for POST /api/trials: a
    fixed-gain PID at its mean kp and kd (its ki) on the same path, duration and rate.
    Run it to see how much of a VG trial's advantage is stiffness rather than the
    variation of its gains."""
    body = await request.app.state.work.run(jobs.control_trial, _folder(request), name)
    return Response(body, media_type="application/json")


_SAMPLES: Responses = {
    **_404, 409: {"model": ErrorBody, "description": "the running trial is writing it"},
    200: {"content": {"text/csv": {}, "application/vnd.apache.parquet": {}}},
}  # fmt: skip
_SAMPLE_TYPES = {"csv": "text/csv", "parquet": "application/vnd.apache.parquet"}


@router.get("/{name}/samples.{fmt}", response_class=Response, responses=_SAMPLES)
async def samples(name: str, fmt: Literal["csv", "parquet"], request: Request) -> Response:
    """Every recorded sample at the control rate, one row per step, as CSV (a header
    row, SI units in the names: t_s, x_actual_x_m, ..., voltage_0_V, S_m2) or Parquet.
    Written by a worker process to a temporary file, sent, then deleted."""
    resolve_recording(_folder(request), name)
    _refuse_if_being_written(request, name)
    raw = await request.app.state.work.run(jobs.samples_file, _folder(request), name, fmt)
    path = os.fsdecode(raw)
    stem = name[:-5] if name.endswith(".mcap") else name
    return FileResponse(path, media_type=_SAMPLE_TYPES[fmt], filename=f"{stem}.{fmt}",
                        background=BackgroundTask(os.unlink, path))  # fmt: skip


def _refuse_if_being_written(request: Request, name: str) -> None:
    current = request.app.state.manager.current
    if current is not None and current.recording == name:
        raise RecordingInUse(current.id, name)


_DOWNLOAD: Responses = {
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


_DELETE_ERRORS: Responses = {**_404, 409: {"model": ErrorBody}, 401: {"model": ErrorBody}}


@router.delete("/{name}", status_code=204, responses=_DELETE_ERRORS)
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
    request.app.state.index.forget(path.name)
