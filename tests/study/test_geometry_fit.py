"""The geometry fitted to the paper's numbers: the preset is the fit's result, it fits
better than the default, and every residual reported is the model's own value."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vgc_core import GEOMETRY_PRESETS, Geometry
from vgc_core.kinematics import tip_position
from vgc_core.sensitivity import velocity_sensitivity
from vgc_study import geometry_fit as gf

PI = math.pi
PRESET = GEOMETRY_PRESETS["paper-fit"]

# The paper's numbers, typed in again from its text (Sec. 3.2, 3.3.2, 3.3.3), so that a
# changed target list cannot pass silently: (config, direction or tip axis, value).
PAPER_TIPS = {
    (0.0, -PI / 64, 0.0, PI / 60): (-0.0632, 0.8665),
    (0.0, -PI / 64, 0.0, PI / 64): (-0.0406, 0.8669),
    (0.0, -PI / 24, 0.0, PI / 12): (-0.1068, 0.8496),
}
PAPER_LAMBDAS = [
    ((0.0, -PI / 64, 0.0, PI / 60), "x", 16.7055),
    ((0.0, -PI / 64, 0.0, PI / 64), "x", 72.5550),
    ((0.0, -PI / 24, 0.0, PI / 12), "x", 71.5481),
    ((0.0, -PI / 24, 0.0, PI / 12), "y", 190.7764),
]


def _targets_used(fit: str) -> list[gf.Target]:
    return [t for t in gf.TARGETS if gf.FITS[fit](t)]


def test_the_targets_are_the_papers_numbers():
    tips = {(t.config, t.axis): t.paper for t in gf.TARGETS if t.kind == "tip"}
    assert len(tips) == 6
    for config, (x, z) in PAPER_TIPS.items():
        assert tips[(config, 0)] == x and tips[(config, 2)] == z
    lambdas = [(t.config, t.direction, t.paper) for t in gf.TARGETS if t.kind == "lambda"]
    assert lambdas == PAPER_LAMBDAS
    bounds = sorted((t.kind, t.direction, t.paper) for t in gf.TARGETS if t.kind.startswith("at"))
    assert bounds == [("at_least", "x", 120.0), ("at_least", "y", 120.0), ("at_most", "z", 40.0)]
    assert all(t.config == (0.0, 0.0, 0.0, 0.0) for t in gf.TARGETS if t.kind.startswith("at"))


def test_every_residual_is_the_direct_model_evaluation():
    for g in (Geometry(), PRESET):
        res = dict(zip([t.name for t in gf.TARGETS], gf.residuals(g), strict=True))
        for config, (x, z) in PAPER_TIPS.items():
            tip = tip_position(g, config)
            point = [t.point for t in gf.TARGETS if t.config == config][0]
            assert res[f"Point {point} tip x"] == pytest.approx(1000 * (tip[0] - x), abs=1e-9)
            assert res[f"Point {point} tip z"] == pytest.approx(1000 * (tip[2] - z), abs=1e-9)
        for (config, d, paper), t in zip(
            PAPER_LAMBDAS, [t for t in gf.TARGETS if t.kind == "lambda"], strict=True
        ):
            lam = velocity_sensitivity(g, config, d).norm
            assert res[t.name] == pytest.approx(math.log(lam / paper), abs=1e-12)
        top = {d: velocity_sensitivity(g, [0, 0, 0, 0], d).norm for d in "xyz"}
        assert res["top centre |Λ| along X"] == pytest.approx(max(0, math.log(120 / top["x"])))
        assert res["top centre |Λ| along Y"] == pytest.approx(max(0, math.log(120 / top["y"])))
        assert top["z"] == 0.0 and res["top centre |Λ| along Z"] == 0.0


def test_the_preset_is_what_the_fit_returns():
    assert PRESET.total_length_m == pytest.approx(gf.TOTAL_LENGTH_M, abs=1e-12)
    again = gf.fit_platforms(PRESET.platforms_per_module, gf.PRESET_FIT, start=PRESET)
    g = again.geometry
    assert g.platforms_per_module == PRESET.platforms_per_module
    assert g.module_lengths_m[0] == pytest.approx(PRESET.module_lengths_m[0], abs=2e-7)
    assert g.rod_radius_m == pytest.approx(PRESET.rod_radius_m, rel=1e-6)
    assert again.cost == pytest.approx(gf.cost(PRESET, _targets_used(gf.PRESET_FIT)), rel=1e-6)
    assert not again.at_bound
    # without the 19 mm bound the optimum is the same: the bound is not what holds it
    free = gf.fit_platforms(
        3, gf.PRESET_FIT, rod_radius_bounds_m=gf.ROD_RADIUS_FREE_M, start=PRESET
    )
    assert free.geometry.rod_radius_m == pytest.approx(PRESET.rod_radius_m, rel=1e-5)


def test_three_platforms_fit_best_and_a_cold_start_finds_the_preset():
    results = gf.scan(gf.PRESET_FIT)
    costs = {r.geometry.platforms_per_module: r.cost for r in results}
    assert min(costs, key=costs.get) == PRESET.platforms_per_module == 3
    best = min(results, key=lambda r: r.cost).geometry
    assert best.module_lengths_m[0] == pytest.approx(PRESET.module_lengths_m[0], abs=1e-6)
    assert best.rod_radius_m == pytest.approx(PRESET.rod_radius_m, rel=1e-5)


def test_the_fit_is_better_than_the_default_and_brings_lambda_into_the_papers_range():
    used = _targets_used(gf.PRESET_FIT)
    assert gf.cost(PRESET, used) < 0.7 * gf.cost(Geometry(), used)
    lam = [t for t in used if t.kind != "tip"]
    assert gf.cost(PRESET, lam) < 0.05 * gf.cost(Geometry(), lam)
    values = [gf.model_value(PRESET, t) for t in gf.TARGETS if t.kind == "lambda"]
    assert min(values) > 10 and max(values) < 200
    # Point 2 stays out of reach: its tip is within a few mm of Point 1's in every fit
    for r in gf.scan("all", (2, 3, 4)):
        assert gf.point_gap_mm(r.geometry) < 5.0


def test_the_rod_phases_do_not_matter():
    assert gf.phase_spread(PRESET, steps=4) < 1e-3


def test_the_report_prints_the_model_values():
    text = gf.report()
    table = text.split("### Each published number")[1].split("### Platform-count scan")[0]
    rows = [line for line in table.splitlines() if line.startswith(("| Point", "| top"))]
    assert len(rows) == len(gf.TARGETS)
    preset_res = gf.residuals(PRESET)
    default_res = gf.residuals(Geometry())
    for row, r_pre, r_def in zip(rows, preset_res, default_res, strict=True):
        cells = [c.strip() for c in row.strip("|").split(" | ")]
        assert float(cells[3]) == pytest.approx(r_def, abs=6e-4)
        assert float(cells[7].split()[0]) == pytest.approx(r_pre, abs=6e-4)
    assert np.isfinite(preset_res).all()
    # docs/model.md quotes the tables as printed (a drift test: rerun the module if not)
    doc = (Path(__file__).parents[2] / "docs" / "model.md").read_text(encoding="utf-8")
    tables = [line for line in text.splitlines() if line.startswith("| ")]
    missing = [line for line in tables if line not in doc]
    assert not missing, "rerun `python -m vgc_study.geometry_fit` and update docs/model.md"


def test_the_rescaled_plant_makes_pid_on_the_fit_what_it_is_on_the_default_arm():
    # K_m x (r0/r)^2 and f_max x r0/r give each joint the same torque per radian of
    # error, so PID (fixed gains) tracks as on the default geometry; the default plant
    # cannot hold the 2.2 mm rod circle's forces (measured on this 2 s circle: S ratio
    # 0.978; default plant 98% of steps at the force limit, RMS 57 mm against 4.6 mm)
    from vgc_core import DirectDrive

    on_default = gf.paper_gain_trial(Geometry(), DirectDrive(), "circle", "pid", 2.0)
    rescaled = gf.paper_gain_trial(PRESET, gf.rescaled_plant(PRESET), "circle", "pid", 2.0)
    plain = gf.paper_gain_trial(PRESET, DirectDrive(), "circle", "pid", 2.0)
    assert rescaled.mean_S / on_default.mean_S == pytest.approx(1.0, abs=0.1)
    assert rescaled.rms_error_m == pytest.approx(on_default.rms_error_m, rel=0.1)
    assert plain.saturated > 0.5 and plain.rms_error_m > 5 * rescaled.rms_error_m
    assert rescaled.lambda_mean > 5 * on_default.lambda_mean
