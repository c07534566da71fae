"""Experiments in the core: the order (reproducible, randomised within repeat blocks),
the noise seed per repeat, which conditions are compared, and the summary."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vgc_core import CirclePath, Controller, InvalidParameter, Simulator, run_trial
from vgc_core.defaults import paper_gains
from vgc_core.experiment import (
    Condition,
    Experiment,
    RunRecord,
    repeat_seed,
    scores_of,
    summarize,
)
from vgc_core.plants import TYPICAL_NOISE, DirectDrive, Noise
from vgc_core.spec import TrialSpec


def _conditions() -> tuple[Condition, ...]:
    return tuple(
        Condition(f"{c.upper()} {p}", TrialSpec(path=p, controller=c, duration_s=1.0))
        for p in ("circle", "line") for c in ("pid", "vg")
    )  # fmt: skip


def test_the_randomised_order_is_reproducible_from_the_seed_and_differs_from_the_list():
    exp = Experiment("e", _conditions(), repeats=5, seed=11)
    order = [(r.repeat, r.condition) for r in exp.schedule()]
    assert order == [(r.repeat, r.condition) for r in exp.schedule()]
    assert order == [(r.repeat, r.condition)
                     for r in dataclasses.replace(exp).schedule()]  # fmt: skip
    listed = [(r.repeat, r.condition) for r in
              dataclasses.replace(exp, order="as_listed").schedule()]  # fmt: skip
    assert listed == [(r, c) for r in range(5) for c in range(4)]
    assert order != listed
    other = [(r.repeat, r.condition) for r in dataclasses.replace(exp, seed=12).schedule()]
    assert other != order


def test_each_repeat_block_runs_every_condition_once_and_first_places_vary():
    exp = Experiment("e", _conditions(), repeats=40, seed=3)
    runs = exp.schedule()
    assert [r.index for r in runs] == list(range(160))
    firsts = []
    for r in range(40):
        block = [x.condition for x in runs if x.repeat == r]
        assert sorted(block) == [0, 1, 2, 3]
        assert [x.repeat for x in runs[4 * r : 4 * r + 4]] == [r] * 4  # contiguous
        firsts.append(block[0])
    # No condition is always first: each leads some blocks (1/4 each; P(miss) ~ 1e-5).
    assert set(firsts) == {0, 1, 2, 3}


def test_the_noise_seed_is_shared_within_a_repeat_and_differs_between_repeats():
    exp = Experiment("e", _conditions(), repeats=3, seed=5, noise=TYPICAL_NOISE)
    runs = exp.schedule()
    for r in range(3):
        assert {x.seed for x in runs if x.repeat == r} == {repeat_seed(5, r)}
    assert len({repeat_seed(5, r) for r in range(3)}) == 3
    spec = exp.spec_for(runs[0])
    assert spec.noise == dataclasses.replace(TYPICAL_NOISE, seed=runs[0].seed)
    assert exp.conditions[runs[0].condition].spec.noise is None  # the condition is unchanged
    quiet = Experiment("e", _conditions(), repeats=2)
    assert all(r.seed is None for r in quiet.schedule())
    assert quiet.spec_for(quiet.schedule()[0]).noise is None


def test_conditions_that_differ_only_in_the_controller_are_compared():
    exp = Experiment("e", _conditions())
    assert exp.pairs() == [(0, 1), (2, 3)]
    # Other gains of the same controller do not make a pair; a group decides when given.
    c = (Condition("PID soft", TrialSpec(controller="pid", kp=50.0)),
         Condition("PID stiff", TrialSpec(controller="pid", kp=500.0)),
         Condition("VG", TrialSpec(controller="vg")),
         Condition("VG line", TrialSpec(path="line", controller="vg")))  # fmt: skip
    assert Experiment("e", c).pairs() == [(0, 2), (1, 2)]
    grouped = (Condition("A", TrialSpec(controller="pid"), group="g1"),
               Condition("B", TrialSpec(controller="vg"), group="g2"))  # fmt: skip
    assert Experiment("e", grouped).pairs() == []


@pytest.mark.parametrize("change,field", [
    ({"repeats": 0}, "repeats"), ({"repeats": True}, "repeats"), ({"order": "shuffled"}, "order"),
    ({"seed": -1}, "seed"), ({"name": " "}, "name"), ({"conditions": ()}, "conditions"),
    ({"repeats": 100, "conditions": _conditions() * 0 + tuple(
        Condition(str(i), TrialSpec()) for i in range(21))}, "repeats"),
])  # fmt: skip
def test_bad_experiments_are_refused_naming_the_field(change, field):
    base = {"name": "e", "conditions": _conditions()}
    with pytest.raises(InvalidParameter) as err:
        Experiment(**{**base, **change})
    assert err.value.name == field


def test_duplicate_labels_are_refused():
    c = _conditions()
    with pytest.raises(InvalidParameter, match="labels that differ"):
        Experiment("e", (c[0], dataclasses.replace(c[1], label=c[0].label)))


def _records(exp: Experiment, score) -> list[RunRecord]:
    out = []
    for run in exp.schedule():
        s = score(run)
        out.append(RunRecord(run, "completed", f"t{run.index}", f"r{run.index}.mcap", "ok",
                             {"mean_S": s, "mean_S_osc": s / 10, "rms_error_m": s * 100,
                              "max_error_m": s * 300}))  # fmt: skip
    return out


def test_the_summary_gives_each_condition_its_interval_and_each_pair_a_verdict():
    exp = Experiment("e", _conditions(), repeats=5, seed=1)
    rng = np.random.default_rng(0)
    drift = rng.normal(0, 0.05, 5)
    # VG 30 % lower on the circle, the same on the line (plus noise and a shared drift).
    truth = {0: 1.0, 1: 0.7, 2: 2.0, 3: 2.0}
    noise = {(r.repeat, r.condition): rng.normal(0, 0.01) for r in exp.schedule()}
    recs = _records(exp, lambda r: truth[r.condition] * (1 + drift[r.repeat])
                    + noise[(r.repeat, r.condition)])  # fmt: skip
    summary = summarize(exp, recs)
    assert summary["done"] == summary["runs"] == 20
    circle_pid = summary["conditions"][0]
    values = [r.scores["mean_S"] for r in recs if r.run.condition == 0]
    assert circle_pid["mean_S"]["mean"] == pytest.approx(np.mean(values))
    assert circle_pid["mean_S"]["ci95"][0] < np.mean(values) < circle_pid["mean_S"]["ci95"][1]
    circle, line = summary["comparisons"]
    assert (circle["a_label"], circle["b_label"]) == ("PID circle", "VG circle")
    assert circle["mean_S"]["resolved"] and circle["verdict"].startswith("VG lower: 30 %")
    assert not line["mean_S"]["resolved"]
    assert line["verdict"].startswith("no difference resolved at n = 5")


def test_only_completed_runs_count_and_a_missing_partner_drops_the_pair():
    exp = Experiment("e", _conditions()[:2], repeats=4)
    recs = _records(exp, lambda r: 1.0 + 0.1 * r.repeat + (0.0 if r.condition == 0 else -0.3))
    aborted = next(r for r in recs if r.run.condition == 1 and r.run.repeat == 0)
    aborted.status = "aborted"
    summary = summarize(exp, recs)
    assert summary["conditions"][1]["completed"] == 3
    assert summary["conditions"][1]["mean_S"]["n"] == 3
    assert summary["comparisons"][0]["mean_S"]["n"] == [3, 3]


def test_identical_repeats_are_flagged_not_trusted():
    exp = Experiment("e", _conditions()[:2], repeats=3)
    summary = summarize(exp, _records(exp, lambda r: 1.0 if r.condition == 0 else 0.5))
    assert len(summary["warnings"]) == 2 and "zero width" in summary["warnings"][0]
    noisy = _records(exp, lambda r: 1.0 + 0.01 * r.repeat)
    assert summarize(exp, noisy)["warnings"] == []


def test_a_record_survives_its_round_trip():
    exp = Experiment("e", _conditions(), noise=TYPICAL_NOISE)
    rec = _records(exp, lambda r: 1.0)[3]
    assert RunRecord.from_dict(rec.to_dict()) == rec


def test_a_trial_s_noise_replaces_the_plant_s_and_its_seed_makes_repeats_differ():
    noise = Noise(disturbance_n=2.0, tip_noise_m=1e-4)
    plant = DirectDrive(force_limit_n=400.0, disturbance_n=5.0)
    applied = noise.applied_to(plant)
    assert (applied.force_limit_n, applied.disturbance_n, applied.tip_noise_m) == (400.0, 2.0, 1e-4)
    with pytest.raises(InvalidParameter):
        Noise(tip_noise_m=-1.0)

    def mean_s(sim_noise):
        sim = Simulator()
        sim.use_noise(sim_noise)
        result = run_trial(sim, Controller(paper_gains("circle", "vg")), CirclePath(),
                           duration_s=0.5)  # fmt: skip
        return result.mean_S, sim

    s1, sim = mean_s(dataclasses.replace(noise, seed=1))
    assert sim.describe()["plant"]["seed"] == 1 and sim.describe()["plant"]["disturbance_n"] == 2.0
    s1_again, _ = mean_s(dataclasses.replace(noise, seed=1))
    s2, _ = mean_s(dataclasses.replace(noise, seed=2))
    quiet, sim = mean_s(None)
    assert s1 == s1_again and s1 != s2 and quiet not in (s1, s2)
    assert sim.describe()["plant"]["disturbance_n"] == 0.0


def test_a_pair_whose_stiffness_differs_gets_a_caveat():
    exp = Experiment("e", _conditions()[:2], repeats=3)
    recs = _records(exp, lambda r: 1.0 + 0.01 * r.repeat - 0.5 * r.condition)
    for r in recs:
        r.scores["kp_mean"] = 180.0 if r.run.condition == 0 else 1800.0
    summary = summarize(exp, recs)
    assert summary["comparisons"][0]["kp_ratio"] == pytest.approx(10.0)
    assert any("kp averaged 10 x" in w and "matched" in w for w in summary["warnings"])
    for r in recs:
        r.scores["kp_mean"] = 180.0 if r.run.condition == 0 else 200.0
    assert summarize(exp, recs)["warnings"] == []


def test_scores_keep_the_mean_gains():
    scores = scores_of(
        {"mean_S": 1e-8, "mean_S_osc": None, "rms_error_m": 1e-3, "max_error_m": 2e-3,
         "kp": {"min": 1.0, "max": 3.0, "mean": 2.0}, "kd": None})  # fmt: skip
    assert scores == {"mean_S": 1e-8, "mean_S_osc": None, "rms_error_m": 1e-3,
                      "max_error_m": 2e-3, "kp_mean": 2.0, "kd_mean": None}  # fmt: skip
