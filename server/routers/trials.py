"""Trials: create, list, get, stop, and the emergency stop."""

from __future__ import annotations

import asyncio
import time

from fastapi import APIRouter, Request

from vgc_core.spec import TrialSpec

from ..errors import ErrorBody
from ..models import EstopPublic, TrialCreate, TrialPublic

router = APIRouter(prefix="/api", tags=["trials"])
_ERRORS = {
    401: {"model": ErrorBody, "description": "token missing or wrong"},
    409: {"model": ErrorBody, "description": "a trial is already running"},
    422: {"model": ErrorBody, "description": "bad input or unreachable path"},
    507: {"model": ErrorBody, "description": "the recording cannot be written"},
}


def spec_from(body: TrialCreate) -> TrialSpec:
    """The API's trial body as the core's TrialSpec (the CLI builds the same object)."""
    p, g = body.path, body.gains
    tup = lambda v: None if v is None else tuple(v)  # noqa: E731
    return TrialSpec(
        path=p.kind, controller=body.controller, kp=g.kp, ki=g.ki, kd=g.kd, k1=g.k1, k2=g.k2,
        duration_s=body.duration_s, rate_hz=body.rate_hz, error_source=body.error_source,
        start=tup(p.start), end=tup(p.end), radius_m=p.radius_m,
        displacement_m=tup(p.displacement_m),
        points_m=None if p.points_m is None else tuple(tuple(q) for q in p.points_m),
        times_s=tup(p.times_s),
    )  # fmt: skip


@router.post("/trials", response_model=TrialPublic, status_code=201, responses=_ERRORS)
def create_trial(body: TrialCreate, request: Request) -> dict[str, object]:
    """Start a trial (one at a time). Gains default to the paper's for the path."""
    return request.app.state.manager.start(spec_from(body), record=body.record).to_public()


@router.get("/trials", response_model=list[TrialPublic])
def list_trials(request: Request) -> list[dict[str, object]]:
    """Every trial this server has run, oldest first."""
    return [t.to_public() for t in request.app.state.manager.list()]


@router.get("/trials/{trial_id}", response_model=TrialPublic,
            responses={404: {"model": ErrorBody}})  # fmt: skip
def get_trial(trial_id: str, request: Request) -> dict[str, object]:
    return request.app.state.manager.get(trial_id).to_public()


@router.post("/trials/{trial_id}/stop", response_model=TrialPublic,
             responses={404: {"model": ErrorBody}, 401: {"model": ErrorBody}})  # fmt: skip
def stop_trial(trial_id: str, request: Request) -> dict[str, object]:
    """End the trial at its next 10 ms block, or before it moves if it is still
    planning; its recording is kept. ``message`` says what the stop did."""
    return request.app.state.manager.stop(trial_id).to_public()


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
    deadline = time.monotonic() + ESTOP_CONFIRM_S
    ack = manager.estop_ack(receipt.seq) if receipt.sent else None
    while receipt.sent and ack is None and time.monotonic() < deadline:
        await asyncio.sleep(0.001)
        ack = manager.estop_ack(receipt.seq)
    if ack is None and receipt.sent:
        manager.estop_unconfirmed()
    trial = receipt.trial
    if ack is not None:
        took = (ack.zeroed_ns - receipt.requested_ns) / 1e6
        what = f"trial {trial.id} aborted" if trial is not None else "no trial was running"
        message = f"outputs zeroed by the robot process {took:.1f} ms after the request; {what}"
    else:
        message = (
            "the robot process did not confirm the stop in time and was killed: its serial "
            "port is closed, so the board's watchdog zeroes the motors"
        )
    return {
        "outputs_zeroed": ack is not None,
        "message": message,
        "trial": trial.to_public() if trial is not None else None,
        "requested_ns": receipt.requested_ns,
        "received_ns": ack.received_ns if ack is not None else None,
        "zeroed_ns": ack.zeroed_ns if ack is not None else None,
    }
