"""GET /api/health and /api/robot."""

from __future__ import annotations

import time

import orjson
from fastapi import APIRouter, Request
from fastapi.responses import Response

import vgc_core

from ..models import HealthPublic, RobotPublic
from ..robot.handle import DESCRIBE_MAX_AGE_S

router = APIRouter(prefix="/api", tags=["robot"])


@router.get("/health", response_model=HealthPublic)
def health(request: Request) -> dict[str, object]:
    """The server is up (used by the Docker healthcheck and the tests)."""
    hub = request.app.state.hub
    return {
        "status": "ok",
        "version": vgc_core.__version__,
        "backend": request.app.state.settings.backend,
        "telemetry_viewers": hub.viewer_count,
        "telemetry_dropped": hub.dropped_total,
        "web_priority": getattr(request.app.state, "web_priority", "normal"),
    }


@router.get("/scene")
def scene(request: Request) -> dict[str, object]:
    """The live 3-D scene's state (the page is at /viser/)."""
    scene = request.app.state.scene
    if scene is None:
        return {"enabled": False}
    return {"enabled": True, "url": "/viser/", **scene.describe()}


@router.get("/robot", response_model=RobotPublic)
async def robot(request: Request) -> Response:
    """The robot: geometry, backend description and whether a trial is running.

    Answered on the event loop from a cache of the encoded answer, at most 100 ms old
    (as the robot process's state is): twenty clients polling in a loop then cost the
    event loop a lookup each, and an emergency stop is not kept waiting behind them."""
    state = request.app.state
    manager = state.manager
    key = (manager.version, manager.robot.restarts, manager.robot.pid)
    cached = getattr(state, "robot_answer", None)
    now = time.monotonic()
    if cached is not None and cached[1] == key and now - cached[0] <= DESCRIBE_MAX_AGE_S:
        return Response(cached[2], media_type="application/json")
    body = orjson.dumps(await _robot(manager))
    state.robot_answer = (now, key, body)
    return Response(body, media_type="application/json")


async def _robot(manager) -> dict[str, object]:
    robot = await manager.describe_async()
    current = manager.current
    return {
        "backend": robot["backend"],
        "geometry": manager.geometry.to_dict(),
        "description": robot["description"],
        "state": "running" if current else "idle",
        "config": robot["config"],
        "trial_id": current.id if current else None,
        "robot_process": {**robot["process"], "restarts": manager.robot.restarts},
    }
