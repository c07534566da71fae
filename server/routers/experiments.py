"""Experiments: queue, list, look, pause, resume, cancel, and their results as tables.

The queue (``server.experiments``) decides; these handlers parse, translate and encode.
A body is parsed like a trial's (in a worker process when large), so a big experiment
never holds up the event loop and the emergency stop.
"""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, Request
from fastapi.responses import Response

from vgc_core.experiment import summarize

from .. import jobs
from ..errors import ErrorBody, Responses
from ..experiment_models import ExperimentCreate
from ..export import experiment_results, to_csv, to_parquet
from ..models import json_body
from .trials import _json

router = APIRouter(prefix="/api/experiments", tags=["experiments"])
_ERRORS: Responses = {
    401: {"model": ErrorBody, "description": "token missing or wrong"},
    404: {"model": ErrorBody, "description": "no such experiment"},
    409: {"model": ErrorBody, "description": "not allowed in the experiment's state"},
    422: {"model": ErrorBody, "description": "bad definition"},
}


def _queue(request: Request):
    return request.app.state.experiments


@router.post("", status_code=201, responses=_ERRORS, openapi_extra=json_body(ExperimentCreate))
async def create_experiment(request: Request) -> Response:
    """Queue an experiment (an ``ExperimentCreate``: conditions or a grid, repeats,
    order, seed, noise). It runs when the robot is free, one trial after another."""
    create = await jobs.run_parse(request.app.state.work, jobs.parse_experiment,
                                  await request.body())  # fmt: skip
    state = await asyncio.to_thread(_queue(request).submit, create)
    return _json(state.to_public(), 201)


@router.post("/preview", responses=_ERRORS, openapi_extra=json_body(ExperimentCreate))
async def preview_experiment(request: Request) -> Response:
    """What an experiment would run, without queuing it: its conditions, the number of
    trials, their total time (s) and the order."""
    create = await jobs.run_parse(request.app.state.work, jobs.parse_experiment,
                                  await request.body())  # fmt: skip
    exp = create.to_experiment(_queue(request).simulated)
    order = [exp.conditions[r.condition].label for r in exp.schedule()]
    return _json({
        "name": exp.name, "runs": exp.runs, "duration_s": exp.duration_s,
        "conditions": [c.label for c in exp.conditions],
        "comparisons": [[exp.conditions[a].label, exp.conditions[b].label]
                        for a, b in exp.pairs()],
        "order": order, "noise": None if exp.noise is None else exp.noise.to_dict(),
    })  # fmt: skip


@router.get("")
def list_experiments(request: Request) -> Response:
    """Every experiment this server knows (also from before a restart), oldest first,
    without their trials and summaries."""
    return _json([e.to_public(summary=False) for e in _queue(request).list()])


@router.get("/{experiment_id}", responses=_ERRORS)
def get_experiment(experiment_id: str, request: Request) -> Response:
    """One experiment: status, progress, its trials in the order they run, and the
    ``summary`` (per condition mean and 95 % interval; per PID/VG pair the reduction
    with a bootstrap interval and a verdict)."""
    return _json(_queue(request).get(experiment_id).to_public())


@router.post("/{experiment_id}/pause", responses=_ERRORS)
def pause(experiment_id: str, request: Request) -> Response:
    """Hold the experiment after its current trial (which finishes)."""
    return _json(_queue(request).pause(experiment_id).to_public())


@router.post("/{experiment_id}/resume", responses=_ERRORS)
def resume(experiment_id: str, request: Request) -> Response:
    """Queue a paused or interrupted experiment again: runs cut short (emergency stop,
    restart) are run again first, then the rest."""
    return _json(_queue(request).resume(experiment_id).to_public())


@router.post("/{experiment_id}/cancel", responses=_ERRORS)
def cancel(experiment_id: str, request: Request) -> Response:
    """Stop the current trial (its recording is kept) and skip the rest."""
    return _json(_queue(request).cancel(experiment_id).to_public())


@router.get("/{experiment_id}/figure.png", response_class=Response,
            responses={**_ERRORS, 200: {"content": {"image/png": {}}}})  # fmt: skip
async def figure(experiment_id: str, request: Request) -> Response:
    """Each condition's mean S, S_osc and RMS error with its 95 % interval, the verdicts
    in the title (drawn in a worker process)."""
    state = _queue(request).get(experiment_id)
    summary = summarize(state.experiment, list(state.records))
    body = await request.app.state.work.run(jobs.experiment_figure, state.experiment.name, summary)
    return Response(body, media_type="image/png", headers={"Cache-Control": "no-store"})


_TABLE: Responses = {
    **_ERRORS, 200: {"content": {"text/csv": {}, "application/vnd.apache.parquet": {}}}
}  # fmt: skip


@router.get("/{experiment_id}/results.csv", response_class=Response, responses=_TABLE)
def results_csv(experiment_id: str, request: Request) -> Response:
    """One row per trial: condition fields, noise seed, status, mean_S_m2,
    mean_S_osc_m2, rms_error_m, max_error_m, recording."""
    state = _queue(request).get(experiment_id)
    body = to_csv(experiment_results(state.experiment, state.records))
    return _download(body, f"{experiment_id}-results.csv", "text/csv")


@router.get("/{experiment_id}/results.parquet", response_class=Response, responses=_TABLE)
def results_parquet(experiment_id: str, request: Request) -> Response:
    """The same table as results.csv, as Parquet."""
    state = _queue(request).get(experiment_id)
    body = to_parquet(experiment_results(state.experiment, state.records))
    return _download(body, f"{experiment_id}-results.parquet", "application/vnd.apache.parquet")


def _download(body: bytes, filename: str, media_type: str) -> Response:
    return Response(
        body,
        media_type=media_type,
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )
