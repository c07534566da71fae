"""Reference values, each with its source, so a typo in a table or a changed constant
fails loudly (issue 18).

Three kinds:

* **The paper's literal numbers** (Table 1, Table 2, Sec. 5.2): they may never change.
* **The model's own values** at the paper's configurations (|Lambda| at points 1, 2, A
  and the straight arm; docs/model.md quotes them). They change only with the geometry
  or the sensitivity code; update them only with a reason in the commit (and
  docs/model.md and the report).
* **Short closed-loop trials** (2 s, the paper's gains, the default simulator): mean S,
  mean S_osc, RMS and max error, measured on 2026-12-21 when the exponential step
  became the default (issue 16). They agree with RK4 at 25 us within 0.35 % (S_osc of
  the line's PID within 3 %); the ROS2 values they replace were 1.5x (PID) and 2.2x
  (VG) the converged mean S on the line. A change of the physics, the integrator, the
  planner or the servo law moves them; if such a change is intended, re-measure and
  say why in the commit. The tolerance (0.5 %) is well above the run-to-run spread (the simulator is
  deterministic: 0) and far below the effect of any real change seen so far (the
  damping reading moved the circle's PID mean S 8.5x).
"""

from __future__ import annotations

import math

import pytest

from vgc_core import ArmDynamics, Controller, Geometry, Simulator, velocity_sensitivity
from vgc_core.defaults import PAPER_GAINS, paper_gains
from vgc_core.paths import default_path
from vgc_core.trial import run_trial

PI = math.pi


@pytest.mark.parametrize(("path", "pid", "vg"), [
    ("line", (200.0, 23.0, 2.4), (13_000.0, 23.0, 0.035)),  # Table 2, Sec. 4.2.1
    ("circle", (180.0, 19.0, 2.3), (10_500.0, 19.0, 0.040)),  # Table 2, Sec. 4.2.2
    ("spiral", (160.0, 20.0, 1.0), (20_300.0, 20.0, 0.008)),  # Sec. 5.2 (the prototype)
])  # fmt: skip
def test_the_papers_gains_are_its_literal_numbers(path, pid, vg):
    p, v = PAPER_GAINS[path]
    assert (p.kp, p.ki, p.kd) == pid
    assert (v.k1, v.ki, v.k2) == vg
    assert paper_gains(path, "pid") == p and paper_gains(path, "vg") == v


def test_table_1_constants_and_the_geometry_the_paper_gives():
    arm = ArmDynamics()
    assert (arm.platform_mass_kg, arm.tip_mass_kg) == (0.05, 0.06)
    assert (arm.spring_x_nm_per_rad, arm.spring_y_nm_per_rad) == (4.0, 3.8)
    assert (arm.damping_x_nms_per_rad, arm.damping_y_nms_per_rad) == (25.0, 20.0)
    assert arm.damping_per == "coordinate"  # Eq. 16 (docs/model.md)
    g = Geometry()
    assert sum(g.module_lengths_m) == pytest.approx(0.87)  # the prototype's 870 mm
    assert g.rod_radius_m < 0.019  # inside its 38 mm outer diameter (our 15 mm choice)


@pytest.mark.parametrize(("config", "direction", "value"), [
    ((0.0, -PI / 64, 0.0, PI / 60), "x", 3.2057),  # point 1 (paper 16.7055)
    ((0.0, -PI / 64, 0.0, PI / 64), "x", 2.8526),  # point 2 (paper 72.5550)
    ((0.0, -PI / 24, 0.0, PI / 12), "x", 9.656),  # point A (paper 71.5481)
    ((0.0, -PI / 24, 0.0, PI / 12), "y", 20.43),  # point A (paper 190.7764)
    ((0.0, 0.0, 0.0, 0.0), "x", 20.96),  # straight arm (paper >= 120)
])  # fmt: skip
def test_lambda_at_the_papers_configurations(config, direction, value):
    got = velocity_sensitivity(Geometry(), config, direction).norm
    assert got == pytest.approx(value, rel=5e-4)


REFERENCE = {
    # (path, controller): (mean S, mean S_osc, RMS error, max error), 2 s, paper's gains
    ("line", "pid"): (1.17266e-08, 2.24024e-10, 2.17605e-03, 3.79595e-03),
    ("line", "vg"): (6.13653e-09, 5.57382e-09, 6.37686e-04, 1.34863e-03),
    ("circle", "pid"): (1.31944e-08, 7.09217e-11, 1.45318e-03, 2.74013e-03),
    ("circle", "vg"): (1.99835e-09, 4.18554e-12, 5.62470e-04, 1.11115e-03),
}


@pytest.mark.parametrize(("path", "controller"), list(REFERENCE))
def test_short_trials_keep_their_measured_numbers(path, controller):
    r = run_trial(Simulator(), Controller(paper_gains(path, controller)), default_path(path),
                  duration_s=2.0)  # fmt: skip
    assert r.status == "completed"
    got = (r.mean_S, r.mean_S_osc, r.rms_error_m, r.max_error_m)
    assert got == pytest.approx(REFERENCE[(path, controller)], rel=5e-3)
