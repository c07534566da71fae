"""Gain tuning: the gains that minimise mean S on a path, found the same way, with the
same evaluation budget, for PID and for VG.

A fair comparison of two controllers needs each at its best for the task, found by the
same search with the same effort (otherwise the better-tuned one wins). The search is
the cross-entropy method in log-gain space: each generation samples a population of
gain sets from a Gaussian, scores them all in one batched simulation
(``batch_scores``, one compiled run per core; ``run_batch`` spreads it over a Dask
cluster when a scheduler is given, with the same scores), and refits the Gaussian to
the best quarter plus the best point so far, with smoothed updates, a spread never smaller than
the mean's last step, and a wider look after three generations without progress. On a
3-D quadratic, 400 evaluations bring 99 of 100 seeds within S = 0.005 of the optimum
(tests/core/test_tuning.py). It needs no gradients, copes with unstable gain sets (they score infinity),
and is deterministic for a seed. The evaluation budget is counted and reported;
``tune_both`` runs both controllers with one budget and one seed.

Optionally a tracking-error bound (RMS, m) makes gain sets that barely move (low S,
large lag) infeasible, so the winner is a controller that tracks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .backends.simulator import Simulator
from .cluster import connect, run_batch
from .controllers import Controller, PIDGains, ServoSettings, VGGains
from .defaults import DEFAULT_DURATION_S, paper_gains
from .errors import InvalidParameter
from .fluctuation import sample_stride
from .paths import Path, default_path
from .planning import TrialPlan, plan_trial
from .plants import Plant

__all__ = ["SearchResult", "TuneResult", "cem_minimize", "tune", "tune_both", "GAIN_NAMES"]

GAIN_NAMES = {"pid": ("kp", "ki", "kd"), "vg": ("k1", "ki", "k2")}
SPAN_DECADES = 1.5
"""Search range: the paper's gain for the path times 10**(+-SPAN_DECADES)."""
ELITE_FRACTION = 0.25

Progress = Callable[[int, int, float], None]
"""progress(evaluations done, budget, best objective so far)."""


@dataclass(frozen=True)
class SearchResult:
    x: np.ndarray
    """Best point found (the search's own coordinates)."""
    value: float
    evaluations: int
    history: list[float] = field(default_factory=list)
    """Best value after each generation."""


def cem_minimize(
    objective: Callable[[np.ndarray], np.ndarray],
    lower: np.ndarray,
    upper: np.ndarray,
    budget: int,
    *,
    start: np.ndarray | None = None,
    population: int = 16,
    seed: int = 0,
    progress: Progress | None = None,
) -> SearchResult:
    """Minimise ``objective`` (rows of points -> values, inf where infeasible) inside the
    box [lower, upper] with exactly ``budget`` evaluations (the last generation is cut
    to fit)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    if lower.shape != upper.shape or np.any(upper <= lower):
        raise InvalidParameter("bounds", (lower.tolist(), upper.tolist()), "lower < upper")
    if not isinstance(budget, int) or budget < 2:
        raise InvalidParameter("budget", budget, "an integer of at least 2 evaluations")
    rng = np.random.default_rng(seed)
    mean = (lower + upper) / 2 if start is None else np.clip(np.asarray(start, float), lower,
                                                             upper)  # fmt: skip
    std = (upper - lower) / 4
    best_x, best_v = mean.copy(), math.inf
    used, history, stalled = 0, [], 0
    while used < budget:
        n = min(population, budget - used)
        xs = np.clip(mean + std * rng.standard_normal((n, lower.size)), lower, upper)
        if used == 0:
            xs[0] = mean  # the starting point itself is always scored
        values = np.asarray(objective(xs), dtype=float).reshape(n)
        used += n
        values = np.where(np.isfinite(values), values, math.inf)
        i = int(np.argmin(values))
        if values[i] < best_v:
            best_v, best_x = float(values[i]), xs[i].copy()
            stalled = 0
        else:
            stalled += 1
        history.append(best_v)
        if progress is not None:
            progress(used, budget, best_v)
        feasible = np.isfinite(values)
        if feasible.sum() >= 2:
            k = max(2, int(round(ELITE_FRACTION * n)))
            elite = xs[np.argsort(values)[: min(k, int(feasible.sum()))]]
            elite = np.vstack([elite, best_x])  # the best so far always takes part
            # Smoothed updates (the usual CEM remedy for collapsing onto a first lucky
            # elite): the new spread keeps a third of the old one.
            new_mean = 0.7 * elite.mean(axis=0) + 0.3 * mean
            std = np.maximum(0.7 * elite.std(axis=0) + 0.3 * std, 0.01 * (upper - lower))
            # A mean still travelling keeps at least its step as spread (plain CEM
            # shrinks faster than it moves and stalls on the way to a distant optimum).
            std = np.maximum(std, np.abs(new_mean - mean))
            mean = new_mean
            if stalled >= 3:  # no progress for three generations: look wider again
                std, stalled = np.minimum(std * 3.0, (upper - lower) / 4), 0
        else:  # nothing usable: widen around the best known point
            mean, std = best_x, np.minimum(std * 1.5, (upper - lower) / 2)
    return SearchResult(best_x, best_v, used, history)


@dataclass(frozen=True)
class TuneResult:
    """The best gains found for one controller on one path."""

    controller: str
    path_kind: str
    gains: dict[str, float]
    mean_S: float | None
    rms_error_m: float | None
    max_error_m: float | None
    evaluations: int
    budget: int
    seed: int
    max_rms_error_m: float | None
    span_decades: float
    start_gains: dict[str, float]
    """The paper's gains for the path (the search starts there)."""
    start_mean_S: float | None
    history: list[float]
    at_bounds: list[str] = field(default_factory=list)
    """Gains that ended within 1% (in log) of the search range's edge: the optimum may
    lie outside it (widen ``span_decades`` to know)."""

    def to_dict(self) -> dict[str, object]:
        return dict(self.__dict__)


