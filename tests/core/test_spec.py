"""TrialSpec: the paper's gains where none are given, and VG gains matched to a PID.

Matched gains are the like-for-like comparison: at the plan's mean |Lambda| the VG law
gives exactly the PID's kp and kd, so over a trial VG's mean kp must sit near PID's
(the paper's own k1, k2 put it 2.4-17 times higher on this model).
"""

from __future__ import annotations

import numpy as np
import pytest

from vgc_core import CirclePath, InvalidParameter, Simulator, plan_trial, velocity_sensitivity
from vgc_core.controllers import LAMBDA_MAX, LAMBDA_MIN, PIDGains, VGGains
from vgc_core.defaults import paper_gains
from vgc_core.spec import TrialSpec, plan_lambda_mean
from vgc_core.trial import run_spec


def test_matched_gains_equal_the_pid_at_the_reference_lambda():
    pid = PIDGains(kp=180.0, ki=19.0, kd=2.3)
    vg = VGGains.matched_to(pid, 21.0)
    assert (vg.k1, vg.ki, vg.k2) == pytest.approx((180.0 * 21.0, 19.0, 2.3 / 21.0))
    kp, kd = vg.k1 / 21.0, vg.k2 * 21.0  # Eq. (10) at |Lambda| = 21
    assert (kp, kd) == pytest.approx((pid.kp, pid.kd))
    # Eq. (10)'s clamp applies to the reference too.
    assert VGGains.matched_to(pid, 1e6).k1 == pytest.approx(pid.kp * LAMBDA_MAX)
    assert VGGains.matched_to(pid, 0.0).k2 == pytest.approx(pid.kd / LAMBDA_MIN)
    with pytest.raises(InvalidParameter, match="lambda_ref"):
        VGGains.matched_to(pid, float("nan"))


def test_the_reference_is_the_mean_lambda_along_the_plan(geometry):
    plan = plan_trial(geometry, CirclePath(), 200.0, 2.0)
    # Independently: Eq. (8) at every fifth planned configuration and direction.
    norms = [velocity_sensitivity(geometry, plan.config_desired[i], plan.direction[i]).norm
             for i in range(0, plan.steps)]  # fmt: skip
    assert plan_lambda_mean(geometry, plan) == pytest.approx(float(np.mean(norms)), rel=1e-9)


def test_matched_spec_builds_on_the_plan_and_names_how(geometry):
    spec = TrialSpec(path="circle", controller="vg", vg_gains="matched", duration_s=2.0)
    plan = plan_trial(geometry, spec.build_path(), 200.0, 2.0)
    controller = spec.build_controller(geometry, plan)
    lam = plan_lambda_mean(geometry, plan)
    pid = paper_gains("circle", "pid")
    assert controller.gains == VGGains.matched_to(pid, lam)
    assert controller.to_dict()["gains_from"] == {
        "rule": "matched", "pid": pid.to_dict(), "lambda_ref": lam,
    }  # fmt: skip
    with pytest.raises(InvalidParameter, match="plan"):
        spec.build_controller()  # nothing to match on
    # A PID of one's own to match: kp/kd given with matched VG gains.
    own = TrialSpec(path="circle", controller="vg", vg_gains="matched", kp=100.0, kd=1.0)
    g = own.build_controller(geometry, plan).gains
    assert (g.k1, g.k2) == pytest.approx((100.0 * lam, 1.0 / lam))


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"controller": "pid", "vg_gains": "matched"}, "vg_gains"),
        ({"controller": "vg", "vg_gains": "matched", "k1": 1.0}, "k1"),
        ({"controller": "vg", "vg_gains": "explicit", "k1": 1.0}, "vg_gains"),
        ({"controller": "vg", "vg_gains": "paper", "k2": 1.0}, "vg_gains"),
        ({"controller": "vg", "vg_gains": "tuned"}, "vg_gains"),
        ({"controller": "vg", "kp": 100.0}, "kp"),
    ],
)
def test_gain_rules_refuse_what_does_not_fit(kwargs, named):
    with pytest.raises(InvalidParameter) as err:
        TrialSpec(**kwargs)
    assert named in str(err.value)


def test_the_rule_defaults_to_paper_or_explicit():
    assert TrialSpec(controller="vg").gain_rule == "paper"
    assert TrialSpec(controller="vg", k1=1.0, k2=1.0).gain_rule == "explicit"
    assert TrialSpec(controller="pid").gain_rule is None


def test_a_matched_trial_runs_at_the_pids_mean_gains():
    spec = TrialSpec(path="circle", controller="vg", vg_gains="matched", duration_s=3.0)
    result = run_spec(Simulator(), spec)
    pid = paper_gains("circle", "pid")
    assert result.status == "completed"
    # kp = k1/|Lambda| swings around PID's kp; at the trial's mean measured |Lambda| it is
    # PID's within 5 % (the measured |Lambda| follows the planned one; circle, 3 s: 0.3 %).
    kp_mean = (
        spec.build_controller(
            Simulator().geometry, plan_trial(Simulator().geometry, spec.build_path(), 1000.0, 3.0)
        ).gains.k1
        / result.lambda_norm.mean
    )
    assert kp_mean == pytest.approx(pid.kp, rel=0.05)
    assert result.kp.min < pid.kp < result.kp.max
    assert result.controller["gains_from"]["rule"] == "matched"


def test_an_unreachable_matched_trial_is_rejected_not_raised():
    spec = TrialSpec(path="circle", controller="vg", vg_gains="matched", radius_m=0.29)
    result = run_spec(Simulator(), spec)
    assert result.status == "rejected" and "path refused" in result.reason
