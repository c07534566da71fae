"""The fluctuation index S (Eqs. 11-12): its definition and the streaming meter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vgc_core import FluctuationMeter, InvalidParameter, fluctuation_index, sample_stride
from vgc_core.fluctuation import WINDOW


def _reference(errors: np.ndarray, m: int = WINDOW) -> np.ndarray:
    """S straight from the definition: norm of the per-axis unbiased variance of m samples."""
    out = np.full(len(errors), np.nan)
    for k in range(m - 1, len(errors)):
        out[k] = np.linalg.norm(np.var(errors[k - m + 1 : k + 1], axis=0, ddof=1))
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
    sampled = fluctuation_index(errors[::stride])
    # every control step holds the S of the newest sample taken at or before it
    expected = sampled[np.arange(n) // stride]

    meter = FluctuationMeter(stride)
    out = []
    k = 0
    while k < n:
        size = int(rng.integers(0, 25))  # empty blocks too
        block = errors[k : k + size]
        got = meter.update(block)
        assert got.shape == (len(block),)
        out.append(got)
        k += len(block)
    got = np.concatenate(out)
    np.testing.assert_allclose(got, expected, rtol=1e-12, equal_nan=True)
    assert meter.mean == pytest.approx(float(np.nanmean(sampled)), rel=1e-12)
    assert meter.samples == int(np.sum(~np.isnan(sampled)))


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
    out = meter.update(np.ones((10, 3)))  # the fifth sample at step 40
    assert out[0] == 0.0 and np.all(out == 0.0)
    assert meter.mean == 0.0 and meter.samples == 1


@pytest.mark.parametrize("stride", [0, -1, 2.0])
def test_meter_stride_must_be_a_positive_integer(stride) -> None:
    with pytest.raises(InvalidParameter, match="stride"):
        FluctuationMeter(stride)
