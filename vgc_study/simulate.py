"""Running one trial in memory with every signal kept, for figures and step metrics.

The tuner scores thousands of trials with ``batch_scores`` and keeps only their
scores; the figures need the signals of a few, so these run through the one
``ControlLoop`` like any trial, and a subscriber keeps the blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vgc_core import Controller, ControlLoop, Simulator, TrialResult, plan_trial
from vgc_core.fluctuation import SAMPLE_PERIOD_S
from vgc_core.paths import Path
from vgc_core.planning import TrialPlan
from vgc_core.recording.compare import (
    Comparison,
    TrialStats,
    compare_series,
    series_from_columns,
)

__all__ = ["TrialRun", "run_series", "compare_runs"]

_COLUMNS = ("t", "x_desired", "x_actual", "lambda_norm", "kp", "kd")


@dataclass(frozen=True)
class TrialRun:
    """A finished trial with its plan and every control step's signals."""

    controller: Controller
    plan: TrialPlan
    result: TrialResult
    columns: dict[str, np.ndarray]
    """t (s), x_desired, x_actual (m, N x 3), lambda_norm, kp, kd (N,)."""

    def series(self, name: str) -> tuple[TrialStats, dict[str, np.ndarray]]:
        """The comparison module's (stats, series) for this run."""
        return series_from_columns(
            self.columns, self.plan.rate_hz, SAMPLE_PERIOD_S, name=name,
            controller=self.controller.kind, path_kind=self.plan.path.kind,
            status=self.result.status,
        )  # fmt: skip


def run_series(
    controller: Controller,
    path: Path,
    duration_s: float,
    *,
    simulator: Simulator | None = None,
    rate_hz: float = 1000.0,
) -> TrialRun:
    """Plan ``path`` and run it on a fresh simulator, keeping every signal."""
    sim = simulator or Simulator()
    plan = plan_trial(sim.geometry, path, rate_hz, duration_s)
    loop = ControlLoop(sim, controller, plan)
    blocks = []
    loop.subscribe(blocks.append)
    result = loop.run()
    columns = {
        name: np.concatenate([getattr(b, name) for b in blocks]) if blocks else np.zeros(0)
        for name in _COLUMNS
    }
    return TrialRun(controller, plan, result, columns)


def compare_runs(a: TrialRun, b: TrialRun, name_a: str, name_b: str) -> Comparison:
    """B against A, as ``vgc compare`` compares two recordings."""
    return compare_series(a.series(name_a), b.series(name_b))
