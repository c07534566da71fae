"""The fluctuation index S(k) of the tracking error (paper Eqs. 11-12), defined once.

Definition used everywhere in vgc-lab (docs/model.md):

* the tracking error e = x_actual - x_desired (m, 3 axes) is sampled every
  ``sample_period_s`` (default 10 ms) — at control steps 0, P, 2P, ... where
  P = sample_period / control period (rounded to a whole number of steps, at least 1);
* S(k) is computed over the last ``m`` = 5 samples e_{k-m+1} .. e_k: with mu their
  per-axis mean, the per-axis sample variance is sum_i (e_i - mu)^2 / (m - 1), and
  S(k) is the Euclidean norm of that 3-vector (m^2);
* S is undefined for the first m - 1 samples; the mean S of a trial is the mean of
  S(k) over all samples where it is defined.

Eq. (11) as printed sums from k - m to k (m + 1 terms) but divides by m - 1 and takes
mu over m; we read it as the unbiased variance of m samples, which is what the text
("m is the number of sampled points before time instant k") describes.

The oscillation index S_osc(k) sits beside S (docs/model.md, "Oscillation index"):
the same windows and sampling, but inside each window the least-squares straight line
in time is removed from each axis before the variance is taken, and the residual
variance divides by the residual degrees of freedom, m - 2. Why: S of a smooth lag is
mostly the lag's *slope* inside the 40 ms window (a ramp e = v t alone gives
S = 2.5 dt^2 |v|^2 at m = 5), not oscillation; S_osc is zero for any ramp and keeps
what S sees of a wobble, so the paper's claim ("VG suppresses oscillation") can be
checked on the part of S that is oscillation. S_osc needs m >= 3 (a line through two
points fits them exactly).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .errors import InvalidParameter

__all__ = [
    "WINDOW",
    "SAMPLE_PERIOD_S",
    "fluctuation_index",
    "oscillation_index",
    "sample_stride",
    "FluctuationMeter",
]

WINDOW = 5
"""m, the number of samples in one window (the paper's choice)."""
SAMPLE_PERIOD_S = 0.01
"""Default sampling period of the tracking error for S, s."""


@njit(cache=True)
def _window_s(ring, count, m):
    """S over the m newest rows of ``ring`` (m x 3, rows in any order)."""
    if count < m:
        return math.nan
    total = 0.0
    for axis in range(3):
        mu = 0.0
        for i in range(m):
            mu += ring[i, axis]
        mu /= m
        var = 0.0
        for i in range(m):
            dev = ring[i, axis] - mu
            var += dev * dev
        var /= m - 1
        total += var * var
    return math.sqrt(total)


@njit(cache=True)
def _series(errors, m):
    """S for every row of ``errors`` (N x 3, already sampled); NaN where undefined."""
    n = errors.shape[0]
    out = np.empty(n)
    ring = np.zeros((m, 3))
    for k in range(n):
        for axis in range(3):
            ring[k % m, axis] = errors[k, axis]
        out[k] = _window_s(ring, k + 1, m)
    return out


@njit(cache=True)
def _window_s_osc(window, m):
    """S_osc of the m rows of ``window`` (m x 3, oldest first: the fit needs the order).

    Per axis, the least-squares line a + b c over the centred sample index
    c_i = i - (m - 1) / 2 is removed (b = sum c_i d_i / sum c_i^2 with d the deviations
    from the mean; centring makes a the mean), and the sum of squared residuals divided
    by m - 2 is the residual variance; S_osc is the 2-norm of the three. The residuals
    are formed one by one rather than as sum d^2 - b^2 sum c^2, which would cancel
    catastrophically for a steep ramp (its S_osc must be 0 to rounding).
    """
    if m < 3:
        return math.nan
    half = 0.5 * (m - 1)
    scc = 0.0
    for i in range(m):
        scc += (i - half) * (i - half)
    total = 0.0
    for axis in range(3):
        mu = 0.0
        for i in range(m):
            mu += window[i, axis]
        mu /= m
        scd = 0.0
        for i in range(m):
            scd += (i - half) * (window[i, axis] - mu)
        slope = scd / scc
        ssr = 0.0
        for i in range(m):
            r = window[i, axis] - mu - slope * (i - half)
            ssr += r * r
        var = ssr / (m - 2)
        total += var * var
    return math.sqrt(total)


@njit(cache=True)
def _series_osc(errors, m):
    """S_osc for every row of ``errors`` (N x 3, already sampled); NaN where undefined."""
    n = errors.shape[0]
    out = np.full(n, np.nan)
    for k in range(m - 1, n):
        out[k] = _window_s_osc(errors[k - m + 1 : k + 1], m)
    return out


def sample_stride(control_period_s: float, sample_period_s: float = SAMPLE_PERIOD_S) -> int:
    """Control steps between two samples of the error (>= 1)."""
    if not sample_period_s > 0 or not math.isfinite(sample_period_s):
        raise InvalidParameter("sample_period_s", sample_period_s, "a period > 0 s")
    return max(1, int(round(sample_period_s / control_period_s)))


def fluctuation_index(errors: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """S(k) for already-sampled tracking errors (N x 3, m); NaN for the first m-1."""
    e = np.ascontiguousarray(errors, dtype=float)
    if e.ndim != 2 or e.shape[1] != 3:
        raise InvalidParameter("errors", e.shape, "an array of shape (N, 3)")
    if not isinstance(window, int) or window < 2:
        raise InvalidParameter("window", window, "an integer >= 2")
    return _series(e, window)


def oscillation_index(errors: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """S_osc(k) for already-sampled tracking errors (N x 3, m^2): S of the residuals
    after the least-squares line in time is removed inside each window (see the module
    docstring); NaN for the first m-1. Needs ``window`` >= 3."""
    e = np.ascontiguousarray(errors, dtype=float)
    if e.ndim != 2 or e.shape[1] != 3:
        raise InvalidParameter("errors", e.shape, "an array of shape (N, 3)")
    if not isinstance(window, int) or window < 3:
        raise InvalidParameter("window", window, "an integer >= 3")
    return _series_osc(e, window)


class _Running:
    """The value held between samples and the running mean of one index."""

    def __init__(self) -> None:
        self.current = math.nan
        self.total = 0.0
        self.count = 0

    def take(self, new: np.ndarray, picked: np.ndarray, n: int) -> np.ndarray:
        """Values at the ``picked`` steps of a block of n; every step gets the value of
        the newest sample at or before it."""
        defined = new[~np.isnan(new)]
        self.total += float(defined.sum())
        self.count += int(defined.size)
        which = np.searchsorted(picked, np.arange(n), side="right") - 1
        out = np.where(which >= 0, new[np.maximum(which, 0)], self.current)
        self.current = float(new[-1])
        return out

    @property
    def mean(self) -> float:
        return self.total / self.count if self.count else math.nan


class FluctuationMeter:
    """Streaming S and S_osc at the control rate: feed errors step by step or in blocks.

    ``update_both`` returns, for every control step given, the S and the S_osc of the
    newest sample taken at or before that step (NaN until the first window is full;
    S_osc is NaN throughout for a window of 2); ``update`` returns S alone. Both run
    the batch functions' compiled kernels over the last window - 1 samples and the
    new ones, so a trial split into blocks in any way gives the batch values.
    """

    def __init__(self, stride: int, window: int = WINDOW) -> None:
        if not isinstance(stride, int) or stride < 1:
            raise InvalidParameter("stride", stride, "an integer >= 1")
        self.stride = stride
        self.window = window
        self._tail = np.zeros((0, 3))  # the newest window - 1 samples
        self._step = 0
        self._s = _Running()
        self._osc = _Running()

    def update(self, errors: np.ndarray) -> np.ndarray:
        """Feed the tracking errors of consecutive control steps (N x 3); S per step."""
        return self.update_both(errors)[0]

    def update_both(self, errors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feed the tracking errors of consecutive control steps (N x 3); (S, S_osc)
        per step."""
        e = np.asarray(errors, dtype=float).reshape(-1, 3)
        n = e.shape[0]
        steps = self._step + np.arange(n)
        picked = np.nonzero(steps % self.stride == 0)[0]
        self._step += n
        if picked.size == 0:
            return np.full(n, self._s.current), np.full(n, self._osc.current)
        history = np.ascontiguousarray(np.vstack([self._tail, e[picked]]))
        old = self._tail.shape[0]
        new_s = _series(history, self.window)[old:]
        new_osc = _series_osc(history, self.window)[old:]
        self._tail = history[-(self.window - 1) :]
        return self._s.take(new_s, picked, n), self._osc.take(new_osc, picked, n)

    @property
    def mean(self) -> float:
        """Mean S over the samples so far (NaN before the first full window)."""
        return self._s.mean

    @property
    def mean_osc(self) -> float:
        """Mean S_osc over the samples so far (NaN before the first full window)."""
        return self._osc.mean

    @property
    def samples(self) -> int:
        """Number of S values that have been defined so far."""
        return self._s.count
