"""The gain tuner: the search finds known optima, spends exactly its budget, and both
controllers get the same budget and search."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from vgc_core.tuning import cem_minimize, tune, tune_both

LO, HI = np.full(3, -3.0), np.full(3, 3.0)
OPT = np.array([1.2, -0.7, 2.1])


def quadratic(xs: np.ndarray) -> np.ndarray:
    return np.sum((xs - OPT) ** 2, axis=1)


def test_the_search_finds_the_optimum_of_a_toy_problem():
    """A stochastic search, so judged over seeds: with 400 evaluations nearly every run
    lands within 0.05 of the optimum (measured: 99 of 100 seeds below S = 0.005)."""
    runs = [cem_minimize(quadratic, LO, HI, 400, seed=seed) for seed in range(10)]
    errors = [float(np.abs(r.x - OPT).max()) for r in runs]
    assert sum(e < 0.05 for e in errors) >= 9 and float(np.median(errors)) < 0.02
    for r in runs:
        assert r.history == sorted(r.history, reverse=True)  # best-so-far never worsens


def test_infeasible_points_are_avoided_and_the_constrained_optimum_found():
    def constrained(xs: np.ndarray) -> np.ndarray:
        v = quadratic(xs)
        return np.where(xs[:, 0] > 0.5, np.inf, v)  # the optimum's x0 = 1.2 is out of bounds

    runs = [cem_minimize(constrained, LO, HI, 600, seed=seed) for seed in range(10)]
    assert all(r.x[0] <= 0.5 and np.isfinite(r.value) for r in runs)
    near = [abs(r.x[0] - 0.5) < 0.1 and np.abs(r.x[1:] - OPT[1:]).max() < 0.1 for r in runs]
    assert sum(near) >= 8


def test_exactly_the_budget_is_spent_and_a_seed_repeats_the_search():
    rows = []

    def counting(xs: np.ndarray) -> np.ndarray:
        rows.append(len(xs))
        return quadratic(xs)

    a = cem_minimize(counting, LO, HI, 37, population=16, seed=5)
    assert sum(rows) == 37 == a.evaluations and rows == [16, 16, 5]
    b = cem_minimize(quadratic, LO, HI, 37, population=16, seed=5)
    assert np.array_equal(a.x, b.x) and a.value == b.value


def test_pid_and_vg_get_the_same_budget_and_never_end_worse_than_the_papers_gains():
    results = tune_both("circle", 24, duration_s=1.0, seed=3)
    assert {r.evaluations for r in results.values()} == {24}
    for r in results.values():
        assert r.budget == 24 and r.mean_S is not None and r.start_mean_S is not None
        assert r.mean_S <= r.start_mean_S  # the paper's gains are the first candidate
        assert set(r.gains) == ({"kp", "ki", "kd"} if r.controller == "pid" else {"k1", "ki", "k2"})


def test_gains_that_end_at_the_edge_of_the_range_are_flagged():
    from vgc_core.tuning import SPAN_DECADES
    from vgc_core.tuning import tune as tune_

    r = tune_("circle", "pid", 48, duration_s=1.0)
    for name in r.at_bounds:
        ratio = np.log10(r.gains[name] / r.start_gains[name])
        assert abs(abs(ratio) - SPAN_DECADES) < 0.03 * 2 * SPAN_DECADES
    for name in set(r.gains) - set(r.at_bounds):
        assert abs(np.log10(r.gains[name] / r.start_gains[name])) < SPAN_DECADES * 0.99


def test_a_tracking_error_bound_is_respected():
    loose = tune("circle", "pid", 16, duration_s=1.0)
    bound = loose.rms_error_m * 0.8
    bounded = tune("circle", "pid", 16, duration_s=1.0, max_rms_error_m=bound)
    assert bounded.mean_S is None or bounded.rms_error_m <= bound
    impossible = tune("circle", "pid", 16, duration_s=1.0, max_rms_error_m=1e-12)
    assert impossible.mean_S is None and impossible.evaluations == 16
    with pytest.raises(ValueError, match="max_rms_error_m"):
        tune("circle", "pid", 16, max_rms_error_m=-1.0)


def test_vgc_tune_prints_both_results_as_json():
    out = subprocess.run(
        [sys.executable, "-m", "vgc_cli", "tune", "--path", "line", "--budget", "16",
         "--duration", "1", "--json"], capture_output=True, text=True, check=True,
    )  # fmt: skip
    d = json.loads(out.stdout)
    assert set(d) == {"pid", "vg"} and d["pid"]["evaluations"] == d["vg"]["evaluations"] == 16
    assert "16/16 trials" in out.stderr
    bad = subprocess.run([sys.executable, "-m", "vgc_cli", "tune", "--budget", "1"],
                         capture_output=True, text=True)  # fmt: skip
    assert bad.returncode == 2 and "budget" in bad.stderr


def test_tune_uses_the_given_servo_settings_for_every_gain_set():
    from vgc_core import DirectDrive, ServoSettings

    plant = DirectDrive(tip_noise_m=1e-3)
    enc = tune("line", "pid", 2, duration_s=5.0, plant=plant, seed=0)
    task = tune("line", "pid", 2, duration_s=5.0, plant=plant, seed=0,
                servo=ServoSettings(error_source="task"))  # fmt: skip
    # the noisy tip reaches the servo only through the task error source
    assert task.start_mean_S is not None and enc.start_mean_S is not None
    assert task.start_mean_S > 10 * enc.start_mean_S
