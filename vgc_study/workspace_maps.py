"""Experiment 1: |Lambda| over the workspace (paper Fig. 3) and every quantitative
|Lambda| statement of the paper (Sec. 3.2, 3.3.2, 3.3.3, 4.2.1).

All values come from ``vgc_core.sensitivity`` on the default geometry
(docs/model.md); nothing here is fitted. The straight arm psi = 0 is a singular
configuration: J_xpsi loses the Z direction there, and the sensitivity module gives
|Lambda| = 0 for a move along a lost direction (the limit of ever faster rods). The
experiment shows that limit by approaching the straight arm.

``run`` is ``measure`` (every |Lambda| the section quotes, into a frozen
``WorkspaceMapsResults``) followed by ``draw_figures`` and ``render_section`` (text,
claims, conclusions and data from those numbers only, one function per subsection), so
that wording can change and be tested without recomputing the maps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vgc_core import (
    GEOMETRY_PRESETS,
    Geometry,
    LinePath,
    WorkspaceMap,
    plan_trial,
    sensitivity_norm_batch,
    tip_jacobian_batch,
    tip_position,
    velocity_sensitivity,
    workspace_map,
)

from .contract import Claim, Section, Verdict, claim, md_table, num, pct, percent_higher, verdict
from .figures import pyplot, save

__all__ = [
    "run",
    "measure",
    "render_section",
    "draw_figures",
    "WorkspaceMapsResults",
    "PAPER",
    "sec33_values",
    "line_change",
    "direction_sweep",
]

PI = math.pi
PAPER = {
    "point1": ((0.0, -PI / 64, 0.0, PI / 60), 16.7055),
    "point2": ((0.0, -PI / 64, 0.0, PI / 64), 72.5550),
    "pointA_x": ((0.0, -PI / 24, 0.0, PI / 12), 71.5481),
    "pointA_y": ((0.0, -PI / 24, 0.0, PI / 12), 190.7764),
}
"""The paper's configurations and |Lambda| values (Sec. 3.3.2, 3.3.3)."""
PAPER_HIGHER_12 = 334.3  # "|A2| is 334.3% higher than |A1|"
PAPER_HIGHER_XY = 166.6  # "|Ay| is 166.6% higher than |Ax|"
PAPER_LINE_CHANGE = 85.7  # Sec. 4.2.1, Fig. 8(c)
PAPER_TOP_XY_MIN = 120.0  # Sec. 3.2: ">= 120" along X or Y at the top centre
PAPER_TOP_Z_MAX = 40.0  # Sec. 3.2: "<= 40" along Z there
ANGLE_LIMIT = PI / 12
"""Grid half-range per platform angle. The paper does not give Fig. 3's range; pi/12 is
the largest angle among its quoted configurations (point A's beta2)."""


def sec33_values(geometry: Geometry) -> dict[str, float]:
    """|Lambda| at the paper's points 1, 2 (along X) and A (along X and Y)."""
    return {
        "point1": velocity_sensitivity(geometry, PAPER["point1"][0], "x").norm,
        "point2": velocity_sensitivity(geometry, PAPER["point2"][0], "x").norm,
        "pointA_x": velocity_sensitivity(geometry, PAPER["pointA_x"][0], "x").norm,
        "pointA_y": velocity_sensitivity(geometry, PAPER["pointA_y"][0], "y").norm,
    }


def line_change(lam: np.ndarray) -> dict[str, float]:
    """Three readings of "|Lambda| along the line changes by X%, from the starting point
    to the end point" (Sec. 4.2.1): the paper does not say which."""
    lo, hi = float(lam.min()), float(lam.max())
    return {
        "start": float(lam[0]),
        "end": float(lam[-1]),
        "min": lo,
        "max": hi,
        "range_percent": 100.0 * (hi - lo) / hi,
        "start_to_peak_percent": 100.0 * (hi - lam[0]) / hi,
        "start_to_end_percent": 100.0 * (lam[-1] - lam[0]) / lam[0],
        "peak_inside": float(0 < int(np.argmax(lam)) < lam.size - 1),
    }


