"""A geometry fitted by least squares to the paper's published numbers (issue 13).

The paper quotes three tip positions with their configurations (Sec. 3.3.2, 3.3.3),
four values of |Lambda| (Sec. 3.3.2, 3.3.3) and two inequalities at the top centre of
the workspace, the straight arm (Sec. 3.2). This module fits the unknown geometry to
them and reports every residual; nothing is tuned to print the paper's numbers.

What is fitted and what is fixed:

* ``platforms_per_module`` n: an integer, scanned (``PLATFORM_SCAN``); the continuous
  parameters are fitted for each n and the n of lowest cost is kept.
* The total arm length is the paper's 870 mm (Sec. 5.1) and the tip offset is 0, as in
  the default geometry; the split between the modules is fitted (module 1's length
  l1, module 2's is 0.870 - l1), and a platform's strut height follows as l_i / n.
* ``rod_radius_m`` r: fitted, bounded by the 19 mm outer radius (Sec. 5.1: 38 mm
  diameter); the fit is repeated without that bound (``Geometry``'s own limits only).
* The rod phases are kept at the default: with three rods 120 deg apart |Lambda| does
  not depend on them (``phase_spread`` measures it) and the tips never do, so the
  paper's numbers cannot determine them.

Residuals (all dimensionless): a tip coordinate's error in mm (1 mm = 1 unit; the
quoted configurations have alpha = 0, so y is 0 in the paper and in the model and is
left out), ln(model / paper) for each |Lambda| (16.7 and 72.6 weigh alike), and for an
inequality the hinge max(0, ln(bound / model)) for ">=" and max(0, ln(model / bound))
for "<=" (0 when it holds). The cost is the sum of their squares.

Point 2 is inconsistent with Point 1: the two configurations differ by 0.0033 rad in
beta2, which moves the tip 0.7 to 13 mm in the geometries of the scan, yet the paper's
tips are 22.6 mm apart (and its |Lambda| 4.3x). So two fits are reported: one with
every number (``fit="all"``), and one that leaves Point 2's tip and |Lambda| out of
the cost (``fit="without-point-2"``, the preset) while still reporting their residuals.

``comparison_report`` runs the paper's gains, PID against VG, on the default paths on
the default geometry and on the preset (with the default plant and with the plant
rescaled to the preset's rod radius, ``rescaled_plant``).

``PYTHONPATH=. python -m vgc_study.geometry_fit`` prints the tables of
docs/model.md ("Geometry fitted to the paper's numbers"); ``GEOMETRY_PRESETS`` in
``vgc_core.geometry`` holds the result as literals.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from vgc_core import Controller, ControlLoop, DirectDrive, Simulator, plan_trial
from vgc_core.backends.base import SampleBlock
from vgc_core.defaults import DEFAULT_DURATION_S, paper_gains
from vgc_core.geometry import GEOMETRY_PRESETS, Geometry
from vgc_core.kinematics import tip_position
from vgc_core.paths import default_path
from vgc_core.sensitivity import velocity_sensitivity

from .contract import md_table, num, sci

__all__ = [
    "Target",
    "TARGETS",
    "FITS",
    "PRESET_FIT",
    "FitResult",
    "PLATFORM_SCAN",
    "TOTAL_LENGTH_M",
    "ROD_RADIUS_BOUNDS_M",
    "ROD_RADIUS_FREE_M",
    "model_value",
    "residual",
    "residuals",
    "cost",
    "geometry_from",
    "fit_platforms",
    "fit_geometry",
    "scan",
    "phase_spread",
    "point_gap_mm",
    "report",
    "rescaled_plant",
    "paper_gain_trial",
    "comparison_report",
    "main",
]

PI = math.pi
TOTAL_LENGTH_M = 0.870
"""Total arm length (Sec. 5.1), held fixed: the module lengths add up to it."""
ROD_RADIUS_BOUNDS_M = (1e-4, 0.019)
"""Rod-circle radius bounds of the fit: Geometry's lower limit, the 19 mm outer radius."""
ROD_RADIUS_FREE_M = (1e-4, 0.5)
"""Rod-circle radius bounds without the physical limit (Geometry's own range)."""
MODULE1_BOUNDS_M = (0.05, TOTAL_LENGTH_M - 0.05)
"""Module 1's length may take any split leaving each module at least 5 cm."""
PLATFORM_SCAN = tuple(range(2, 13))
"""Platforms per module scanned (n = 1 with no tip offset is not a valid Geometry: its
module-2 angles move nothing)."""
MODULE1_STARTS_M = (0.435, 0.30, 0.57)
"""Starting values of module 1's length (the cost is not convex in it)."""

