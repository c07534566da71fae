"""Experiment 3's fairness rules and its sensor-noise measurement."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vgc_core import Controller, LinePath
from vgc_core.defaults import paper_gains
from vgc_core.tuning import tune
from vgc_study.simulate import run_series
from vgc_study.tracking import MAX_RMS_ERROR_M, StudyError, measured_mean_S, tune_fairly


def test_both_controllers_get_the_same_budget_seeds_and_bound():
    calls = []

    def recording_tuner(path, controller, budget, **kw):
        calls.append((controller, budget, kw["seed"], kw["max_rms_error_m"], kw["span_decades"]))
        return tune(path, controller, budget, **kw)

    out = tune_fairly("line", 1.0, 4, (0, 1), tuner=recording_tuner)
    assert [r.evaluations for r in out["pid"]] == [4, 4] == [r.evaluations for r in out["vg"]]
    assert [r.seed for r in out["pid"]] == [0, 1] == [r.seed for r in out["vg"]]
    pid = [c[1:] for c in calls if c[0] == "pid"]
    vg = [c[1:] for c in calls if c[0] == "vg"]
    assert pid == vg and all(c[2] == MAX_RMS_ERROR_M for c in pid)


def test_an_unequal_budget_is_refused():
    def short_changing_tuner(path, controller, budget, **kw):
        r = tune(path, controller, budget, **kw)
        return dataclasses.replace(r, evaluations=budget - 1) if controller == "vg" else r

    with pytest.raises(StudyError, match="unequal tuning budgets"):
        tune_fairly("line", 1.0, 4, (0,), tuner=short_changing_tuner)


def test_sensor_noise_changes_the_measurement_not_the_run():
    r = run_series(Controller(paper_gains("line", "pid")), LinePath(), 1.0)
    rng = np.random.default_rng(0)
    assert measured_mean_S(r, 0.0, rng) == pytest.approx(r.result.mean_S, rel=1e-9)
    noisy = measured_mean_S(r, 5e-4, rng)
    # white noise of sigma per axis adds about sqrt(3) sigma^2 to S
    assert noisy > r.result.mean_S and noisy > 0.5 * np.sqrt(3) * 5e-4**2


def test_the_in_loop_noise_row_runs_the_task_space_servo_on_a_noisy_tip():
    from vgc_study.tracking import chatter, task_space_run

    gains = paper_gains("line", "pid")
    clean = task_space_run(gains, "line", 0.0, 5.0)
    noisy = task_space_run(gains, "line", 5e-4, 5.0)
    assert noisy.controller.settings.error_source == "task"
    assert clean.result.status == noisy.result.status == "completed"
    # the noise acts in the loop: the TRUE tip moves differently and S rises
    assert not np.allclose(noisy.columns["x_actual"], clean.columns["x_actual"])
    assert noisy.result.mean_S > clean.result.mean_S
    # ... which it could not with the encoder servo, that never reads the tip
    from vgc_core import DirectDrive, Simulator

    enc = run_series(Controller(gains), LinePath(), 1.0,
                     simulator=Simulator(plant=DirectDrive(tip_noise_m=5e-4)))  # fmt: skip
    ref = run_series(Controller(gains), LinePath(), 1.0)
    np.testing.assert_array_equal(enc.columns["x_actual"], ref.columns["x_actual"])
    ch = chatter(noisy)
    assert ch["hf_rms"] > chatter(clean)["hf_rms"] and ch["S_1khz"] > 0


def test_the_wider_range_goes_to_both_controllers():
    seen = []

    def recording_tuner(path, controller, budget, **kw):
        seen.append((controller, kw["span_decades"]))
        return tune(path, controller, budget, **kw)

    tune_fairly("line", 1.0, 2, (0,), span_decades=2.5, tuner=recording_tuner)
    assert seen == [("pid", 2.5), ("vg", 2.5)]


def test_the_chatter_conclusion_names_a_winner_that_chatters_more():
    from types import SimpleNamespace as NS

    from vgc_study.tracking import _chatter_conclusions

    best = {k: {"pid": NS(mean_S=1.0, seed=0, rms_error_m=1e-4),
                "vg": NS(mean_S=2.0, seed=0, rms_error_m=1e-4)}
            for k in ("line", "circle", "spiral")}  # fmt: skip
    chat = {("table2", k, c): {"hf_rms": 1e-6} for k in best for c in ("pid", "vg")}
    chat.update({(k, "pid", 0): {"hf_rms": 3e-6} for k in best})  # PID wins by S ...
    chat.update({(k, "vg", 0): {"hf_rms": 1e-6} for k in best})
    chat[("circle", "pid", 0)] = {"hf_rms": 0.5e-6}  # ... and chatters more except here
    out = _chatter_conclusions(best, chat)
    assert out[-1].startswith("Tuned winners chatter more than the tuned losers on: line, spiral;")
    assert "at least 1% of the RMS error" in out[-1] and "(3% of its RMS" in out[0]
    for k in best:  # the same chatter beside a 1 mm RMS error is too small to matter
        best[k]["pid"].rms_error_m = 1e-3
    assert "too small to change the verdict" in _chatter_conclusions(best, chat)[-1]
    chat.update({(k, "pid", 0): {"hf_rms": 0.5e-6} for k in best})
    assert _chatter_conclusions(best, chat)[-1].startswith("On no path")
