"""Tune jobs: start `vgc tune` in the background, watch it, cancel it, take its gains."""

from __future__ import annotations

import asyncio

import orjson
from fastapi import APIRouter, Request
from fastapi.responses import Response, StreamingResponse

from .. import jobs
from ..errors import ErrorBody, Responses
from ..models import json_body
from ..tuning import TuneCreate
from .trials import _json

router = APIRouter(prefix="/api/tune", tags=["tune"])
_ERRORS: Responses = {
    401: {"model": ErrorBody, "description": "token missing or wrong"},
    404: {"model": ErrorBody, "description": "no such tune job"},
    409: {"model": ErrorBody, "description": "a trial, an experiment or a tune job is running"},
    422: {"model": ErrorBody, "description": "bad options"},
}
EVENT_POLL_S = 0.25
"""How often the event stream looks for a change (no thread waits per listener)."""


@router.post("", status_code=202, responses=_ERRORS, openapi_extra=json_body(TuneCreate))
async def start_tune(request: Request) -> Response:
    """Start tuning on the simulated model (never the robot): the gains with the lowest
    mean S for PID, VG or both, as `vgc tune` finds them. Refused while a trial or an
    experiment runs; a trial started meanwhile cancels it."""
    state = request.app.state
    create = await jobs.run_parse(state.work, jobs.parse_tune, await request.body())
    job = await asyncio.to_thread(state.tune.start, create)
    return _json(job.to_public(), 202)


@router.get("")
def list_tunes(request: Request) -> Response:
    """The recent tune jobs, oldest first."""
    return _json([j.to_public() for j in request.app.state.tune.list()])


@router.get("/{job_id}", responses=_ERRORS)
def get_tune(job_id: str, request: Request) -> Response:
    """The job now: status, progress per controller (trials used, best mean S so far),
    and, when done, per controller the gains found with their mean S and RMS error."""
    return _json(request.app.state.tune.get(job_id).to_public())


@router.post("/{job_id}/cancel", responses=_ERRORS)
def cancel_tune(job_id: str, request: Request) -> Response:
    """End the tune process at once."""
    return _json(request.app.state.tune.cancel(job_id).to_public())


@router.get("/{job_id}/events", responses={**_ERRORS, 200: {"content": {"text/event-stream": {}}}})
async def tune_events(job_id: str, request: Request) -> StreamingResponse:
    """The job as Server-Sent Events: one ``data:`` line (the job's JSON) per change,
    until it has ended."""
    tune = request.app.state.tune
    job = tune.get(job_id)

    async def events():
        seen = -1
        while True:
            if job.version != seen:
                seen = job.version
                yield b"data: " + orjson.dumps(job.to_public()) + b"\n\n"
                if job.status != "running":
                    return
            if await request.is_disconnected():
                return
            await asyncio.sleep(EVENT_POLL_S)

    return StreamingResponse(events(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-store"})  # fmt: skip
