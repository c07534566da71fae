"""The 3-D scene's replay: one recording, or two on one timeline (the second as a ghost).

Replay shares the scene with the live robot, so it is refused while a trial runs, and a
trial that starts ends the replay: the live scene is never mistaken for a replay.
Replay neither moves the robot nor changes data, so it needs no token.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, Request

from vgc_core import VgcError
from vgc_core.recording import Recording

from ..errors import ErrorBody, Responses, SceneUnavailable, TrialConflict
from ..models import ReplayChange, ReplayOpen
from ..replay import Replay
from ..scene import ArmScene

router = APIRouter(prefix="/api/replay", tags=["replay"])
_ERR: Responses = {404: {"model": ErrorBody}, 409: {"model": ErrorBody}, 422: {"model": ErrorBody}}
_IDLE: dict[str, object] = {"active": False}


def _scene(request: Request) -> ArmScene:
    scene = request.app.state.scene
    if scene is None:
        raise SceneUnavailable("the 3-D scene is off (the server was started with --no-scene)")
    return scene


def _open_all(folder: Path, names: list[str]) -> list[Recording]:
    """Open each recording by name (links refused); none is left open on an error."""
    opened: list[Recording] = []
    try:
        for name in names:
            opened.append(Recording.open_in(folder, name))
    except Exception:
        for rec in opened:
            rec.close()
        raise
    return opened


@router.get("", responses=_ERR)
def state(request: Request) -> dict[str, object]:
    """The replay on screen: its recordings, time, play state and speed."""
    replay = _scene(request).replay
    return _IDLE if replay is None else replay.state()


@router.post("", responses=_ERR)
def open_replay(body: ReplayOpen, request: Request) -> dict[str, object]:
    """Show one or two recordings in the 3-D scene instead of the robot."""
    scene = _scene(request)
    current = request.app.state.manager.current
    if current is not None:
        raise TrialConflict(current.id)
    replay = Replay(_open_all(request.app.state.settings.recordings, body.recordings))
    try:
        replay.update(t=min(body.t, replay.duration_s), speed=body.speed, playing=body.playing)
    except VgcError:
        replay.close()
        raise
    scene.start_replay(replay)
    return replay.state()


@router.patch("", responses=_ERR)
def change(body: ReplayChange, request: Request) -> dict[str, object]:
    """Scrub (t), play or pause, or change the speed of the replay on screen."""
    replay = _scene(request).replay
    if replay is None:
        raise SceneUnavailable("no replay is on screen: open one with POST /api/replay")
    replay.update(t=body.t, playing=body.playing, speed=body.speed)
    return replay.state()


@router.delete("", responses=_ERR)
def close(request: Request) -> dict[str, object]:
    """End the replay: the scene shows the robot again."""
    _scene(request).stop_replay()
    return _IDLE
