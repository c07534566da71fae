"""The fluctuation index S (Eqs. 11-12), the oscillation index S_osc beside it, and the
streaming meter that gives both."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vgc_core import (
    FluctuationMeter,
    InvalidParameter,
    fluctuation_index,
    oscillation_index,
    sample_stride,
)
from vgc_core.fluctuation import SAMPLE_PERIOD_S, WINDOW

DT = SAMPLE_PERIOD_S


def _reference(errors: np.ndarray, m: int = WINDOW) -> np.ndarray:
    """S straight from the definition: norm of the per-axis unbiased variance of m samples."""
    out = np.full(len(errors), np.nan)
    for k in range(m - 1, len(errors)):
        out[k] = np.linalg.norm(np.var(errors[k - m + 1 : k + 1], axis=0, ddof=1))
    return out


def _reference_osc(errors: np.ndarray, m: int = WINDOW) -> np.ndarray:
    """S_osc straight from the definition: per axis, the residuals of numpy's own
    least-squares line through the m samples (in sample time), their sum of squares over
    m - 2, then the 2-norm over the axes."""
    out = np.full(len(errors), np.nan)
    i = np.arange(m, dtype=float)
    for k in range(m - 1, len(errors)):
        w = errors[k - m + 1 : k + 1]
        var = []
        for axis in range(3):
            slope, intercept = np.polyfit(i, w[:, axis], 1)
            resid = w[:, axis] - (intercept + slope * i)
            var.append(resid @ resid / (m - 2))
        out[k] = np.linalg.norm(var)
    return out


def test_window_is_the_papers_five_samples() -> None:
    assert WINDOW == 5


def test_hand_computed_S_for_five_samples() -> None:
    mm = 1e-3
    e = mm * np.array(
        [
            [1.0, 0.0, 2.0],
            [2.0, 0.0, 2.0],
            [3.0, 0.0, 2.0],
            [4.0, 0.0, 2.0],
            [5.0, 5.0, 2.0],
        ]
    )
    # x: mean 3 mm, deviations -2 -1 0 1 2 -> (4 + 1 + 0 + 1 + 4) / (5 - 1) = 2.5 mm^2
    var_x = (4 + 1 + 0 + 1 + 4) / 4 * mm**2
    # y: mean 1 mm, deviations -1 -1 -1 -1 4 -> (1 + 1 + 1 + 1 + 16) / 4 = 5 mm^2
    var_y = (1 + 1 + 1 + 1 + 16) / 4 * mm**2
    # z: constant -> 0
    var_z = 0.0
    expected = math.sqrt(var_x**2 + var_y**2 + var_z**2)  # = sqrt(31.25) 1e-6 m^2
    assert expected == pytest.approx(math.sqrt(31.25) * 1e-6)

    s = fluctuation_index(e)
    assert s.shape == (5,)
    assert np.all(np.isnan(s[:4]))
    assert s[4] == pytest.approx(expected, rel=1e-12)


def test_S_slides_over_the_last_five_samples(rng: np.random.Generator) -> None:
    e = rng.normal(scale=1e-3, size=(40, 3))
    s = fluctuation_index(e)
    np.testing.assert_allclose(s, _reference(e), rtol=1e-12, equal_nan=True)
    assert np.all(np.isnan(s[:4])) and np.all(np.isfinite(s[4:]))
    # sample k only depends on samples k-4..k: changing an older one leaves it alone
    e2 = e.copy()
    e2[10] += 0.05
    s2 = fluctuation_index(e2)
    np.testing.assert_array_equal(s2[15:], s[15:])
    assert np.all(s2[10:15] != s[10:15])


def test_other_window_lengths(rng: np.random.Generator) -> None:
    e = rng.normal(size=(20, 3))
    s = fluctuation_index(e, window=3)
    np.testing.assert_allclose(s, _reference(e, 3), rtol=1e-12, equal_nan=True)
    assert np.all(np.isnan(s[:2])) and np.isfinite(s[2])


def test_constant_error_gives_zero() -> None:
    np.testing.assert_array_equal(fluctuation_index(np.zeros((12, 3)))[4:], 0.0)
    offset = np.tile([0.004, -0.002, 0.01], (12, 1))
    np.testing.assert_allclose(fluctuation_index(offset)[4:], 0.0, atol=1e-20)


def test_S_measures_oscillation_not_bias() -> None:
    k = np.arange(30)
    wobble = 1e-3 * np.stack([np.sin(k), np.cos(0.7 * k), np.sin(0.3 * k)], axis=1)
    biased = wobble + np.array([0.02, -0.01, 0.005])
    s = fluctuation_index(wobble)
    np.testing.assert_allclose(fluctuation_index(biased), s, rtol=1e-9, equal_nan=True)
    assert np.all(s[4:] > 0.0)
    # twice the oscillation: four times the variance
    np.testing.assert_allclose(fluctuation_index(2 * wobble), 4 * s, rtol=1e-12, equal_nan=True)


def test_fewer_than_a_window_is_all_undefined() -> None:
    assert np.all(np.isnan(fluctuation_index(np.ones((4, 3)))))


@pytest.mark.parametrize("bad", [np.zeros((5, 2)), np.zeros(15)])
def test_errors_must_be_n_by_3(bad) -> None:
    with pytest.raises(InvalidParameter, match="errors"):
        fluctuation_index(bad)


@pytest.mark.parametrize("window", [1, 0, 2.5])
def test_window_must_be_an_integer_of_at_least_two(window) -> None:
    with pytest.raises(InvalidParameter, match="window"):
        fluctuation_index(np.zeros((6, 3)), window=window)


# ------------------------------------------------------------- oscillation index


def test_S_osc_is_S_of_each_windows_least_squares_residuals(rng: np.random.Generator) -> None:
    e = rng.normal(scale=1e-3, size=(60, 3)) + np.linspace(0, 0.03, 60)[:, None]
    for m in (3, 5, 7):
        got = oscillation_index(e, window=m)
        np.testing.assert_allclose(got, _reference_osc(e, m), rtol=1e-9, equal_nan=True)
        assert np.all(np.isnan(got[: m - 1])) and np.all(np.isfinite(got[m - 1 :]))


RAMPS = [
    ([0.02, 0.0, 0.0], [0.0, 0.0, 0.0]),  # one axis, from zero
    ([0.0, -0.35, 0.0], [0.01, 0.2, -0.05]),  # another axis, offset
    ([0.03, -0.02, 0.05], [0.1, 0.2, -0.3]),  # all three axes
    ([1.0, 2.0, -0.5], [0.15, -0.15, 0.3]),  # steep: a 20 mm step between two samples
    ([1e-5, 3e-6, -2e-6], [0.0, 0.0, 0.0]),  # a creeping drift
]


@pytest.mark.parametrize("v, e0", RAMPS)
def test_a_pure_ramp_has_no_oscillation_while_S_measures_its_slope(v, e0) -> None:
    v, e0 = np.array(v), np.array(e0)
    t = DT * np.arange(300)
    e = e0 + t[:, None] * v
    s_osc = oscillation_index(e)
    assert np.all(np.isnan(s_osc[:4]))
    assert np.nanmax(np.abs(s_osc[4:])) < 1e-20  # m^2: zero to rounding
    # S of a ramp: each axis's samples are v_a dt (0, 1, 2, 3, 4) + const, whose sample
    # variance is v_a^2 dt^2 * 10 / 4, so S = 2.5 dt^2 |(v_x^2, v_y^2, v_z^2)| (m = 5);
    # for a ramp along one axis that is 2.5 dt^2 |v|^2.
    expected = 2.5 * DT**2 * np.linalg.norm(v**2)
    np.testing.assert_allclose(fluctuation_index(e)[4:], expected, rtol=1e-6)
    if np.count_nonzero(v) == 1:
        assert expected == pytest.approx(2.5 * DT**2 * float(v @ v), rel=1e-15)


def _sine_closed_form(amplitude: float, omega: float, m: int = WINDOW) -> float:
    """Mean S_osc of e = A sin(omega t + phi) on one axis, over a uniform phase.

    The residual of a window e (m samples) is P e with P = I - H (H^T H)^-1 H^T, the
    projection off the columns of H = [1, i], so the sum of squared residuals is
    e^T P e; over the phase, E[e_i e_j] = (A^2 / 2) cos(omega dt (i - j)) = (A^2/2) C_ij,
    hence E[e^T P e] = (A^2 / 2) tr(P C), and one axis's S_osc is that over m - 2.
    """
    i = np.arange(m, dtype=float)
    h = np.stack([np.ones(m), i], axis=1)
    p = np.eye(m) - h @ np.linalg.solve(h.T @ h, h.T)
    c = np.cos(omega * DT * (i[:, None] - i[None, :]))
    return amplitude**2 / 2 * float(np.trace(p @ c)) / (m - 2)


@pytest.mark.parametrize("hz", [0.5, 2.0, 5.0, 12.5, 30.0, 45.0])
def test_the_mean_S_osc_of_a_sine_is_its_closed_form(hz: float) -> None:
    amplitude, omega = 2e-3, 2 * np.pi * hz
    t = DT * np.arange(20_000)  # 200 s of samples: hundreds of periods, every phase
    for axis in range(3):
        e = np.zeros((t.size, 3))
        e[:, axis] = amplitude * np.sin(omega * t + 0.7)
        got = float(np.nanmean(oscillation_index(e)))
        assert got == pytest.approx(_sine_closed_form(amplitude, omega), rel=0.01)


def test_a_ramp_under_a_sine_leaves_S_osc_to_the_sine_while_S_grows() -> None:
    amplitude, omega, v = 1e-3, 2 * np.pi * 8.0, 0.1
    t = DT * np.arange(20_000)
    sine = np.zeros((t.size, 3))
    sine[:, 0] = amplitude * np.sin(omega * t + 0.2)
    both = sine.copy()
    both[:, 0] += v * t - 0.4
    np.testing.assert_allclose(oscillation_index(both), oscillation_index(sine), rtol=1e-6,
                               atol=1e-18, equal_nan=True)  # fmt: skip
    s_sine = float(np.nanmean(fluctuation_index(sine)))
    s_both = float(np.nanmean(fluctuation_index(both)))
    # on one axis S is the variance: the ramp's 2.5 dt^2 v^2 adds to the sine's (their
    # covariance in a window averages out over the phase)
    assert s_both == pytest.approx(s_sine + 2.5 * DT**2 * v**2, rel=0.01)
    assert s_both > 5 * s_sine
    assert float(np.nanmean(oscillation_index(both))) == pytest.approx(
        _sine_closed_form(amplitude, omega), rel=0.01
    )


def test_S_osc_keeps_what_S_sees_of_white_noise(rng: np.random.Generator) -> None:
    # Dividing by the residual degrees of freedom (m - 2) keeps the per-axis variance
    # unbiased, as m - 1 does for S: noise of variance sigma^2 on one axis (where S is
    # that axis's variance) has mean S = mean S_osc = sigma^2. (Over three axes the
    # 2-norm of noisier estimates - 3 degrees of freedom against 4 - is a little larger.)
    sigma = 1e-3
    e = np.zeros((60_000, 3))
    e[:, 1] = rng.normal(scale=sigma, size=60_000)
    assert np.nanmean(fluctuation_index(e)) == pytest.approx(sigma**2, rel=0.02)
    assert np.nanmean(oscillation_index(e)) == pytest.approx(sigma**2, rel=0.02)


@pytest.mark.parametrize("window", [2, 1, 3.0])
def test_S_osc_needs_a_window_of_at_least_three(window) -> None:
    with pytest.raises(InvalidParameter, match="window"):
        oscillation_index(np.zeros((6, 3)), window=window)
    with pytest.raises(InvalidParameter, match="errors"):
        oscillation_index(np.zeros((6, 2)))


# --------------------------------------------------------------------- streaming


def test_sample_stride() -> None:
    assert sample_stride(0.001, 0.01) == 10
    assert sample_stride(0.0005, 0.01) == 20
    assert sample_stride(0.02, 0.01) == 1  # slower control than sampling: every step
    assert sample_stride(0.003, 0.01) == 3  # 3.33 rounds to 3
    with pytest.raises(InvalidParameter, match="sample_period_s"):
        sample_stride(0.001, 0.0)


@pytest.mark.parametrize("stride", [1, 3, 10])
def test_meter_in_random_blocks_matches_the_sampled_index(
    rng: np.random.Generator, stride: int
) -> None:
    n = 997
    errors = rng.normal(scale=1e-3, size=(n, 3)) + 1e-3 * np.sin(np.arange(n) / 7.0)[:, None]
    errors += np.linspace(0.0, 0.02, n)[:, None]  # a drift (S_osc removes it, S not)
    sampled = fluctuation_index(errors[::stride])
    sampled_osc = oscillation_index(errors[::stride])
    # every control step holds the S (and S_osc) of the newest sample at or before it
    expected = sampled[np.arange(n) // stride]
    expected_osc = sampled_osc[np.arange(n) // stride]

    meter = FluctuationMeter(stride)
    out, out_osc = [], []
    k = 0
    while k < n:
        size = int(rng.integers(0, 25))  # empty blocks too
        block = errors[k : k + size]
        got, got_osc = meter.update_both(block)
        assert got.shape == got_osc.shape == (len(block),)
        out.append(got)
        out_osc.append(got_osc)
        k += len(block)
    np.testing.assert_allclose(np.concatenate(out), expected, rtol=1e-12, equal_nan=True)
    np.testing.assert_allclose(np.concatenate(out_osc), expected_osc, rtol=1e-12,
                               equal_nan=True)  # fmt: skip
    assert meter.mean == pytest.approx(float(np.nanmean(sampled)), rel=1e-12)
    assert meter.mean_osc == pytest.approx(float(np.nanmean(sampled_osc)), rel=1e-12)
    assert meter.samples == int(np.sum(~np.isnan(sampled)))


def test_meter_update_gives_S_alone_as_before(rng: np.random.Generator) -> None:
    errors = rng.normal(size=(95, 3))
    both, alone = FluctuationMeter(3), FluctuationMeter(3)
    np.testing.assert_array_equal(alone.update(errors), both.update_both(errors)[0])
    assert alone.mean == both.mean and alone.mean_osc == both.mean_osc


def test_meter_step_by_step_equals_one_block(rng: np.random.Generator) -> None:
    errors = rng.normal(size=(120, 3))
    whole = FluctuationMeter(10).update(errors)
    meter = FluctuationMeter(10)
    single = np.concatenate([meter.update(e) for e in errors])
    np.testing.assert_allclose(single, whole, rtol=1e-12, equal_nan=True)
    np.testing.assert_allclose(whole, _reference(errors[::10])[np.arange(120) // 10], rtol=1e-12,
                               equal_nan=True)  # fmt: skip


def test_meter_is_undefined_until_the_first_window_fills() -> None:
    meter = FluctuationMeter(10)
    assert math.isnan(meter.mean)
    assert meter.samples == 0
    out = meter.update(np.ones((40, 3)))  # samples at steps 0, 10, 20, 30: only 4
    assert np.all(np.isnan(out))
    assert math.isnan(meter.mean)
    out, out_osc = meter.update_both(np.ones((10, 3)))  # the fifth sample at step 40
    assert out[0] == 0.0 and np.all(out == 0.0)
    assert np.all(out_osc == 0.0)
    assert meter.mean == 0.0 and meter.samples == 1 and meter.mean_osc == 0.0


def test_a_meter_of_two_samples_has_no_S_osc(rng: np.random.Generator) -> None:
    meter = FluctuationMeter(1, window=2)
    s, s_osc = meter.update_both(rng.normal(size=(10, 3)))
    assert np.all(np.isfinite(s[1:])) and np.all(np.isnan(s_osc))
    assert math.isnan(meter.mean_osc)


@pytest.mark.parametrize("stride", [0, -1, 2.0])
def test_meter_stride_must_be_a_positive_integer(stride) -> None:
    with pytest.raises(InvalidParameter, match="stride"):
        FluctuationMeter(stride)
