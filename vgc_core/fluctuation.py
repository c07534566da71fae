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


class FluctuationMeter:
    """Streaming S at the control rate: feed errors step by step or in blocks.

    ``update`` returns, for every control step given, the S of the newest sample
    taken at or before that step (NaN until the first window is full).
    """

    def __init__(self, stride: int, window: int = WINDOW) -> None:
        if not isinstance(stride, int) or stride < 1:
            raise InvalidParameter("stride", stride, "an integer >= 1")
        self.stride = stride
        self.window = window
        self._tail = np.zeros((0, 3))  # the newest window - 1 samples
        self._step = 0
        self._current = math.nan
        self._sum = 0.0
        self._count = 0

    def update(self, errors: np.ndarray) -> np.ndarray:
        """Feed the tracking errors of consecutive control steps (N x 3)."""
        e = np.asarray(errors, dtype=float).reshape(-1, 3)
        n = e.shape[0]
        steps = self._step + np.arange(n)
        picked = np.nonzero(steps % self.stride == 0)[0]
        self._step += n
        if picked.size == 0:
            return np.full(n, self._current)
        history = np.ascontiguousarray(np.vstack([self._tail, e[picked]]))
        new_s = _series(history, self.window)[self._tail.shape[0] :]
        defined = new_s[~np.isnan(new_s)]
        self._sum += float(defined.sum())
        self._count += int(defined.size)
        self._tail = history[-(self.window - 1) :]
        # each step holds the S of the newest sample at or before it
        which = np.searchsorted(picked, np.arange(n), side="right") - 1
        out = np.where(which >= 0, new_s[np.maximum(which, 0)], self._current)
        self._current = float(new_s[-1])
        return out

    @property
    def mean(self) -> float:
        """Mean S over the samples so far (NaN before the first full window)."""
        return self._sum / self._count if self._count else math.nan

    @property
    def samples(self) -> int:
        """Number of S values that have been defined so far."""
        return self._count
