"""Step-response measures (overshoot, settling time) and a rank correlation.

The paper shows its small moves (Sec. 3.3.2, 3.3.3; Figs. 5, 6) as plots and words
("obvious overshoot and oscillations", "stabler and slower") and defines neither
measure; these are the usual control-engineering ones, written down so that the
study's numbers can be checked by hand (tests/study/test_metrics.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "StepMetrics",
    "step_metrics",
    "rank_correlation",
    "high_frequency_rms",
    "SETTLING_BAND",
    "CHATTER_CUTOFF_HZ",
]

SETTLING_BAND = 0.05
"""Settling band, a fraction of the commanded move (5%: 0.5 mm of a 10 mm move)."""
CHATTER_CUTOFF_HZ = 50.0
"""Lower edge of 'chatter', Hz: the Nyquist frequency of S's 10 ms sampling. What lies
above it S cannot resolve (it aliases into S by the chance of its phase, and a tone at
a multiple of 100 Hz vanishes from it entirely)."""


@dataclass(frozen=True)
class StepMetrics:
    """How a tip followed a commanded straight move of length L from rest."""

    overshoot_percent: float
    """100 * (largest travel along the move direction - L) / L, at least 0."""
    settling_time_s: float | None
    """First time after which the tip stays within ``band`` * L of the target (distance
    in 3-D), measured from the start of the command; None if it never settles within
    the record."""
    peak_travel_m: float
    final_error_m: float
    """Distance from the target at the end of the record."""
    band: float


def step_metrics(
    t: np.ndarray,
    x_actual: np.ndarray,
    start: np.ndarray,
    displacement: np.ndarray,
    band: float = SETTLING_BAND,
) -> StepMetrics:
    """Overshoot and settling of a move of ``displacement`` (m, 3) from ``start``."""
    t = np.asarray(t, float)
    x = np.asarray(x_actual, float)
    d = np.asarray(displacement, float)
    length = float(np.linalg.norm(d))
    if length <= 0:
        raise ValueError("displacement must be a non-zero move")
    unit = d / length
    travel = (x - np.asarray(start, float)) @ unit
    peak = float(travel.max())
    overshoot = max(0.0, 100.0 * (peak - length) / length)
    dist = np.linalg.norm(x - (np.asarray(start, float) + d), axis=1)
    outside = np.nonzero(dist > band * length)[0]
    if outside.size == 0:
        settling: float | None = float(t[0])
    elif outside[-1] == t.size - 1:
        settling = None
    else:
        settling = float(t[outside[-1] + 1])
    return StepMetrics(overshoot, settling, peak, float(dist[-1]), band)


def _ranks(values: np.ndarray) -> np.ndarray:
    """Ranks 0..n-1, ties given their mean rank."""
    order = np.argsort(values, kind="mergesort")
    ranks = np.empty(values.size)
    ranks[order] = np.arange(values.size, dtype=float)
    for v in np.unique(values):
        same = values == v
        if same.sum() > 1:
            ranks[same] = ranks[same].mean()
    return ranks


def rank_correlation(a: object, b: object) -> float:
    """Spearman's rank correlation of two equally long samples (NaN if undefined).

    Rank-based because the question is monotone ("does it grow with |Lambda|?"),
    not linear."""
    x = np.asarray(a, float)
    y = np.asarray(b, float)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if x.size < 3:
        return math.nan
    rx, ry = _ranks(x), _ranks(y)
    sx, sy = rx.std(), ry.std()
    if sx == 0 or sy == 0:
        return math.nan
    return float(np.mean((rx - rx.mean()) * (ry - ry.mean())) / (sx * sy))


def high_frequency_rms(error: object, rate_hz: float, cutoff_hz: float = CHATTER_CUTOFF_HZ,
                       skip_s: float = 0.5) -> float:  # fmt: skip
    """RMS (m) of the 3-D tracking error's part above ``cutoff_hz``: chatter that S,
    sampled every 10 ms, hardly sees.

    ``error`` is (N, 3) at ``rate_hz`` (every control step). The first ``skip_s`` are
    left out (start-up); the straight line between the first and last sample is
    removed so that the FFT's periodic extension has no jump (a jump would leak into
    every high bin); then every bin below ``cutoff_hz`` is zeroed (an ideal high-pass)
    and the RMS over time of the Euclidean norm of what remains is returned."""
    e = np.asarray(error, float).reshape(-1, 3)[int(round(skip_s * rate_hz)) :]
    n = e.shape[0]
    if n < 8 or not np.all(np.isfinite(e)):
        return math.nan
    ramp = np.linspace(0.0, 1.0, n)[:, None]
    e = e - (e[0] + ramp * (e[-1] - e[0]))
    spec = np.fft.rfft(e, axis=0)
    spec[np.fft.rfftfreq(n, 1.0 / rate_hz) < cutoff_hz] = 0.0
    high = np.fft.irfft(spec, n=n, axis=0)
    return float(np.sqrt(np.mean(np.sum(high * high, axis=1))))
