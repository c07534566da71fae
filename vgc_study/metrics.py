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

__all__ = ["StepMetrics", "step_metrics", "rank_correlation", "SETTLING_BAND"]

SETTLING_BAND = 0.05
"""Settling band, a fraction of the commanded move (5%: 0.5 mm of a 10 mm move)."""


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
