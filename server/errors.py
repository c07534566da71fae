"""Domain errors to HTTP: every error body is ``{"error": code, "message": sentence}``.

Handlers raise vgc_core errors (or ``TrialConflict``); this module maps each class to
a status code, so routes never build error responses by hand and never answer 500 for
bad input.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

from vgc_core import (
    InvalidParameter,
    NotARecording,
    RecordingWriteError,
    UnknownRecording,
    UnreachablePath,
    VgcError,
)
from vgc_core.errors import excerpt

__all__ = [
    "ErrorBody",
    "TrialConflict",
    "ExperimentRunning",
    "ExperimentConflict",
    "UnknownExperiment",
    "UnknownTrial",
    "Unauthorized",
    "SceneUnavailable",
    "install",
    "ERRORS",
]


Responses = dict[int | str, dict[str, Any]]
"""A route's ``responses=`` (FastAPI's type for it): status code to its OpenAPI entry."""


class ErrorBody(BaseModel):
    """The body of every 4xx/5xx answer."""

    error: str
    """A stable code: invalid_parameter, unreachable_path, trial_running, ..."""
    message: str
    """A sentence saying what was wrong and what is allowed."""
    trial_id: str | None = None
    """For trial_running: the trial that is running."""
    experiment_id: str | None = None
    """For experiment_running: the experiment that owns the robot."""


class TrialConflict(VgcError):
    code = "trial_running"

    def __init__(self, trial_id: str) -> None:
        self.trial_id = trial_id
        super().__init__(f"trial {trial_id} is running: stop it first (one trial at a time)")


class ExperimentRunning(VgcError):
    """A trial started by hand while an experiment owns the robot (HTTP 409)."""

    code = "experiment_running"

    def __init__(self, experiment_id: str, name: str) -> None:
        self.experiment_id = experiment_id
        super().__init__(
            f"experiment {experiment_id} ({name!r}) is running on the robot: pause or cancel "
            f"it first (POST /api/experiments/{experiment_id}/pause)"
        )


class ExperimentConflict(VgcError):
    """An experiment command that its state does not allow (HTTP 409)."""

    code = "experiment_conflict"


class TuneConflict(VgcError):
    """A tune job that cannot start now: one runs, or the robot is busy (HTTP 409)."""

    code = "tune_conflict"


class UnknownTuneJob(VgcError, LookupError):
    code = "unknown_tune_job"


class UnknownExperiment(VgcError, LookupError):
    code = "unknown_experiment"


class UnknownTrial(VgcError, LookupError):
    code = "unknown_trial"


class Unauthorized(VgcError):
    code = "unauthorized"


class SceneUnavailable(VgcError):
    """The 3-D scene is off, or holds no replay to change."""

    code = "scene_unavailable"


class InvalidRequest(VgcError, ValueError):
    """A request body that is not valid JSON or does not match its schema (HTTP 422)."""

    code = "invalid_request"


class ServerBusy(VgcError):
    """Too many heavy requests are running or waiting (HTTP 503, Retry-After)."""

    code = "server_busy"


class RobotProcessDied(VgcError, RuntimeError):
    """The robot process ended unexpectedly (the trial it ran is aborted)."""

    code = "robot_process_died"


ERRORS: dict[type[VgcError], int] = {
    InvalidParameter: 422,
    UnreachablePath: 422,
    NotARecording: 422,
    UnknownRecording: 404,
    UnknownTrial: 404,
    UnknownExperiment: 404,
    UnknownTuneJob: 404,
    TuneConflict: 409,
    TrialConflict: 409,
    ExperimentRunning: 409,
    ExperimentConflict: 409,
    Unauthorized: 401,
    SceneUnavailable: 409,
    RecordingWriteError: 507,
    RobotProcessDied: 503,
    ServerBusy: 503,
    InvalidRequest: 422,
}
"""Status code of each error class (the most specific class wins)."""


def _status(err: VgcError) -> int:
    for cls in type(err).__mro__:
        if cls in ERRORS:
            return ERRORS[cls]
    return 400


MESSAGE_CHARS = 1000
"""Longest message in an error body (a sentence, never the whole input)."""
_ABSOLUTE_PATH = re.compile(r"(?<![\w.:/])/(?!api/|docs|viser)(?:[^\s/'\"]+/)+([^\s/'\"]*)")
"""An absolute file path in a message (not a URL, not one of our own API paths)."""


def _public_message(message: str, request: Request | None) -> str:
    """The message as a client may see it: recording names, never the server's folders
    (any absolute path is cut to its last part), and never more than MESSAGE_CHARS."""
    if request is not None:
        folder = request.app.state.settings.recordings
        for prefix in {str(folder.resolve()) + "/", str(folder) + "/"}:
            message = message.replace(prefix, "")
        for name in {str(folder.resolve()), str(folder)}:
            message = message.replace(name, "the recordings folder")
    message = _ABSOLUTE_PATH.sub(lambda m: m.group(1) or "a folder", message)
    if len(message) > MESSAGE_CHARS:
        message = message[:MESSAGE_CHARS] + "..."
    return message


def _body(err: VgcError, request: Request | None = None) -> dict[str, object]:
    body: dict[str, object] = {"error": err.code, "message": _public_message(str(err), request)}
    if isinstance(err, TrialConflict):
        body["trial_id"] = err.trial_id
    if isinstance(err, ExperimentRunning):
        body["experiment_id"] = err.experiment_id
    return body


def validation_message(errors: Sequence[Mapping[str, Any]]) -> str:
    """Pydantic's errors as one sentence: where, an excerpt of the value, what is wrong."""
    parts = []
    for e in errors[:5]:
        loc = ".".join(str(p) for p in e.get("loc", ()) if p != "body")
        if e.get("type") == "json_invalid":
            return "the request body is not valid JSON: " + str(e.get("ctx", {}).get("error", ""))
        value = e.get("input")
        shown = "" if value is None or isinstance(value, dict) else f" = {excerpt(value)}"
        parts.append(f"{loc or 'body'}{shown} is not allowed: {e.get('msg', 'invalid')}")
    if len(errors) > 5:
        parts.append(f"and {len(errors) - 5} more")
    return "; ".join(parts) or "the request is not valid"


def install(app: FastAPI) -> None:
    """Register the exception handlers on ``app``."""

    @app.exception_handler(VgcError)
    async def _vgc(request: Request, exc: VgcError) -> JSONResponse:
        status = _status(exc)
        headers = {"Retry-After": "1"} if status == 503 else None
        return JSONResponse(_body(exc, request), status_code=status, headers=headers)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        message = exc.detail if isinstance(exc.detail, str) else "the request was refused"
        if exc.status_code == 404 and message == "Not Found":
            message = f"no such resource: {request.url.path}"
        return JSONResponse({"error": f"http_{exc.status_code}", "message": message},
                            status_code=exc.status_code, headers=exc.headers)  # fmt: skip

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        # A bug, not bad input: still a JSON body, so clients never see a bare 500.
        message = _public_message(f"unexpected {type(exc).__name__}: {exc}", request)
        return JSONResponse({"error": "internal_error", "message": message}, status_code=500)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse(
            {"error": "invalid_request", "message": validation_message(exc.errors())},
            status_code=422,
        )