POINT_1 = (0.0, -PI / 64, 0.0, PI / 60)
POINT_2 = (0.0, -PI / 64, 0.0, PI / 64)
POINT_A = (0.0, -PI / 24, 0.0, PI / 12)
TOP_CENTRE = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Target:
    """One published number and how the model's counterpart is computed."""

    name: str
    where: str
    """Where the paper gives it."""
    kind: str
    """'tip' (a coordinate, m), 'lambda' (|Lambda|), 'at_least' or 'at_most' (bounds)."""
    config: tuple[float, float, float, float]
    paper: float
    axis: int = 0
    """Tip coordinate (0 = x, 2 = z) for 'tip'."""
    direction: str = "x"
    """Moving direction for |Lambda|."""
    point: str = ""
    """Which quoted point it belongs to ('1', '2', 'A', 'top')."""


TARGETS: tuple[Target, ...] = (
    Target("Point 1 tip x", "3.3.2", "tip", POINT_1, -0.0632, axis=0, point="1"),
    Target("Point 1 tip z", "3.3.2", "tip", POINT_1, 0.8665, axis=2, point="1"),
    Target("Point 2 tip x", "3.3.2", "tip", POINT_2, -0.0406, axis=0, point="2"),
    Target("Point 2 tip z", "3.3.2", "tip", POINT_2, 0.8669, axis=2, point="2"),
    Target("Point A tip x", "3.3.3", "tip", POINT_A, -0.1068, axis=0, point="A"),
    Target("Point A tip z", "3.3.3", "tip", POINT_A, 0.8496, axis=2, point="A"),
    Target("Point 1 |Λ| along X", "3.3.2", "lambda", POINT_1, 16.7055, point="1"),
    Target("Point 2 |Λ| along X", "3.3.2", "lambda", POINT_2, 72.5550, point="2"),
    Target("Point A |Λ| along X", "3.3.3", "lambda", POINT_A, 71.5481, point="A"),
    Target(
        "Point A |Λ| along Y", "3.3.3", "lambda", POINT_A, 190.7764, direction="y", point="A"
    ),  # fmt: skip
    Target("top centre |Λ| along X", "3.2", "at_least", TOP_CENTRE, 120.0, point="top"),
    Target(
        "top centre |Λ| along Y", "3.2", "at_least", TOP_CENTRE, 120.0, direction="y", point="top"
    ),  # fmt: skip
    Target(
        "top centre |Λ| along Z", "3.2", "at_most", TOP_CENTRE, 40.0, direction="z", point="top"
    ),  # fmt: skip
)
"""Every number the fit uses, with the paper's precision (Sec. 3.3 gives |Lambda| to
four decimals)."""

FITS: dict[str, Callable[[Target], bool]] = {
    "all": lambda t: True,
    "without-point-2": lambda t: t.point != "2",
}
"""Which targets enter each fit's cost (all of them are always reported)."""
PRESET_FIT = "without-point-2"
"""The fit ``GEOMETRY_PRESETS["paper-fit"]`` holds: with Point 2 in, the fit moves
module 1 to 661 mm and Point 1's tip 11 mm off to split Point 2's tip gap."""


def model_value(geometry: Geometry, target: Target) -> float:
    """The model's counterpart of ``target``: a tip coordinate (m) or |Lambda|."""
    if target.kind == "tip":
        return float(tip_position(geometry, target.config)[target.axis])
    return velocity_sensitivity(geometry, target.config, target.direction).norm


