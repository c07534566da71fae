"""Statistics for repeated trials: a mean with its confidence interval, and the
reduction of one controller against another with a confidence interval.

Why these: a single pair of trials says nothing about whether a difference survives
the spread between repeats. Per condition the 95 % interval of the mean is Student's
t interval (the repeats are few, so the normal 1.96 would be too narrow: with n = 3
the factor is 4.30).

For a pair of conditions the quantity a reader wants is the reduction of B against A,
1 - mean(B) / mean(A) (the paper's "S reduced by 38 %"). Runs are paired by repeat
(both conditions ran in the same repeat block: a drift shared by both cancels). Its
interval is a bootstrap over repeats, as reviewers expect, *when there are enough
repeats for one*: measured here (tests/core/test_statistics.py), a percentile
bootstrap with n = 3, 4, 5, 6 paired repeats calls a difference that is not there in
26 %, 13 %, 8 % and 7 % of experiments instead of 5 % (with 3 repeats only 10 distinct
resamples exist), even with Hesterberg's expanded percentiles. So:

* n >= BOOTSTRAP_MIN_REPEATS (10): the expanded-percentile bootstrap of the ratio of
  means (percentiles widened by sqrt(n/(n-1)) t_{n-1}/z, Hesterberg 2015), seeded;
* fewer: Student's t interval of the paired log ratios log(B_i/A_i), i.e. of the
  ratio of geometric means (5 % false alarms at every n measured, 3 to 10); the
  reduction shown is then 1 - exp(mean log ratio).

``Reduction.method`` says which was used. Unpaired samples (the conditions did not run
in the same blocks) always use the bootstrap, each side resampled on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "MeanCI",
    "Reduction",
    "mean_ci",
    "reduction",
    "t_quantile",
    "MIN_REPEATS",
    "BOOTSTRAP_MIN_REPEATS",
]

MIN_REPEATS = 3
"""Fewest repeats per condition for which a verdict is given at all."""
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_MIN_REPEATS = 10
"""Fewest paired repeats for which the interval is a bootstrap (the module docstring)."""


@dataclass(frozen=True)
class MeanCI:
    """A sample's mean and its two-sided 95 % confidence interval (t interval)."""

    n: int
    mean: float | None
    low: float | None
    high: float | None
    sd: float | None

    def to_dict(self) -> dict[str, object]:
        return {"n": self.n, "mean": self.mean, "ci95": [self.low, self.high], "sd": self.sd}


@dataclass(frozen=True)
class Reduction:
    """How much lower B is than A: 1 - mean(B)/mean(A), with a bootstrap 95 % CI."""

    n_a: int
    n_b: int
    paired: bool
    value: float | None
    low: float | None
    high: float | None
    resolved: bool
    """True when the interval excludes zero (and there were enough repeats)."""
    method: str
    """How the interval was found (the module docstring): "paired t on log ratios" or
    "bootstrap (expanded percentile)"; empty without a verdict."""

    def sentence(self, a: str, b: str) -> str:
        """The verdict in words, e.g. 'VG lower: 12 % [4 %, 19 %]'."""
        n = min(self.n_a, self.n_b)
        if self.value is None:
            return f"too few repeats for a verdict (n = {n}; at least {MIN_REPEATS} needed)"
        span = f"{_pct(self.value)} [{_pct(self.low)}, {_pct(self.high)}]"
        if not self.resolved:
            return f"no difference resolved at n = {n} ({b} against {a}: {span} lower)"
        if self.value > 0:
            return f"{b} lower: {span}"
        assert self.low is not None and self.high is not None  # set with value by reduction()
        neg = f"{_pct(-self.value)} [{_pct(-self.high)}, {_pct(-self.low)}]"
        return f"{b} higher: {neg}"

    def to_dict(self) -> dict[str, object]:
        return {
            "reduction": self.value, "ci95": [self.low, self.high], "paired": self.paired,
            "resolved": self.resolved, "n": [self.n_a, self.n_b], "method": self.method,
        }  # fmt: skip


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.0f} %"


def _finite(values) -> np.ndarray:
    a = np.asarray([v for v in values if v is not None], dtype=float)
    return a[np.isfinite(a)]


def mean_ci(values) -> MeanCI:
    """Mean and 95 % t interval of the finite values (None and NaN are left out)."""
    a = _finite(values)
    n = len(a)
    if n == 0:
        return MeanCI(0, None, None, None, None)
    mean = float(a.mean())
    if n == 1:
        return MeanCI(1, mean, None, None, None)
    sd = float(a.std(ddof=1))
    half = t_quantile(0.975, n - 1) * sd / math.sqrt(n)
    return MeanCI(n, mean, mean - half, mean + half, sd)