def _line_lambdas(geometry: Geometry, samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """|Lambda| along the planned straight line (our minimum-norm plan) and along the
    straight interpolation of the paper's start and end configurations (moving along
    the tip velocity that interpolation produces)."""
    plan = plan_trial(geometry, LinePath(), 1000.0, 10.0)
    keep = np.linspace(0, plan.steps - 1, samples).astype(int)
    lam_plan, _ = sensitivity_norm_batch(geometry, plan.config_desired[keep],
                                         plan.direction[keep])  # fmt: skip
    a, b = np.array(LinePath().start), np.array(LinePath().end)
    s = np.linspace(0.0, 1.0, samples)
    cfgs = a + s[:, None] * (b - a)
    dirs = tip_jacobian_batch(geometry, cfgs) @ (b - a)
    lam_interp, _ = sensitivity_norm_batch(geometry, cfgs, dirs)
    return s, lam_plan, lam_interp


def _approach(geometry: Geometry) -> list[tuple[float, float, float, float]]:
    """|Lambda| along X, Y, Z at psi = eps [0, 1, 0, 1] as eps -> 0 (straight arm)."""
    rows = []
    for eps in (0.1, 0.01, 0.001, 1e-4, 0.0):
        psi = eps * np.array([0.0, 1.0, 0.0, 1.0])
        x, y, z = (velocity_sensitivity(geometry, psi, d).norm for d in "xyz")
        rows.append((eps, x, y, z))
    return rows


def _figure(maps: dict[str, tuple], figures_dir: Path) -> str:
    plt = pyplot()
    fig = plt.figure(figsize=(15, 9), constrained_layout=True)
    fig.suptitle("|Λ| over the workspace for motion along X, Y, Z (cf. paper Fig. 3)")
    for col, d in enumerate("xyz"):
        plane, full = maps[d]
        vmax = float(np.percentile(full.lambda_norm, 99))
        ax = fig.add_subplot(2, 3, col + 1)
        sc = ax.scatter(plane.tips[:, 0] * 1000, plane.tips[:, 2] * 1000, c=plane.lambda_norm,
                        s=14, cmap="jet", vmin=0, vmax=vmax)  # fmt: skip
        ax.plot(0, tip_position(Geometry(), np.zeros(4))[2] * 1000, "k*", ms=12,
                label="straight arm (singular)")  # fmt: skip
        ax.set_xlabel("tip X (mm)")
        ax.set_ylabel("tip Z (mm)")
        ax.set_title(f"moving along {d.upper()}: bending in X-Z (α1 = α2 = 0)")
        ax.legend(fontsize=7, loc="lower center")
        fig.colorbar(sc, ax=ax, label="|Λ|")
        ax3 = fig.add_subplot(2, 3, col + 4, projection="3d")
        order = np.argsort(full.lambda_norm)
        tips = full.tips[order] * 1000
        sc3 = ax3.scatter(tips[:, 0], tips[:, 1], tips[:, 2], c=full.lambda_norm[order], s=3,
                          cmap="jet", vmin=0, vmax=vmax)  # fmt: skip
        ax3.set_xlabel("X (mm)")
        ax3.set_ylabel("Y (mm)")
        ax3.set_zlabel("Z (mm)")
        ax3.set_title(f"moving along {d.upper()}: all four angles ({full.configs.shape[0]} "
                      "configurations)", fontsize=9)  # fmt: skip
        fig.colorbar(sc3, ax=ax3, label="|Λ|", shrink=0.7)
    return save(fig, figures_dir, "workspace_maps.png")


def _line_figure(s: np.ndarray, lam_plan: np.ndarray, lam_interp: np.ndarray,
                 figures_dir: Path) -> str:  # fmt: skip
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6), constrained_layout=True)
    ax.plot(s, lam_plan, label="our planned line (minimum-norm IK)")
    ax.plot(s, lam_interp, "--", label="paper's start→end configurations, interpolated")
    ax.set_xlabel("progress along the line (0 = start, 1 = end)")
    ax.set_ylabel("|Λ| along the moving direction")
    ax.set_title("|Λ| along the straight line of Sec. 4.2.1 (cf. paper Fig. 8(c))")
    ax.legend(fontsize=8)
    return save(fig, figures_dir, "line_lambda.png")


