"""The statistics an experiment's verdict rests on: t quantiles against printed tables,
intervals that cover the truth as often as they claim, and a bootstrap reduction that
resolves a real difference and refuses to resolve none."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vgc_core.statistics import MIN_REPEATS, _bootstrap, mean_ci, reduction, t_quantile

# Student's t, two-sided 95 % (p = 0.975): any printed table, e.g. NIST/SEMATECH
# e-Handbook of Statistical Methods, section 1.3.6.7.2 ("Critical values of the
# Student's t distribution"), to the 3 decimals printed there.
T_975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 9: 2.262, 10: 2.228,
         20: 2.086, 30: 2.042, 100: 1.984}  # fmt: skip


@pytest.mark.parametrize("df,expected", sorted(T_975.items()))
def test_t_quantiles_match_the_printed_table(df, expected):
    assert t_quantile(0.975, df) == pytest.approx(expected, abs=6e-4)


def test_t_quantiles_tend_to_the_normal_and_other_levels_hold():
    assert t_quantile(0.975, 100_000) == pytest.approx(1.95996, abs=1e-4)
    assert t_quantile(0.5, 7) == pytest.approx(0.0, abs=1e-9)
    assert t_quantile(0.95, 10) == pytest.approx(1.812, abs=6e-4)  # the same table
    assert t_quantile(0.995, 5) == pytest.approx(4.032, abs=6e-4)
    with pytest.raises(ValueError):
        t_quantile(0.2, 3)


def test_the_mean_interval_uses_t_and_leaves_out_missing_values():
    ci = mean_ci([1.0, 2.0, 3.0, None, math.nan])
    assert ci.n == 3 and ci.mean == pytest.approx(2.0) and ci.sd == pytest.approx(1.0)
    half = 4.302652729749752 / math.sqrt(3)
    assert (ci.low, ci.high) == pytest.approx((2.0 - half, 2.0 + half))
    one = mean_ci([5.0])
    assert one.n == 1 and one.mean == 5.0 and one.low is None
    assert mean_ci([]).mean is None


def test_the_t_interval_covers_the_true_mean_95_percent_of_the_time():
    rng = np.random.default_rng(3)
    hits = 0
    trials = 4000
    for _ in range(trials):
        ci = mean_ci(rng.normal(10.0, 2.0, 4))
        hits += ci.low <= 10.0 <= ci.high
    # Binomial(4000, 0.95): sd 0.34 %; a normal-quantile interval (1.96) covers ~86 %.
    assert 0.94 <= hits / trials <= 0.96


def test_a_real_reduction_is_resolved_with_its_sign():
    rng = np.random.default_rng(0)
    drift = rng.normal(0, 0.5, 6)  # shared by both in a repeat: pairing cancels it
    a = 10.0 + drift + rng.normal(0, 0.1, 6)
    b = 8.0 + drift + rng.normal(0, 0.1, 6)
    red = reduction(list(a), list(b), paired=True, seed=1)
    assert red.value == pytest.approx(1 - np.exp(np.mean(np.log(b / a))))  # n < 10: t on logs
    assert red.resolved and 0 < red.low < red.value < red.high
    assert red.sentence("PID", "VG").startswith("VG lower: ")
    worse = reduction(list(b), list(a), paired=True, seed=1)
    assert worse.resolved and worse.sentence("PID", "VG").startswith("VG higher: ")


def test_pairing_resolves_what_the_drift_hides_unpaired():
    rng = np.random.default_rng(5)
    drift = rng.normal(0, 2.0, 8)
    a = 10.0 + drift + rng.normal(0, 0.05, 8)
    b = 9.5 + drift + rng.normal(0, 0.05, 8)
    assert reduction(list(a), list(b), paired=True, seed=2).resolved
    unpaired = reduction(list(a), list(b), paired=False, seed=2)
    assert not unpaired.resolved
    assert unpaired.sentence("PID", "VG").startswith("no difference resolved at n = 8")


def _false_alarms(n: int, experiments: int, seed: int) -> float:
    """Share of experiments with no true difference whose reduction is 'resolved'."""
    rng = np.random.default_rng(seed)
    hits = 0
    for k in range(experiments):
        a, b = rng.normal(5.0, 1.0, n), rng.normal(5.0, 1.0, n)
        hits += reduction(list(a), list(b), paired=True, seed=k).resolved
    return hits / experiments


@pytest.mark.parametrize("n,experiments", [(3, 2000), (5, 2000), (12, 400)])
def test_a_difference_that_is_not_there_is_called_about_5_percent_of_the_time(n, experiments):
    # Binomial sd at 5 %: 0.5 % (2000) and 1.1 % (400). The plain percentile bootstrap
    # gives 26 % at n = 3 (next test): that is why small n uses the t interval.
    assert _false_alarms(n, experiments, seed=n) <= 0.08


def test_the_bootstrap_alone_would_call_a_quarter_of_small_experiments():
    rng = np.random.default_rng(1)
    hits = 0
    for k in range(1000):
        a, b = rng.normal(5.0, 1.0, 3), rng.normal(5.0, 1.0, 3)
        low, high = _bootstrap(a, b, True, k)
        hits += low > 0 or high < 0
    assert hits / 1000 > 0.18  # ~25 %: P(all three pairs agree in sign) = 1/4


def test_the_method_follows_the_number_of_repeats():
    rng = np.random.default_rng(2)
    small = reduction(list(rng.normal(10, 1, 5)), list(rng.normal(8, 1, 5)), paired=True)
    assert small.method == "paired t on log ratios"
    big = reduction(list(rng.normal(10, 1, 12)), list(rng.normal(8, 1, 12)), paired=True)
    assert big.method.startswith("bootstrap") and big.resolved
    a, b = rng.normal(10, 1, 12), rng.normal(8, 1, 12)
    assert reduction(list(a), list(b), paired=True).value == pytest.approx(1 - b.mean() / a.mean())


def test_few_repeats_give_no_verdict():
    few = reduction([1.0, 2.0], [0.5, 1.0], paired=True)
    assert few.value is None and not few.resolved and few.method == ""
    assert f"at least {MIN_REPEATS}" in few.sentence("PID", "VG")


def test_pairs_with_a_missing_member_are_left_out():
    red = reduction([10, 11, None, 10, 9], [8, 9, 7, None, 7], paired=True)
    assert (red.n_a, red.n_b) == (3, 3)
    ratios = np.array([8, 9, 7]) / np.array([10, 11, 9])
    assert red.value == pytest.approx(1 - np.exp(np.mean(np.log(ratios))))
    with pytest.raises(ValueError):
        reduction([1, 2, 3], [1, 2], paired=True)


def test_the_bootstrap_is_reproducible_from_its_seed():
    a, b = [10, 12, 11, 13], [9, 10, 10, 11]
    assert reduction(a, b, paired=True, seed=4) == reduction(a, b, paired=True, seed=4)