def residual(target: Target, value: float) -> float:
    """The weighted residual of the model's ``value`` for ``target`` (see the module doc)."""
    if target.kind == "tip":
        return 1000.0 * (value - target.paper)
    if target.kind == "lambda":
        return math.log(value / target.paper) if value > 0 else -math.inf
    if target.kind == "at_least":
        return max(0.0, math.log(target.paper / value)) if value > 0 else math.inf
    if target.kind == "at_most":
        return max(0.0, math.log(value / target.paper)) if value > 0 else 0.0
    raise ValueError(f"unknown target kind {target.kind!r}")


def residuals(geometry: Geometry, targets: Sequence[Target] = TARGETS) -> np.ndarray:
    """The residual of every target for ``geometry``."""
    return np.array([residual(t, model_value(geometry, t)) for t in targets])


def cost(geometry: Geometry, targets: Sequence[Target] = TARGETS) -> float:
    """Sum of squared residuals."""
    r = residuals(geometry, targets)
    return float(r @ r)


def geometry_from(
    n: int, module1_m: float, rod_radius_m: float, base: Geometry | None = None
) -> Geometry:
    """The geometry with n platforms, module 1 of ``module1_m`` (module 2 the rest of
    ``TOTAL_LENGTH_M``) and rod radius ``rod_radius_m``; other fields from ``base``."""
    return replace(
        base or Geometry(), platforms_per_module=n, rod_radius_m=float(rod_radius_m),
        module_lengths_m=(float(module1_m), float(TOTAL_LENGTH_M - module1_m)),
    )  # fmt: skip


@dataclass(frozen=True)
class FitResult:
    """The least-squares fit for one platform count and one choice of targets."""

    fit: str
    """Key of ``FITS``."""
    geometry: Geometry
    cost: float
    """Cost over the fit's own targets."""
    cost_all: float
    """Cost over every target (comparable between fits and with the default)."""
    rod_radius_bounds_m: tuple[float, float]
    at_bound: bool
    """True when the fitted rod radius sits on one of its bounds."""
    iterations: int


def _least_squares(
    fun: Callable[[np.ndarray], np.ndarray],
    p0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    max_iter: int = 200,
) -> tuple[np.ndarray, float, int]:
    """Levenberg-Marquardt with box bounds by projection and central-difference
    Jacobians (scipy is not a dependency). Returns (p, cost, iterations)."""
    p = np.clip(np.asarray(p0, float), lo, hi)
    r = fun(p)
    c = float(r @ r)
    damping = 1e-3
    iterations = 0
    while iterations < max_iter:
        iterations += 1
        jac = np.empty((r.size, p.size))
        for i in range(p.size):
            h = 1e-6 * max(1.0, abs(p[i]))
            up, dn = p.copy(), p.copy()
            up[i] = min(p[i] + h, hi[i])
            dn[i] = max(p[i] - h, lo[i])
            jac[:, i] = (fun(up) - fun(dn)) / (up[i] - dn[i])
        a = jac.T @ jac
        g = jac.T @ r
        improved = False
        while damping < 1e12:
            step = np.linalg.solve(a + damping * np.diag(np.diag(a) + 1e-12), -g)
            trial = np.clip(p + step, lo, hi)
            rt = fun(trial)
            ct = float(rt @ rt)
            if ct < c:
                improved = True
                gain = c - ct
                p, r, c = trial, rt, ct
                damping = max(damping / 3.0, 1e-9)
                break
            damping *= 4.0
        if not improved or gain <= 1e-12 * max(c, 1e-30):
            break
    return p, c, iterations