def direction_sweep(geometry: Geometry) -> dict[str, float]:
    """How fast |Lambda| along X changes with the bending direction near points 1 and 2:
    theta = atan2(beta2, beta1) of each point, |Lambda|_X at 130 and 140 deg at point 1's
    bend, and the change of direction a 4.34x ratio would need at that slope."""
    p1, p2 = PAPER["point1"][0], PAPER["point2"][0]
    bend = math.hypot(p1[1], p1[3])

    def lam_at(deg: float) -> float:
        t = math.radians(deg)
        return velocity_sensitivity(geometry, (0.0, bend * math.cos(t), 0.0,
                                               bend * math.sin(t)), "x").norm  # fmt: skip

    at130, at140 = lam_at(130.0), lam_at(140.0)
    per_degree = abs(math.log(at130 / at140)) / 10.0 if at130 > 0 and at140 > 0 else 0.0
    return {
        "theta1_deg": math.degrees(math.atan2(p1[3], p1[1])),
        "theta2_deg": math.degrees(math.atan2(p2[3], p2[1])),
        "at130": at130, "at140": at140,
        "degrees_for_paper_ratio": (math.log(72.555 / 16.7055) / per_degree
                                    if per_degree else math.inf),
    }  # fmt: skip


@dataclass(frozen=True)
class WorkspaceMapsResults:
    """Every number experiment 1 reports, measured by ``measure`` and only read by the
    rendering functions, so that the text can change without recomputing the maps."""

    n_plane: int
    """Grid values per bending angle of the X-Z plane maps (n_plane² configurations)."""
    n_full: int
    """Grid values per platform angle of the 3-D maps (n_full⁴ configurations)."""
    maps: dict[str, tuple[WorkspaceMap, WorkspaceMap]]
    """Per moving direction "x", "y", "z": the X-Z plane map and the 3-D map (|Λ|, -)."""
    sec33: dict[str, float]
    """|Λ| (-) at the paper's points 1, 2 (along X) and A (along X and Y), ``sec33_values``."""
    sec33_paper_fit: dict[str, float]
    """The same on the "paper-fit" geometry (rod circle fitted to the paper's values), -."""
    top: dict[str, float]
    """|Λ| (-) at the straight arm (top centre, ψ = 0) along "x", "y", "z"."""
    top_percentile: dict[str, float]
    """Per direction: share of the 3-D map with |Λ| at or below ``top``'s, %."""
    line_progress: np.ndarray
    """Progress along the straight line of Sec. 4.2.1 (0 = start, 1 = end), -."""
    line_plan: np.ndarray
    """|Λ| (-) along our planned line (minimum-norm IK) at ``line_progress``."""
    line_interp: np.ndarray
    """|Λ| (-) along the interpolated paper start/end configurations at ``line_progress``."""
    line: dict[str, float]
    """``line_change`` of ``line_plan``: |Λ| at start, end, min, max (-) and changes (%)."""
    line_interpolated: dict[str, float]
    """``line_change`` of ``line_interp``, the same keys."""
    approach: list[tuple[float, float, float, float]]
    """(ε in rad, |Λ| along X, Y, Z) at ψ = ε·[0, 1, 0, 1], ε falling to 0 (``_approach``)."""
    direction_sweep: dict[str, float]
    """Bending directions of points 1, 2 (deg), |Λ|_X at 130 and 140 deg (-), and the
    change of direction (deg) the paper's 4.34x ratio would need (``direction_sweep``)."""


def run(quick: bool, figures_dir: Path) -> Section:
    """Maps, the singular straight arm, and the paper's |Lambda| numbers beside ours."""
    results = measure(quick)
    return render_section(results, draw_figures(results, figures_dir))


