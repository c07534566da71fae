"""Step measures and the rank correlation on inputs whose answers are known by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vgc_study.metrics import rank_correlation, step_metrics

START = np.array([0.1, 0.0, 0.8])
MOVE = np.array([0.01, 0.0, 0.0])


def _along(travel_mm: list[float]) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(len(travel_mm)) * 0.01
    x = START + np.outer(np.array(travel_mm) / 1000.0, [1.0, 0.0, 0.0])
    return t, x


def test_second_order_overshoot_matches_the_textbook_formula():
    zeta, wn = 0.3, 40.0
    t = np.linspace(0.0, 3.0, 30001)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                       * np.sin(wd * t))  # fmt: skip
    m = step_metrics(t, START + np.outer(y, MOVE), START, MOVE, band=0.02)
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))  # 37.23%
    assert m.overshoot_percent == pytest.approx(expected, abs=0.01)
    # the 2% envelope bound 4 / (zeta wn) is an upper estimate of the true settling time
    assert 0.5 * 4 / (zeta * wn) < m.settling_time_s < 4 / (zeta * wn)


def test_settling_is_the_first_sample_after_the_last_excursion():
    # 5% of 10 mm = 0.5 mm: 10.6 is the last sample outside the band (index 4)
    t, x = _along([0, 5, 12, 9.4, 10.6, 10.2, 9.9, 10.0, 10.0])
    m = step_metrics(t, x, START, MOVE)
    assert m.settling_time_s == pytest.approx(0.05)
    assert m.overshoot_percent == pytest.approx(20.0)
    assert m.peak_travel_m == pytest.approx(0.012)
    assert m.final_error_m == pytest.approx(0.0, abs=1e-12)


def test_no_overshoot_and_never_settling():
    t, x = _along([0, 2, 4, 6, 8, 9])  # creeps, ends 1 mm short
    m = step_metrics(t, x, START, MOVE)
    assert m.overshoot_percent == 0.0
    assert m.settling_time_s is None
    assert m.final_error_m == pytest.approx(0.001)


def test_off_axis_error_counts_for_settling():
    t, x = _along([0, 10, 10, 10])
    x[1:3, 1] += 0.001  # 1 mm sideways at samples 1 and 2
    assert step_metrics(t, x, START, MOVE).settling_time_s == pytest.approx(0.03)


def test_rank_correlation():
    a = np.arange(10.0)
    assert rank_correlation(a, a**3) == pytest.approx(1.0)
    assert rank_correlation(a, -np.exp(a)) == pytest.approx(-1.0)
    assert rank_correlation([1, 2, 3, 4], [1, 3, 2, 4]) == pytest.approx(0.8)
    assert rank_correlation([1, 2, 2, 3], [1, 2, 2, 3]) == pytest.approx(1.0)  # ties
    assert math.isnan(rank_correlation([1, 2], [2, 1]))
    assert math.isnan(rank_correlation([1, 1, 1], [1, 2, 3]))


def test_high_frequency_rms_finds_a_known_tone_that_s_misses():
    from vgc_core import fluctuation_index
    from vgc_study.metrics import high_frequency_rms

    t = np.arange(0, 5.0, 1e-3)
    slow = np.zeros((t.size, 3))
    slow[:, 0] = 1e-3 * np.sin(2 * np.pi * 1.3 * t) + 2e-4 * t  # lag-like, below 50 Hz
    slow[:, 2] = 5e-4 * np.cos(2 * np.pi * 7.0 * t)
    tone = np.zeros_like(slow)
    tone[:, 1] = 1e-5 * np.sin(2 * np.pi * 200.0 * t)  # 10 um of chatter at 200 Hz
    assert high_frequency_rms(slow, 1000.0) < 2e-7
    assert high_frequency_rms(slow + tone, 1000.0) == pytest.approx(1e-5 / np.sqrt(2), rel=0.03)
    # S at the paper's 10 ms sampling does not see a 200 Hz tone at all; at 1 kHz it does
    assert np.nanmean(fluctuation_index(tone[::10])) < 1e-20
    assert np.nanmean(fluctuation_index(tone)) > 1e-11