def fit_platforms(
    n: int,
    fit: str = "all",
    *,
    rod_radius_bounds_m: tuple[float, float] = ROD_RADIUS_BOUNDS_M,
    start: Geometry | None = None,
) -> FitResult:
    """Fit module 1's length and the rod radius for ``n`` platforms per module.

    Starts from ``start`` (its split and rod radius) if given, else from each of
    ``MODULE1_STARTS_M`` with a 15 mm radius, and keeps the lowest cost. Parameters are
    l1 (m) and ln r."""
    use = [t for t in TARGETS if FITS[fit](t)]
    lo = np.array([MODULE1_BOUNDS_M[0], math.log(rod_radius_bounds_m[0])])
    hi = np.array([MODULE1_BOUNDS_M[1], math.log(rod_radius_bounds_m[1])])

    def fun(p: np.ndarray) -> np.ndarray:
        return residuals(geometry_from(n, p[0], math.exp(p[1]), start), use)

    if start is not None:
        starts = [(start.module_lengths_m[0], start.rod_radius_m)]
    else:
        starts = [(l1, 0.015) for l1 in MODULE1_STARTS_M]
    best: tuple[np.ndarray, float, int] | None = None
    for l1, r in starts:
        out = _least_squares(fun, np.array([l1, math.log(r)]), lo, hi)
        if best is None or out[1] < best[1]:
            best = out
    assert best is not None
    p, c, iterations = best
    geometry = geometry_from(n, p[0], math.exp(p[1]), start)
    at_bound = bool(np.isclose(p[1], lo[1], atol=1e-9) or np.isclose(p[1], hi[1], atol=1e-9))
    return FitResult(fit, geometry, c, cost(geometry), rod_radius_bounds_m, at_bound, iterations)


def scan(
    fit: str = "all",
    platforms: Iterable[int] = PLATFORM_SCAN,
    *,
    rod_radius_bounds_m: tuple[float, float] = ROD_RADIUS_BOUNDS_M,
) -> list[FitResult]:
    """``fit_platforms`` for every platform count in ``platforms``."""
    return [fit_platforms(n, fit, rod_radius_bounds_m=rod_radius_bounds_m) for n in platforms]


def fit_geometry(
    fit: str = PRESET_FIT,
    platforms: Iterable[int] = PLATFORM_SCAN,
    *,
    rod_radius_bounds_m: tuple[float, float] = ROD_RADIUS_BOUNDS_M,
) -> FitResult:
    """The best fit over the platform counts: the integer scan, then the continuous fit."""
    results = scan(fit, platforms, rod_radius_bounds_m=rod_radius_bounds_m)
    return min(results, key=lambda r: r.cost)


def phase_spread(geometry: Geometry, steps: int = 7) -> float:
    """Largest relative spread of each sensitivity target's |Lambda| over a grid of
    module-1 and module-2 rod phases (0 .. 120 deg each): how little they matter."""
    phases = np.linspace(0.0, 2.0 * PI / 3.0, steps)
    worst = 0.0
    for t in TARGETS:
        if t.kind == "tip" or t.direction == "z":
            continue
        values = [
            model_value(
                replace(geometry, module1_rod_phase_rad=float(a), module2_rod_phase_rad=float(b)), t
            )  # fmt: skip
            for a in phases
            for b in phases
        ]
        worst = max(worst, (max(values) - min(values)) / max(values))
    return worst


def point_gap_mm(geometry: Geometry) -> float:
    """Distance between the model's tips at Point 1 and Point 2, mm (paper: 22.6)."""
    return 1000.0 * float(np.linalg.norm(tip_position(geometry, POINT_1)
                                         - tip_position(geometry, POINT_2)))  # fmt: skip


def _value_text(target: Target, value: float) -> str:
    if target.kind == "tip":
        return f"{1000.0 * value:.1f} mm"
    return f"{value:.2f}"


def _paper_text(target: Target) -> str:
    if target.kind == "tip":
        return f"{1000.0 * target.paper:.1f} mm"
    if target.kind == "lambda":
        return f"{target.paper:.4f}"
    sign = {"at_least": "≥ ", "at_most": "≤ "}[target.kind]
    return f"{sign}{target.paper:g}"


def _params_row(label: str, g: Geometry) -> list[str]:
    l1, l2 = g.module_lengths_m
    costs = [num(cost(g, [t for t in TARGETS if FITS[name](t)]), 4) for name in FITS]
    return [
        label, str(g.platforms_per_module), f"{1000 * l1:.1f} + {1000 * l2:.1f}",
        f"{1000 * g.strut_height_m(0):.1f} / {1000 * g.strut_height_m(1):.1f}",
        f"{1000 * g.rod_radius_m:.3f}", *costs,
    ]  # fmt: skip


