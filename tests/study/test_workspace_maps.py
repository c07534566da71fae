"""Experiment 1's numbers against vgc_core.sensitivity directly, and its percentages."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vgc_core import Geometry, velocity_sensitivity
from vgc_study.contract import percent_higher, reduction_percent
from vgc_study.workspace_maps import PAPER, line_change, sec33_values

PI = math.pi


def test_sec33_values_are_the_sensitivity_module_s(geometry: Geometry):
    v = sec33_values(geometry)
    assert v["point1"] == velocity_sensitivity(geometry, [0, -PI / 64, 0, PI / 60], "x").norm
    assert v["point2"] == velocity_sensitivity(geometry, [0, -PI / 64, 0, PI / 64], "x").norm
    a = [0, -PI / 24, 0, PI / 12]
    assert v["pointA_x"] == velocity_sensitivity(geometry, a, "x").norm
    assert v["pointA_y"] == velocity_sensitivity(geometry, a, "y").norm
    assert v["pointA_y"] / v["pointA_x"] > 1  # the direction effect, as in the paper


def test_the_paper_s_percentages_follow_from_its_own_values():
    # "|A2| is 334.3% higher than |A1|", "|Ay| is 166.6% higher than |Ax|"
    higher_12 = percent_higher(PAPER["point1"][1], PAPER["point2"][1])
    higher_xy = percent_higher(PAPER["pointA_x"][1], PAPER["pointA_y"][1])
    assert higher_12 == pytest.approx(334.3, abs=0.05)
    assert higher_xy == pytest.approx(166.6, abs=0.05)
    assert reduction_percent(10.0, 4.24) == pytest.approx(57.6)
    assert reduction_percent(10.0, 12.0) == pytest.approx(-20.0)


def test_line_change_readings():
    c = line_change(np.array([2.0, 10.0, 14.0, 7.0, 1.4]))
    assert c["range_percent"] == pytest.approx(90.0)
    assert c["start_to_peak_percent"] == pytest.approx(100 * 12 / 14)
    assert c["start_to_end_percent"] == pytest.approx(-30.0)
    assert c["peak_inside"] == 1.0
    assert line_change(np.array([1.0, 2.0, 3.0]))["peak_inside"] == 0.0


def test_straight_arm_is_singular_along_z_only(geometry: Geometry):
    straight = np.zeros(4)
    assert velocity_sensitivity(geometry, straight, "z").norm == 0.0
    assert velocity_sensitivity(geometry, straight, "x").norm > 0.0