def reduction(a_values, b_values, *, paired: bool, seed: int = 0) -> Reduction:
    """How much lower b is than a, with a 95 % interval (the module docstring says
    which interval, and why).

    ``paired``: ``a_values[i]`` and ``b_values[i]`` come from the same repeat block
    (None where a trial gave no score); pairs with a missing member are left out.
    """
    if paired:
        if len(a_values) != len(b_values):
            raise ValueError("paired values need one of each per repeat")
        pairs = [(x, y) for x, y in zip(a_values, b_values, strict=True)
                 if _ok(x) and _ok(y)]  # fmt: skip
        a = np.asarray([x for x, _ in pairs], dtype=float)
        b = np.asarray([y for _, y in pairs], dtype=float)
    else:
        a, b = _finite(a_values), _finite(b_values)
    n_a, n_b = len(a), len(b)
    if min(n_a, n_b) < MIN_REPEATS or a.mean() <= 0:
        return Reduction(n_a, n_b, paired, None, None, None, False, "")
    if paired and n_a < BOOTSTRAP_MIN_REPEATS and (a > 0).all() and (b > 0).all():
        d = np.log(b / a)
        m = float(d.mean())
        half = t_quantile(0.975, n_a - 1) * float(d.std(ddof=1)) / math.sqrt(n_a)
        low, high = 1.0 - math.exp(m + half), 1.0 - math.exp(m - half)
        value = 1.0 - math.exp(m)
        method = "paired t on log ratios"
    else:
        value = float(1.0 - b.mean() / a.mean())
        low, high = _bootstrap(a, b, paired, seed)
        method = "bootstrap (expanded percentile)"
    resolved = low > 0 or high < 0
    return Reduction(n_a, n_b, paired, value, low, high, resolved, method)


def _bootstrap(a: np.ndarray, b: np.ndarray, paired: bool, seed: int) -> tuple[float, float]:
    """Expanded-percentile bootstrap interval of 1 - mean(b)/mean(a)."""
    rng = np.random.default_rng(seed)
    n_a, n_b = len(a), len(b)
    if paired:
        idx = rng.integers(0, n_a, size=(BOOTSTRAP_RESAMPLES, n_a))
        ma, mb = a[idx].mean(axis=1), b[idx].mean(axis=1)
    else:
        ma = a[rng.integers(0, n_a, size=(BOOTSTRAP_RESAMPLES, n_a))].mean(axis=1)
        mb = b[rng.integers(0, n_b, size=(BOOTSTRAP_RESAMPLES, n_b))].mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        boot = 1.0 - mb / ma
    boot = boot[np.isfinite(boot)]
    n = min(n_a, n_b)
    z = math.sqrt(n / (n - 1)) * t_quantile(0.975, n - 1)
    tail = 0.5 * math.erfc(z / math.sqrt(2.0))  # the normal tail beyond z
    low, high = np.percentile(boot, [100.0 * tail, 100.0 * (1.0 - tail)])
    return float(low), float(high)


def _ok(value) -> bool:
    return value is not None and math.isfinite(value)


# -- Student's t quantile -------------------------------------------------------------
def t_quantile(p: float, df: int) -> float:
    """The p-quantile of Student's t distribution with ``df`` degrees of freedom.

    Bisection on the CDF, which is written through the regularised incomplete beta
    function (a continued fraction, as in Numerical Recipes §6.4): no SciPy needed for
    one number per condition. Accurate to ~1e-10; checked against printed tables.
    """
    if not 0.5 <= p < 1.0:
        raise ValueError("p from 0.5 (inclusive) to 1")
    if df < 1:
        raise ValueError("df >= 1")
    lo, hi = 0.0, 1.0
    while _t_cdf(hi, df) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def _t_cdf(t: float, df: int) -> float:
    """P(T <= t) for t >= 0."""
    x = df / (df + t * t)
    return 1.0 - 0.5 * _betainc(0.5 * df, 0.5, x)


def _betainc(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
                 + a * math.log(x) + b * math.log1p(-x))  # fmt: skip
    front = math.exp(log_front)
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _beta_fraction(a, b, x) / a
    return 1.0 - front * _beta_fraction(b, a, 1.0 - x) / b


def _beta_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 300):
        m2 = 2 * m
        for num in (m * (b - m) * x / ((a + m2 - 1) * (a + m2)),
                    -(a + m) * (a + b + m) * x / ((a + m2) * (a + m2 + 1))):  # fmt: skip
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < 1e-15:
            break
    return h