def measure(quick: bool) -> WorkspaceMapsResults:
    """Compute the maps and every |Λ| the section quotes, on the default geometry (and
    the paper-fit one for the magnitudes); nothing here writes text or files, so the
    rendering can be read and tested on its own."""
    g = Geometry()
    n_plane, n_full, n_line = (9, 5, 41) if quick else (41, 13, 401)
    maps = {d: (workspace_map(g, d, n_plane, ANGLE_LIMIT, plane="xz"),
                workspace_map(g, d, n_full, ANGLE_LIMIT)) for d in "xyz"}  # fmt: skip
    top = {d: velocity_sensitivity(g, np.zeros(4), d).norm for d in "xyz"}
    s, lam_plan, lam_interp = _line_lambdas(g, n_line)
    return WorkspaceMapsResults(
        n_plane=n_plane, n_full=n_full, maps=maps, sec33=sec33_values(g),
        sec33_paper_fit=sec33_values(GEOMETRY_PRESETS["paper-fit"]), top=top,
        top_percentile={d: 100.0 * float(np.mean(maps[d][1].lambda_norm <= top[d]))
                        for d in "xyz"},
        line_progress=s, line_plan=lam_plan, line_interp=lam_interp,
        line=line_change(lam_plan), line_interpolated=line_change(lam_interp),
        approach=_approach(g), direction_sweep=direction_sweep(g),
    )  # fmt: skip


def draw_figures(r: WorkspaceMapsResults, figures_dir: Path) -> list[str]:
    """Write the maps and the line's |Λ| as PNGs under ``figures_dir``; returns the file
    names in order, as ``Section["figures"]`` lists them."""
    return [_figure(r.maps, figures_dir),
            _line_figure(r.line_progress, r.line_plan, r.line_interp, figures_dir)]  # fmt: skip


def render_section(r: WorkspaceMapsResults, figures: list[str]) -> Section:
    """The section the report prints, from measured numbers only (``figures``: the PNG
    names ``draw_figures`` wrote), so that a change of wording needs no recomputation."""
    return Section(title="|Λ| workspace maps and the paper's |Λ| numbers",
                   markdown=_markdown(r), claims=_claims(r), figures=figures,
                   conclusions=_conclusions(r), data=_data(r), verdicts=_verdicts(r),
                   findings=_findings(r))  # fmt: skip


def _markdown(r: WorkspaceMapsResults) -> str:
    """The section's text: the maps' grid and summary, the singular straight arm, and
    the straight line of Sec. 4.2.1."""
    return _maps_md(r) + _straight_arm_md(r) + _line_md(r)


def _maps_md(r: WorkspaceMapsResults) -> str:
    """The grid and how |Λ| is computed, then each map's range beside its value at the
    straight arm, so that the reader sees where the paper's top centre sits."""
    rows = []
    for d in "xyz":
        full = r.maps[d][1].lambda_norm
        rows.append([d.upper(), num(full.min()), num(float(np.median(full))), num(full.max()),
                     num(r.top[d]), str(int((full == 0).sum()))])  # fmt: skip
    table = md_table(["direction", "min", "median", "max", "at the straight arm",
                      "configurations with |Λ| = 0"], rows)  # fmt: skip
    return (
        f"Grid: every platform angle in [-π/12, π/12] ({r.n_full}⁴ = {r.n_full**4} "
        f"configurations for the 3-D maps, {r.n_plane}² in the X-Z bending plane); |Λ| = "
        "1/‖J_lψ J_xψ⁺ d‖ for the unit moving direction d (Eq. 8 with Eq. 4), exact "
        "pseudo-inverse.\n\n" + table
    )


def _straight_arm_md(r: WorkspaceMapsResults) -> str:
    """Why |Λ|_Z is 0 at ψ = 0, and |Λ| as the arm approaches it, since the maps contain
    that singular point and VG's gains depend on |Λ| there."""
    rows = [[num(e), num(x), num(y), num(z)] for e, x, y, z in r.approach]
    return (
        "\n**The singular straight arm.** At ψ = 0 the tip cannot move along Z (J_xψ has "
        "rank 2), so a move along Z needs infinitely fast rods and |Λ|_Z = 0; the maps "
        "contain that point. Approaching it along ψ = ε·[0, 1, 0, 1]:\n\n"
        + md_table(["ε (rad)", "|Λ| X", "|Λ| Y", "|Λ| Z"], rows)
    )


