"""Experiment definitions as the API and files give them, turned into the core's
conditions: grids, presets, labels, groups, and noise per backend."""

from __future__ import annotations

import pytest

from server.experiment_models import parse_experiment
from vgc_core.errors import InvalidParameter
from vgc_core.plants import TYPICAL_NOISE


def test_a_grid_preset_gives_each_controller_its_own_gains():
    exp = parse_experiment({"name": "tuned", "grid": {"paths": ["circle"], "gain_presets": [
        {"name": "tuned", "pid": {"kp": 100.0, "ki": 1.0, "kd": 2.0},
         "vg": {"k1": 3000.0, "ki": 5.0, "k2": 0.1}},
        {"name": "shared", "gains": {"kp": 50.0, "kd": 1.0, "k1": 900.0, "k2": 0.05}}]}},
    ).to_experiment()  # fmt: skip
    by = {c.label: c.spec for c in exp.conditions}
    assert (by["PID circle tuned"].kp, by["PID circle tuned"].ki) == (100.0, 1.0)
    assert (by["VG circle tuned"].k1, by["VG circle tuned"].ki, by["VG circle tuned"].k2) == (
        3000.0, 5.0, 0.1)  # fmt: skip
    assert by["VG circle tuned"].gain_rule == "explicit"
    assert (by["PID circle shared"].kp, by["VG circle shared"].k1) == (50.0, 900.0)
    assert exp.pairs() == [(0, 1), (2, 3)]


def test_noise_defaults_to_typical_on_the_simulator_and_none_on_a_robot():
    body = {"name": "n", "grid": {"paths": ["step"]}}
    assert parse_experiment(body).to_experiment(simulated=True).noise == TYPICAL_NOISE
    assert parse_experiment(body).to_experiment(simulated=False).noise is None
    quiet = parse_experiment({**body, "noise": "none"})
    assert quiet.to_experiment(simulated=True).noise is None
    custom = parse_experiment({**body, "noise": {"tip_noise_m": 2e-4}}).to_experiment()
    assert custom.noise.tip_noise_m == 2e-4 and custom.noise.disturbance_n == 0.0
    with pytest.raises(InvalidParameter, match="real robot"):
        parse_experiment({**body, "noise": "typical"}).to_experiment(simulated=False)


def test_listed_conditions_get_labels_and_groups():
    conditions = [
        {"trial": {"controller": "pid"}},
        {"label": "mine", "trial": {"controller": "vg"}},
        {"label": "other", "group": "g", "trial": {"controller": "vg"}},
    ]
    exp = parse_experiment({"name": "l", "conditions": conditions}).to_experiment()
    assert [c.label for c in exp.conditions] == ["PID circle #1", "mine", "other"]
    assert exp.pairs() == [(0, 1)]  # 'other' has a group of its own