def _gains(kind: str, values: np.ndarray) -> PIDGains | VGGains:
    a, ki, b = (float(v) for v in values)
    return PIDGains(kp=a, ki=ki, kd=b) if kind == "pid" else VGGains(k1=a, ki=ki, k2=b)


def _plan(sim: Simulator, path: Path | str, duration_s: float | None, rate_hz: float) -> TrialPlan:
    p = default_path(path) if isinstance(path, str) else path
    duration = DEFAULT_DURATION_S.get(p.kind, 10.0) if duration_s is None else duration_s
    return plan_trial(sim.geometry, p, rate_hz, duration)


def tune(
    path: Path | str,
    controller: str,
    budget: int = 200,
    *,
    duration_s: float | None = None,
    rate_hz: float = 1000.0,
    max_rms_error_m: float | None = None,
    seed: int = 0,
    population: int = 16,
    span_decades: float = SPAN_DECADES,
    simulator: Simulator | None = None,
    plant: Plant | None = None,
    servo: ServoSettings | None = None,
    progress: Progress | None = None,
    scheduler: str | None = None,
) -> TuneResult:
    """The gains of ``controller`` ('pid' or 'vg') with the lowest mean S on ``path``.

    The simulated robot is ``simulator``, or a default one driven by ``plant`` (the
    gains that suit one actuator model need not suit another, so the study tunes
    per plant); give one or the other, not both. ``servo`` (default: the encoder
    servo of ``ServoSettings()``) is the same for every gain set tried, e.g.
    ``ServoSettings(error_source="task")`` to tune a task-space servo.

    ``scheduler`` (a Dask scheduler's address, ``vgc_core.cluster``) runs each
    generation's batch on that cluster; None runs it on this machine's cores, or on the
    cluster of an enclosing ``cluster.connect`` block. The result is the same either
    way: the search's draws are seeded and every gain set's score is its own run's.
    """
    if controller not in GAIN_NAMES:
        raise InvalidParameter("controller", controller, "pid or vg")
    if max_rms_error_m is not None and not (math.isfinite(max_rms_error_m) and max_rms_error_m > 0):
        raise InvalidParameter("max_rms_error_m", max_rms_error_m, "a positive distance in m")
    if simulator is not None and plant is not None:
        raise InvalidParameter("plant", plant, "None when a simulator is given (it has one)")
    sim = simulator or Simulator(plant=plant)
    plan = _plan(sim, path, duration_s, rate_hz)
    kind = plan.path.kind
    paper = paper_gains(kind, controller)
    start = np.log10([getattr(paper, n) for n in GAIN_NAMES[controller]])
    if not (math.isfinite(span_decades) and 0.1 <= span_decades <= 6):
        raise InvalidParameter("span_decades", span_decades, "from 0.1 to 6 decades")
    lower, upper = start - span_decades, start + span_decades
    servo_settings = ServoSettings() if servo is None else servo
    stride = sample_stride(plan.dt)
    scored: dict[bytes, np.ndarray] = {}

    def objective(xs: np.ndarray) -> np.ndarray:
        controllers = [Controller(_gains(controller, 10.0**x), servo_settings) for x in xs]
        scores = run_batch(sim, controllers, plan, stride, scheduler=scheduler)
        for x, s in zip(xs, scores, strict=True):
            scored[x.tobytes()] = s
        ok = (scores[:, 3] == 1.0) & np.isfinite(scores[:, 0])
        if max_rms_error_m is not None:
            ok &= scores[:, 1] <= max_rms_error_m
        return np.where(ok, scores[:, 0], math.inf)

    with connect(scheduler):  # one connection for the whole search, not one per batch
        found = cem_minimize(objective, lower, upper, budget, start=start,
                             population=population, seed=seed, progress=progress)  # fmt: skip
    best = scored.get(found.x.tobytes())
    first = scored.get(start.tobytes())
    feasible = math.isfinite(found.value)
    names = GAIN_NAMES[controller]
    return TuneResult(
        controller=controller, path_kind=kind,
        gains={n: float(10.0**v) for n, v in zip(names, found.x, strict=True)},
        mean_S=found.value if feasible else None,
        rms_error_m=float(best[1]) if feasible and best is not None else None,
        max_error_m=float(best[2]) if feasible and best is not None else None,
        evaluations=found.evaluations, budget=budget, seed=seed,
        max_rms_error_m=max_rms_error_m, span_decades=span_decades,
        start_gains={n: float(getattr(paper, n)) for n in names},
        start_mean_S=float(first[0]) if first is not None and first[3] == 1.0 else None,
        history=found.history,
        at_bounds=[n for n, v, lo, hi in zip(names, found.x, lower, upper, strict=True)
                   if min(v - lo, hi - v) < 0.01 * (hi - lo)],
    )  # fmt: skip


def tune_both(path: Path | str, budget: int = 200, **kwargs: object) -> dict[str, TuneResult]:
    """PID and VG tuned on ``path`` with the same budget, search and seed."""
    results = {c: tune(path, c, budget, **kwargs) for c in ("pid", "vg")}  # type: ignore[arg-type]
    if results["pid"].evaluations != results["vg"].evaluations:  # pragma: no cover - invariant
        raise AssertionError("the two controllers were not given the same budget")
    return results
