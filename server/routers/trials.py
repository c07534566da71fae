"""Trials: create, list, get, stop, and the emergency stop."""

from __future__ import annotations

import asyncio
import time

import orjson
from fastapi import APIRouter, Request
from fastapi.responses import Response

from .. import jobs
from ..errors import ErrorBody, Responses
from ..models import EstopPublic, TrialCreate, TrialPublic, json_body

router = APIRouter(prefix="/api", tags=["trials"])
_ERRORS: Responses = {
    401: {"model": ErrorBody, "description": "token missing or wrong"},
    409: {"model": ErrorBody, "description": "a trial is already running"},
    422: {"model": ErrorBody, "description": "bad input or unreachable path"},
    507: {"model": ErrorBody, "description": "the recording cannot be written"},
}


@router.post("/trials", response_model=TrialPublic, status_code=201, responses=_ERRORS,
             openapi_extra=json_body(TrialCreate))  # fmt: skip
async def create_trial(request: Request) -> Response:
    """Start a trial (one at a time): the body is a ``TrialCreate``; gains default to the
    paper's for the path. The body is parsed in a worker process and the trial planned
    in the robot process, so neither holds up the event loop (and the emergency stop)."""
    state = request.app.state
    spec, record = await jobs.run_parse(state.work, jobs.parse_trial, await request.body())
    trial = await asyncio.to_thread(state.manager.start, spec, record)
    return _json(trial.to_public(), 201)


def _json(value: object, status: int = 200) -> Response:
    """Encoded here, in a worker thread (orjson, ~10x json): a trial's spec can hold
    20,000 waypoints, and FastAPI would encode it on the event loop."""
    return Response(orjson.dumps(value), status, media_type="application/json")


@router.get("/trials", response_model=list[TrialPublic])
def list_trials(request: Request) -> Response:
    """Every trial this server has run, oldest first."""
    return _json([t.to_public() for t in request.app.state.manager.list()])


@router.get("/trials/{trial_id}", response_model=TrialPublic,
            responses={404: {"model": ErrorBody}})  # fmt: skip
def get_trial(trial_id: str, request: Request) -> Response:
    return _json(request.app.state.manager.get(trial_id).to_public())


@router.post("/trials/{trial_id}/stop", response_model=TrialPublic,
             responses={404: {"model": ErrorBody}, 401: {"model": ErrorBody}})  # fmt: skip
def stop_trial(trial_id: str, request: Request) -> Response:
    """End the trial at its next 10 ms block, or before it moves if it is still
    planning; its recording is kept. ``message`` says what the stop did."""
    return _json(request.app.state.manager.stop(trial_id).to_public())


ESTOP_CONFIRM_S = 0.5
"""How long the robot process has to confirm; after that it is killed (docs/safety.md)."""


@router.post("/estop", response_model=EstopPublic)
async def emergency_stop(request: Request) -> dict[str, object]:
    """Zero the motor outputs at once and abort the trial (planning or running), then
    answer with when the robot process did it.

    Open to anyone who can reach the port, whatever the Host, Origin or token, and its
    body is never read: stopping the robot must never be refused or wait. It runs on the
    event loop itself (no worker thread to wait for) and only writes to the robot
    process's emergency-stop channel; an unconfirmed stop kills the robot process, which
    closes the serial port so that the board's watchdog stops the motors.
    """
    manager = request.app.state.manager
    receipt = manager.emergency_stop()
    waiting = receipt.sent and receipt.robot_ready
    deadline = time.monotonic() + ESTOP_CONFIRM_S
    ack = manager.estop_ack(receipt.seq) if waiting else None
    while waiting and ack is None and time.monotonic() < deadline:
        await asyncio.sleep(0.001)
        ack = manager.estop_ack(receipt.seq)
    if ack is None and waiting:
        manager.estop_unconfirmed()
    trial = receipt.trial
    if not receipt.robot_ready:
        message = (
            "no robot process was ready, so nothing was driven: the stop waits for the one "
            "starting and aborts any trial it was about to run"
        )
    elif ack is not None:
        took = (ack.zeroed_ns - receipt.requested_ns) / 1e6
        what = f"trial {trial.id} aborted" if trial is not None else "no trial was running"
        message = f"outputs zeroed by the robot process {took:.1f} ms after the request; {what}"
    else:
        message = (
            "the robot process did not confirm the stop in time and was killed: its serial "
            "port is closed, so the board's watchdog zeroes the motors"
        )
    return {
        "outputs_zeroed": ack is not None or not receipt.robot_ready,
        "message": message,
        "trial": trial.to_public() if trial is not None else None,
        "requested_ns": receipt.requested_ns,
        "received_ns": ack.received_ns if ack is not None else None,
        "zeroed_ns": ack.zeroed_ns if ack is not None else None,
    }