def _line_md(r: WorkspaceMapsResults) -> str:
    """The readings of the paper's 85.7 % on two paths between the same tips, since the
    paper says neither which reading nor which path."""
    paths = (("our planned line", r.line),
             ("interpolated paper configurations", r.line_interpolated))  # fmt: skip
    rows = [[name, num(c["start"]), num(c["max"]), num(c["end"]), pct(c["range_percent"]),
             pct(c["start_to_peak_percent"]), pct(c["start_to_end_percent"]),
             "yes" if c["peak_inside"] else "no"] for name, c in paths]  # fmt: skip
    table = md_table(["path", "start", "peak", "end", "(max−min)/max", "(peak−start)/peak",
                      "(end−start)/start", "rises then falls"], rows)  # fmt: skip
    return (
        "\n**Along the straight line of Sec. 4.2.1** (two readings of the paper's 85.7%, "
        "two paths between the same tips):\n\n" + table
    )


def _claims(r: WorkspaceMapsResults) -> list[Claim]:
    """The claims table's rows: the points of Sec. 3.3 first, then the top centre and
    the straight line."""
    return _point_claims(r) + _top_and_line_claims(r)


def _point_claims(r: WorkspaceMapsResults) -> list[Claim]:
    """Each of the paper's |Λ| values at points 1, 2 and A, and its two ratios."""
    v, sweep = r.sec33, r.direction_sweep
    h12 = percent_higher(v["point1"], v["point2"])
    hxy = percent_higher(v["pointA_x"], v["pointA_y"])
    return [
        claim("|Λ| along X at point 1 [0, −π/64, 0, π/60] (3.3.2)", "16.7055",
              num(v["point1"]), f"ours ÷ paper = {v['point1'] / 16.7055:.3f}",
              "our magnitudes scale with 1/rod radius; the paper gives no rod radius"),
        claim("|Λ| along X at point 2 [0, −π/64, 0, π/64] (3.3.2)", "72.5550",
              num(v["point2"]), f"ours ÷ paper = {v['point2'] / 72.555:.3f}",
              "points 1 and 2 differ by 0.0033 rad in β2 only (bending directions "
              f"{sweep['theta1_deg']:.1f} and {sweep['theta2_deg']:.1f} deg); this model's "
              f"|Λ|_X falls steeply with direction there ({num(sweep['at130'], 3)} at 130 deg, "
              f"{num(sweep['at140'], 3)} at 140 deg) but not 4x in 1.8 deg"),
        claim("|Λ2| higher than |Λ1| (3.3.2)", f"{PAPER_HIGHER_12}% (4.34x)",
              f"{h12:.1f}% ({v['point2'] / v['point1']:.2f}x)",
              f"{h12 - PAPER_HIGHER_12:+.1f} percentage points",
              "the paper's two configurations are too close for its ratio"),
        claim("|Λ| along X at point A [0, −π/24, 0, π/12] (3.3.3)", "71.5481",
              num(v["pointA_x"]), f"ours ÷ paper = {v['pointA_x'] / 71.5481:.3f}", ""),
        claim("|Λ| along Y at point A (3.3.3)", "190.7764", num(v["pointA_y"]),
              f"ours ÷ paper = {v['pointA_y'] / 190.7764:.3f}", ""),
        claim("|Λy| higher than |Λx| at point A (3.3.3)", f"{PAPER_HIGHER_XY}% (2.67x)",
              f"{hxy:.1f}% ({v['pointA_y'] / v['pointA_x']:.2f}x)",
              f"{hxy - PAPER_HIGHER_XY:+.1f} percentage points",
              "the direction effect; same sign" if hxy > 0 else "opposite sign"),
    ]  # fmt: skip


