"""Analysis: compare two recordings (JSON, PNG and CSV), sensitivity, workspace map.

Recordings are opened by name in the recordings folder without following links; a bad
one is NotARecording (422) naming that file, a missing one UnknownRecording (404).
"""

from __future__ import annotations

import csv
import io
import tempfile
from contextlib import ExitStack
from pathlib import Path
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from vgc_core import InvalidParameter, velocity_sensitivity, workspace_map
from vgc_core.recording import Recording, compare_recordings, comparison_figure

from ..errors import ErrorBody
from ..models import SensitivityPublic, WorkspacePublic

router = APIRouter(prefix="/api", tags=["analysis"])
_ERR = {404: {"model": ErrorBody}, 422: {"model": ErrorBody}}


def _pair(request: Request, a: str, b: str):
    folder = request.app.state.settings.recordings
    with ExitStack() as stack:
        rec_a = stack.enter_context(Recording.open_in(folder, a))
        rec_b = stack.enter_context(Recording.open_in(folder, b))
        return compare_recordings(rec_a, rec_b)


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


def _cell(value: object) -> str:
    """A CSV cell; text a spreadsheet would run as a formula is prefixed with '."""
    if value is None:
        return ""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return str(value)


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
    buf = io.StringIO()
    # Quoted as needed: controller and path names come from the files and may hold
    # commas, quotes or line breaks.
    csv.writer(buf, lineterminator="\n").writerows([_cell(v) for v in row] for row in rows)
    text = buf.getvalue()
    name = f"compare_{Path(a).stem}_vs_{Path(b).stem}.csv"
    return Response(text, media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})  # fmt: skip


@router.get("/sensitivity", response_model=SensitivityPublic, responses=_ERR)
def sensitivity(
    request: Request,
    config: Annotated[list[float], Query(description="alpha1, beta1, alpha2, beta2 in rad")],
    direction: str = "x",
) -> dict[str, object]:
    """Lambda (Eq. 8) at a configuration for a moving direction (x, y, z or dx,dy,dz)."""
    s = velocity_sensitivity(request.app.state.manager.geometry, config, direction)
    return {"config": config, "direction": s.direction.tolist(), "lambda": s.vector.tolist(),
            "lambda_norm": s.norm}  # fmt: skip


@router.get("/workspace", response_model=WorkspacePublic, responses=_ERR)
def workspace(
    request: Request,
    direction: str = "x",
    points: Annotated[int, Query(ge=2, le=41)] = 9,
    plane: Literal["xz", "yz", "all"] = "xz",
) -> dict[str, object]:
    """|Lambda| over a grid of configurations (the paper's Fig. 3)."""
    count = points**4 if plane == "all" else points**2
    if count > 200_000:
        raise InvalidParameter(
            "points", points, "at most 21 with plane=all (200,000 configurations)"
        )
    m = workspace_map(request.app.state.manager.geometry, direction, points,
                      plane=None if plane == "all" else plane)  # fmt: skip
    return {"direction": m.direction.tolist(), "tips": m.tips.tolist(),
            "lambda_norm": m.lambda_norm.tolist()}  # fmt: skip
