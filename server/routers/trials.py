"""Trials: create, list, get, stop, and the emergency stop."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request

from vgc_core.spec import TrialSpec

from ..errors import ErrorBody
from ..models import TrialCreate, TrialPublic
from ..security import require_token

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


@router.post("/trials", response_model=TrialPublic, status_code=201, responses=_ERRORS,
             dependencies=[Depends(require_token)])  # fmt: skip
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
             responses={404: {"model": ErrorBody}, 401: {"model": ErrorBody}},
             dependencies=[Depends(require_token)])  # fmt: skip
def stop_trial(trial_id: str, request: Request) -> dict[str, object]:
    """End the trial at the next 10 ms block; its recording is kept."""
    return request.app.state.manager.stop(trial_id).to_public()


@router.post("/estop", response_model=TrialPublic | None)
def emergency_stop(request: Request) -> dict[str, object] | None:
    """Zero the motor outputs at once and abort the running trial (if any).

    Needs no token, on purpose: stopping the robot must never be refused.
    """
    trial = request.app.state.manager.emergency_stop()
    return trial.to_public() if trial else None