def report() -> str:
    """The fit's tables, as ``main`` prints them before the comparison (about 4 s)."""
    default = Geometry()
    fits = {name: scan(name) for name in FITS}
    best = {name: min(results, key=lambda r: r.cost) for name, results in fits.items()}
    free = {name: fit_platforms(best[name].geometry.platforms_per_module, name,
                                rod_radius_bounds_m=ROD_RADIUS_FREE_M,
                                start=best[name].geometry) for name in FITS}  # fmt: skip
    preset = GEOMETRY_PRESETS["paper-fit"]
    out = ["### Parameters\n\n"]
    rows = [_params_row("default", default)]
    for name in FITS:
        rows.append(_params_row(f"fit: {name}", best[name].geometry))
    rows.append(_params_row("preset `paper-fit`", preset))
    out.append(md_table(["geometry", "n", "modules (mm)", "strut h (mm)", "rod radius (mm)",
                         *(f"cost: {name}" for name in FITS)], rows))  # fmt: skip
    out.append(
        "\nTotal length held at 870 mm, tip offset 0, rod phases as the default (0 and "
        "60 deg). Cost = sum of squared residuals over all 13 numbers (`all`) or over the "
        "11 without Point 2 (`without-point-2`). Without the 19 mm bound on the rod "
        "radius: "
        + "; ".join(
            f"{name}: r = {1000 * free[name].geometry.rod_radius_m:.3f} mm, cost "
            f"{num(free[name].cost, 4)} (the bound is "
            f"{'active' if best[name].at_bound else 'inactive'})"
            for name in FITS
        )
        + ".\n"
    )
    out.append("\n### Each published number\n\n")
    geoms = [("default", default)] + [(f"fit: {name}", best[name].geometry) for name in FITS]
    headers = ["number (paper Sec.)", "paper"]
    for label, _ in geoms:
        headers += [label, "residual"]
    rows = []
    for t in TARGETS:
        row = [f"{t.name} ({t.where})", _paper_text(t)]
        for label, g in geoms:
            v = model_value(g, t)
            used = label == "default" or FITS[label.removeprefix("fit: ")](t)
            res = f"{residual(t, v):+.3f}" + ("" if used else " (not fitted)")
            row += [_value_text(t, v), res]
        rows.append(row)
    out.append(md_table(headers, rows))
    out.append(
        "\nResiduals: tip coordinates in mm; |Λ| as ln(model/paper); bounds as hinges "
        "(0 when met).\n"
    )
    out.append("\n### Platform-count scan\n\n")
    rows = []
    for i, n in enumerate(PLATFORM_SCAN):
        row = [str(n)]
        for name in FITS:
            r = fits[name][i]
            row += [num(r.cost, 4), f"{1000 * r.geometry.module_lengths_m[0]:.1f}",
                    f"{1000 * r.geometry.rod_radius_m:.3f}",
                    f"{point_gap_mm(r.geometry):.2f}"]  # fmt: skip
        rows.append(row)
    headers = ["n"]
    for name in FITS:
        headers += [f"{name}: cost", "l1 (mm)", "r (mm)", "Point 1-2 gap (mm)"]
    out.append(md_table(headers, rows))
    out.append(
        f"\nThe paper's Point 1 and Point 2 tips are 22.6 mm apart. The largest spread of "
        f"|Λ| over rod phases 0..120 deg (both modules, 7 x 7 grid) at the "
        f"`without-point-2` fit is {100 * phase_spread(best['without-point-2'].geometry):.2g}% "
        f"of its value.\n"
    )
    return "".join(out)


COMPARISON_PATHS = ("line", "circle", "spiral")


def rescaled_plant(geometry: Geometry, reference: Geometry | None = None) -> DirectDrive:
    """The default direct drive carried over to ``geometry``'s rod radius so that every
    joint sees what it sees on ``reference`` (default: the default geometry).

    A rod's length change is about r times a joint angle, so a force f gives a torque of
    about r f and an error of dl a voltage kp r dtheta: with K_m x (r0/r)^2 and f_max x
    r0/r the servo exerts the same torque per radian of error, per volt and at its limit.
    Derived, not fitted; the plant's own defaults were chosen for r0 = 15 mm."""
    ref = reference or Geometry()
    base = DirectDrive()
    k = ref.rod_radius_m / geometry.rod_radius_m
    return DirectDrive(force_per_volt=base.force_per_volt * k * k,
                       force_limit_n=base.force_limit_n * k)  # fmt: skip


