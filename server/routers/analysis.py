"""Analysis: compare two recordings (JSON and PNG), sensitivity, workspace map."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from vgc_core import InvalidParameter
from vgc_core.recording import compare_recordings, comparison_figure, resolve_recording

from .. import jobs
from ..errors import ErrorBody
from ..models import SensitivityPublic, WorkspacePublic

router = APIRouter(prefix="/api", tags=["analysis"])
_ERR = {404: {"model": ErrorBody}, 422: {"model": ErrorBody}}


def _pair(request: Request, a: str, b: str):
    folder = request.app.state.settings.recordings
    return compare_recordings(resolve_recording(folder, a), resolve_recording(folder, b))


@router.get("/compare", responses=_ERR)
def compare(request: Request, a: str, b: str) -> dict[str, object]:
    """B against A: what `vgc compare A B --json` prints."""
    return _pair(request, a, b).to_dict()


@router.get("/compare.png", response_class=Response, responses=_ERR)
def compare_png(request: Request, a: str, b: str) -> Response:
    """The comparison figure (the paper's Fig. 8/9/11 layout) as PNG."""
    comparison = _pair(request, a, b)
    with tempfile.TemporaryDirectory() as tmp:
        out = comparison_figure(comparison, Path(tmp) / "compare.png")
        return Response(out.read_bytes(), media_type="image/png")


@router.get("/compare.csv", response_class=Response, responses=_ERR)
def compare_csv(request: Request, a: str, b: str) -> Response:
    """The comparison's numbers as CSV: one row per quantity, columns A, B."""
    d = _pair(request, a, b).to_dict()
    rows = [("quantity", "A", "B")]
    for key in ("name", "controller", "path_kind", "status", "duration_s", "steps", "mean_S",
                "rms_error_m", "max_error_m"):  # fmt: skip
        rows.append((key, d["a"][key], d["b"][key]))
    for key in ("lambda_norm", "kp", "kd"):
        for part in ("min", "max"):
            rows.append((f"{key}_{part}", d["a"][key][part], d["b"][key][part]))
    rows.append(("mean_S_reduction_percent", "", d["mean_S_reduction_percent"]))
    rows.append(("aligned_on", d["aligned_on"], d["aligned_on"]))
    text = "\n".join(",".join("" if v is None else str(v) for v in row) for row in rows) + "\n"
    name = f"compare_{Path(a).stem}_vs_{Path(b).stem}.csv"
    return Response(text, media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})  # fmt: skip


@router.get("/sensitivity", response_model=SensitivityPublic, responses=_ERR)
async def sensitivity(
    request: Request,
    config: Annotated[list[float], Query(description="alpha1, beta1, alpha2, beta2 in rad")],
    direction: str = "x",
) -> dict[str, object]:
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
) -> dict[str, object]:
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