def _top_and_line_claims(r: WorkspaceMapsResults) -> list[Claim]:
    """The bounds of Sec. 3.2 at the top centre, and the change along the line (4.2.1)."""
    top, line = r.top, r.line
    return [
        claim("|Λ| along X and Y at the top centre (3.2)", f"≥ {PAPER_TOP_XY_MIN:g}",
              f"X {num(top['x'])}, Y {num(top['y'])}",
              f"ours ÷ 120 = {min(top['x'], top['y']) / PAPER_TOP_XY_MIN:.3f}",
              "holds" if min(top["x"], top["y"]) >= PAPER_TOP_XY_MIN else "below the bound"),
        claim("|Λ| along Z at the top centre (3.2)", f"≤ {PAPER_TOP_Z_MAX:g}", num(top["z"]),
              "within the bound" if top["z"] <= PAPER_TOP_Z_MAX else "above the bound",
              "exactly singular along Z; the paper says 'a singularity' too"),
        claim("change of |Λ| along the straight line (4.2.1, Fig. 8c)",
              f"{PAPER_LINE_CHANGE}%", pct(line["range_percent"]),
              f"{line['range_percent'] - PAPER_LINE_CHANGE:+.1f} percentage points",
              "read as (max−min)/max along our planned line; "
              f"(peak−start)/peak = {pct(line['start_to_peak_percent'])}, "
              f"(end−start)/start = {pct(line['start_to_end_percent'])}; "
              + ("rises then falls, as Fig. 8(c)" if line["peak_inside"] else
                 "does not rise then fall")),
    ]  # fmt: skip


def _conclusions(r: WorkspaceMapsResults) -> list[str]:
    """The section's conclusions, each sentence chosen by the measured numbers; the
    last only where |Λ| jumps at the straight arm (VG's gains jump with it)."""
    v, top, rank_top = r.sec33, r.top, r.top_percentile
    ordering = "X/Y above Z" if min(top["x"], top["y"]) > top["z"] else "not X/Y above Z"
    scale = [v[k] / PAPER[k][1] for k in PAPER]
    limit_x = r.approach[-2][1]  # the smallest eps > 0
    conclusions = [
        f"|Λ| depends on the moving direction as the paper says: at point A it is "
        f"{v['pointA_y'] / v['pointA_x']:.2f}x higher along Y than along X (paper "
        f"{190.7764 / 71.5481:.2f}x), and at the straight arm it is {ordering} "
        f"({num(top['x'])} vs {num(top['z'])}, Z singular).",
        f"At the straight arm |Λ| along X is at the {rank_top['x']:.0f}th percentile of the "
        f"X map and along Z at the {rank_top['z']:.0f}th of the Z map (paper: the top centre "
        "is red for X and Y, blue for Z).",
        f"Our |Λ| magnitudes are {min(scale):.2f}-{max(scale):.2f} times the paper's at its "
        f"quoted points, and points 1 and 2 differ {v['point2'] / v['point1']:.2f}x, not "
        f"{72.555 / 16.7055:.2f}x.",
    ]
    if abs(limit_x - top["x"]) > 0.05 * top["x"]:
        conclusions.append(
            f"|Λ| is discontinuous at the singular straight arm: approaching it along "
            f"ψ = ε·[0, 1, 0, 1], |Λ| along X tends to {num(limit_x)}, but it is "
            f"{num(top['x'])} exactly at ψ = 0 (the minimum-norm pseudo-inverse changes "
            "discontinuously where J_xψ loses rank), so VG gains jump there."
        )
    return conclusions