@dataclass(frozen=True)
class TrialSummary:
    """One paper-gain trial on one geometry and plant."""

    path: str
    controller: str
    status: str
    mean_S: float | None
    mean_S_osc: float | None
    kp_mean: float | None
    kd_mean: float | None
    lambda_mean: float | None
    rms_error_m: float | None
    saturated: float
    """Fraction of control steps in which some rod's force was at the drive's limit."""


def paper_gain_trial(geometry: Geometry, plant: DirectDrive, path: str, controller: str,
                     duration_s: float | None = None) -> TrialSummary:  # fmt: skip
    """The default ``path`` with the paper's gains for ``controller`` on ``geometry``."""
    duration = DEFAULT_DURATION_S[path] if duration_s is None else duration_s
    sim = Simulator(geometry=geometry, plant=plant)
    plan = plan_trial(geometry, default_path(path), 1000.0, duration)
    loop = ControlLoop(sim, Controller(paper_gains(path, controller)), plan)
    counts = [0, 0]

    def count(block: SampleBlock) -> None:
        force = np.abs(block.voltage) * plant.force_per_volt
        counts[0] += int(np.any(force >= 0.999 * plant.force_limit_n, axis=1).sum())
        counts[1] += len(block)

    loop.subscribe(count)
    r = loop.run()
    return TrialSummary(
        path, controller, r.status, r.mean_S, r.mean_S_osc,
        r.kp.mean if r.kp else None, r.kd.mean if r.kd else None,
        r.lambda_norm.mean if r.lambda_norm else None, r.rms_error_m,
        counts[0] / max(counts[1], 1),
    )  # fmt: skip


def comparison_report(paths: Sequence[str] = COMPARISON_PATHS,
                      duration_s: float | None = None) -> str:  # fmt: skip
    """PID vs VG with the paper's gains on the default geometry and on ``paper-fit``
    (with the default plant, and with the plant rescaled to its rod radius)."""
    fit = GEOMETRY_PRESETS["paper-fit"]
    cases = [
        ("default", Geometry(), DirectDrive()),
        ("paper-fit, default plant", fit, DirectDrive()),
        ("paper-fit, rescaled plant", fit, rescaled_plant(fit)),
    ]
    rows = []
    for label, geometry, plant in cases:
        for path in paths:
            trials = {c: paper_gain_trial(geometry, plant, path, c, duration_s)
                      for c in ("pid", "vg")}  # fmt: skip
            pid, vg = trials["pid"], trials["vg"]
            ratio = (vg.mean_S / pid.mean_S) if pid.mean_S and vg.mean_S else None
            for t in (pid, vg):
                rows.append([
                    label, path, t.controller, t.status, sci(t.mean_S), sci(t.mean_S_osc),
                    num(t.kp_mean, 4), num(t.kd_mean, 3), num(t.lambda_mean, 4),
                    num(None if t.rms_error_m is None else 1000 * t.rms_error_m, 3),
                    f"{100 * t.saturated:.0f}%",
                    num(ratio, 3) if t.controller == "vg" else "",
                ])  # fmt: skip
    k = GEOMETRY_PRESETS["default"].rod_radius_m / fit.rod_radius_m
    plant = rescaled_plant(fit)
    head = (
        "### The paper's gains on the fitted geometry\n\n"
        f"Rescaled plant: K_m = {plant.force_per_volt:.4g} N/V, f_max = "
        f"{plant.force_limit_n:.4g} N (the default 1e4 N/V and 500 N times (r0/r)^2 = "
        f"{k * k:.4g} and r0/r = {k:.4g}).\n\n"
    )
    return head + md_table(
        ["geometry", "path", "servo", "status", "mean S (m^2)", "mean S_osc (m^2)", "mean kp",
         "mean kd", "mean |Λ|", "RMS error (mm)", "force at limit", "S VG / S PID"],
        rows,
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    sys.stdout.write(report())
    sys.stdout.write("\n")
    sys.stdout.write(comparison_report())
    return 0


if __name__ == "__main__":  # pragma: no cover - manual use
    raise SystemExit(main())
