"""Analysis: compare two recordings (JSON, PNG and CSV), sensitivity, workspace map.

Recordings are opened by name in the recordings folder without following links; a bad
one is NotARecording (422) naming that file, a missing one UnknownRecording (404).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from vgc_core import InvalidParameter

from .. import jobs
from ..errors import ErrorBody, Responses
from ..models import SensitivityPublic, WorkspacePublic

router = APIRouter(prefix="/api", tags=["analysis"])
_ERR: Responses = {404: {"model": ErrorBody}, 422: {"model": ErrorBody}}


async def _compare(request: Request, a: str, b: str, kind: str) -> bytes:
    folder = request.app.state.settings.recordings
    return await request.app.state.work.run(jobs.compare, folder, a, b, kind)


@router.get("/compare", responses=_ERR)
async def compare(request: Request, a: str, b: str) -> Response:
    """B against A: what `vgc compare A B --json` prints (computed in a worker process:
    two 30-minute recordings take seconds)."""
    return Response(await _compare(request, a, b, "json"), media_type="application/json")


@router.get("/compare.png", response_class=Response, responses=_ERR)
async def compare_png(request: Request, a: str, b: str) -> Response:
    """The comparison figure (the paper's Fig. 8/9/11 layout) as PNG."""
    return Response(await _compare(request, a, b, "png"), media_type="image/png")


@router.get("/compare.csv", response_class=Response, responses=_ERR)
async def compare_csv(request: Request, a: str, b: str) -> Response:
    """The comparison's numbers as CSV: one row per quantity, columns A, B."""
    name = f"compare_{Path(a).stem}_vs_{Path(b).stem}.csv"
    return Response(await _compare(request, a, b, "csv"), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})  # fmt: skip


@router.get("/sensitivity", response_model=SensitivityPublic, responses=_ERR)
async def sensitivity(
    request: Request,
    config: Annotated[list[float], Query(description="alpha1, beta1, alpha2, beta2 in rad")],
    direction: str = "x",
) -> Response:
    """Lambda (Eq. 8) at a configuration for a moving direction (x, y, z or dx,dy,dz)."""
    geometry = request.app.state.manager.geometry
    body = await request.app.state.work.run(jobs.sensitivity, geometry, config, direction)
    return Response(body, media_type="application/json")


@router.get("/workspace", response_model=WorkspacePublic, responses=_ERR)
async def workspace(
    request: Request,
    direction: str = "x",
    points: Annotated[int, Query(ge=2, le=41)] = 9,
    plane: Literal["xz", "yz", "all"] = "xz",
) -> Response:
    """|Lambda| over a grid of configurations (the paper's Fig. 3), computed in a worker
    process (200,000 configurations take a second of compiled code)."""
    count = points**4 if plane == "all" else points**2
    if count > 200_000:
        raise InvalidParameter(
            "points", points, "at most 21 with plane=all (200,000 configurations)"
        )
    geometry = request.app.state.manager.geometry
    body = await request.app.state.work.run(
        jobs.workspace, geometry, direction, points, None if plane == "all" else plane
    )
    return Response(body, media_type="application/json")