def _verdicts(r: WorkspaceMapsResults) -> list[Verdict]:
    """The opening table's rows for experiment 1, decided from the measured values."""
    v, fit, top, line = r.sec33, r.sec33_paper_fit, r.top, r.line
    sweep = r.direction_sweep
    scale = [v[k] / PAPER[k][1] for k in PAPER]
    fit_scale = [fit[k] / PAPER[k][1] for k in PAPER]
    in_range = min(fit_scale) > 0.5 and max(fit_scale) < 2.0
    ratio12, ratio_xy = v["point2"] / v["point1"], v["pointA_y"] / v["pointA_x"]
    apart = abs(sweep["theta2_deg"] - sweep["theta1_deg"])
    rows = [
        verdict(
            "|Λ| magnitudes at the paper's points (16.7 to 190.8; Sec. 3.3)",
            "16.7, 72.6, 71.5, 190.8",
            ", ".join(num(v[k], 3) for k in PAPER),
            "not testable on this model",
            f"|Λ| scales with 1/rod radius, which the paper does not give: ours are "
            f"{min(scale):.2f}-{max(scale):.2f}x the paper's; the geometry fitted to them "
            f"(paper-fit, rod circle {1000 * GEOMETRY_PRESETS['paper-fit'].rod_radius_m:.1f} "
            f"mm) gives {min(fit_scale):.2f}-{max(fit_scale):.2f}x"
            + (" (docs/model.md)" if in_range else ", still out of range (docs/model.md)"),
        ),
        verdict(
            "|Λ| depends on the moving direction: at point A, Y above X (3.3.3)",
            f"{190.7764 / 71.5481:.2f}x", f"{ratio_xy:.2f}x",
            "reproduced" if ratio_xy > 1.5 else ("partly" if ratio_xy > 1 else
                                                 "not reproduced"),
            "same direction, a smaller ratio" if ratio_xy > 1 else "the opposite direction",
        ),
        verdict(
            "point 2's |Λ| is 4.34x point 1's (3.3.2)", "4.34x", f"{ratio12:.2f}x",
            "not reproduced" if ratio12 < 2 else ("partly" if ratio12 < 3.5 else "reproduced"),
            f"the points' bending directions are {apart:.1f} deg apart; |Λ|_X changes "
            f"steeply with direction there ({num(sweep['at130'], 3)} at 130 deg, "
            f"{num(sweep['at140'], 3)} at 140 deg), but a 4.34x change would need "
            f"~{sweep['degrees_for_paper_ratio']:.0f} deg",
        ),
        verdict(
            "top centre: |Λ| along X/Y ≥ 120, along Z ≤ 40 (3.2)", "≥ 120 / ≤ 40",
            f"{num(min(top['x'], top['y']), 4)} / {num(top['z'], 3)}",
            "partly" if top["z"] <= PAPER_TOP_Z_MAX and min(top["x"], top["y"]) > top["z"]
            else "not reproduced",
            "the ordering holds (Z exactly singular); the magnitude is below 120 (1/rod radius)",
        ),
        verdict(
            "|Λ| changes by 85.7 % along the straight line, rising then falling (4.2.1)",
            f"{PAPER_LINE_CHANGE} %", pct(line["range_percent"]),
            "reproduced" if abs(line["range_percent"] - PAPER_LINE_CHANGE) < 10
            and line["peak_inside"] else "partly",
            "read as (max−min)/max along our planned line"
            + ("; rises then falls" if line["peak_inside"] else "; does not rise then fall"),
        ),
    ]  # fmt: skip
    return rows


def _data(r: WorkspaceMapsResults) -> dict[str, object]:
    """``Section["data"]``: the numbers behind the text, for tests and reuse (keys as
    before the results were a dataclass)."""
    return {
        "sec33": r.sec33,
        "top": r.top,
        "top_percentile": r.top_percentile,
        "line": r.line,
        "line_interpolated": r.line_interpolated,
        "approach": r.approach,
        "direction_sweep": r.direction_sweep,
        "sec33_paper_fit": r.sec33_paper_fit,
    }


def _findings(r: WorkspaceMapsResults) -> list[str]:
    """Experiment 1's sentence for the report's opening paragraph."""
    v = r.sec33
    return [
        f"The |Λ| of this model is {min(v[k] / PAPER[k][1] for k in PAPER):.2f}-"
        f"{max(v[k] / PAPER[k][1] for k in PAPER):.2f}x the paper's at its quoted points "
        "(the rod radius, which the paper does not give, sets the scale); its direction "
        f"effect holds (point A: Y {v['pointA_y'] / v['pointA_x']:.2f}x X, paper 2.67x)."
    ]
