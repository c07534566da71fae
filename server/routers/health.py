"""GET /api/health and /api/robot."""

from __future__ import annotations

from fastapi import APIRouter, Request

import vgc_core

from ..models import HealthPublic, RobotPublic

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
    }


@router.get("/scene")
def scene(request: Request) -> dict[str, object]:
    """The live 3-D scene's state (the page is at /viser/)."""
    scene = request.app.state.scene
    if scene is None:
        return {"enabled": False}
    return {"enabled": True, "url": "/viser/", **scene.describe()}


@router.get("/robot", response_model=RobotPublic)
async def robot(request: Request) -> dict[str, object]:
    """The robot: geometry, backend description and whether a trial is running
    (answered from a 100 ms cache, on the event loop, without a worker thread)."""
    manager = request.app.state.manager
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
