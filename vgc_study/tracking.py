"""Experiment 3: line, circle and spiral tracking, PID against VG (Sec. 4.2, 5.2).

(a) with the paper's gains (Table 2; Sec. 5.2 for the spiral), used as printed in V/m
    and turned into rod force by our motor constant; (b) with each controller tuned for
    the path by the same search, the same evaluation budget, the same seeds and the same
    bounds rule (``vgc_core.tuning``: the paper's gains x 10^+-1.5) and the same
    tracking-error bound; (c) the gains tuned on one path run on the others; (d) the
    mean S an EM tip tracker would report (its noise added to the measured tip), and a
    task-space servo that closes its loop on such a noisy tip (S on the true tip);
    (b) also reports chatter above 50 Hz that S's 10 ms sampling misses, and (e)
    re-tunes with a wider range the paths whose best gains hit the range's edge.

The paper's reductions are of mean S of VG relative to PID on each path.

``run`` is ``measure`` (every simulation and tuning, into a frozen ``TrackingResults``)
followed by ``draw_figures`` and ``render_section`` (text, claims, conclusions and data
from those numbers only, one function per subsection), so that wording can change and
be tested without the minutes of simulation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vgc_core import (
    ArmDynamics,
    Controller,
    DirectDrive,
    PIDGains,
    ServoSettings,
    Simulator,
    TrialResult,
    VGGains,
    fluctuation_index,
    plan_trial,
)
from vgc_core.cluster import run_batch
from vgc_core.defaults import DEFAULT_DURATION_S, paper_gains
from vgc_core.fluctuation import SAMPLE_PERIOD_S, sample_stride
from vgc_core.paths import default_path
from vgc_core.recording.caveats import GAIN_TOLERANCE
from vgc_core.recording.compare import Comparison, comparison_figure, series_from_columns
from vgc_core.reduction import format_ratio
from vgc_core.tuning import SPAN_DECADES, TuneResult, tune

from .contract import (
    Claim,
    Section,
    Verdict,
    claim,
    md_table,
    num,
    points_apart,
    red,
    reduction_percent,
    sci,
    share_verdict,
    verdict,
)
from .metrics import CHATTER_CUTOFF_HZ, high_frequency_rms
from .simulate import TrialRun, compare_runs, run_series

__all__ = [
    "run",
    "measure",
    "render_section",
    "draw_figures",
    "TrackingResults",
    "ComparisonFigure",
    "Settings",
    "settings",
    "tune_fairly",
    "measured_mean_S",
    "task_space_run",
    "chatter",
    "StudyError",
]

PATHS = ("line", "circle", "spiral")
PAPER_REDUCTION = {"line": 57.6, "circle": 62.1, "spiral": 76.4}
PAPER_WHERE = {"line": "Sec. 4.2.1, Fig. 8b", "circle": "Sec. 4.2.2, Fig. 9b",
               "spiral": "Sec. 5.2, Fig. 11b (real robot)"}  # fmt: skip
MAX_RMS_ERROR_M = 0.005
"""Tracking-error bound for tuning (RMS over the trial): a gain set that lags by more
than 5 mm RMS does not qualify, so the lowest S cannot come from barely moving. The same
bound for both controllers and all paths; the paper states none."""
NOISE_LEVELS_M = (1e-4, 5e-4)
"""Per-axis standard deviation of white tip-sensor noise, m (0.1 and 0.5 mm, the range
of an EM tracker's jitter such as the paper's trakSTAR; not fitted to anything)."""
TASK_NOISE_LEVELS_M = (0.0, *NOISE_LEVELS_M)
"""Tip-sensor noise of the task-space servo in (d): none (the reference), then the
two levels above."""
CHATTER_MATTERS_PERCENT = 1.0
"""Chatter (RMS above 50 Hz) below this share of the RMS tracking error is called too
small to matter in the generated conclusions."""
WIDE_SPAN_DECADES = 2.5
"""Search range (paper's gains x 10^+-this) of the re-tuning where (b)'s best gains
ended at the edge of the usual range; full run only."""


class StudyError(RuntimeError):
    """The study's own fairness rules were broken (never expected)."""


@dataclass(frozen=True)
class Settings:
    durations_s: dict[str, float]
    budget: int
    """Simulated trials per controller, per seed, per path."""
    seeds: tuple[int, ...]
    population: int = 16


def settings(quick: bool, seed: int = 0) -> Settings:
    """Full: the default trial lengths, 3 seeds of 320 trials. Quick: a pipeline check."""
    if quick:
        return Settings({"line": 5.0, "circle": 5.0, "spiral": 10.0}, 16, (seed,))
    return Settings({k: DEFAULT_DURATION_S[k] for k in PATHS}, 320,
                    (seed, seed + 1, seed + 2))  # fmt: skip


Tuner = Callable[..., TuneResult]


def tune_fairly(path: str, duration_s: float, budget: int, seeds: tuple[int, ...], *,
                max_rms_error_m: float = MAX_RMS_ERROR_M, population: int = 16,
                span_decades: float = SPAN_DECADES, tuner: Tuner = tune,
                **tune_kwargs: object) -> dict[str, list[TuneResult]]:  # fmt: skip
    """PID and VG tuned on ``path`` with the same budget, seeds, search, bounds rule and
    error bound; raises StudyError if either used a different number of trials.

    ``tune_kwargs`` (e.g. ``simulator=`` for another plant, ``servo=``) go unchanged to
    both controllers' tuning runs."""
    out: dict[str, list[TuneResult]] = {"pid": [], "vg": []}
    for seed in seeds:
        for c in ("pid", "vg"):
            out[c].append(tuner(path, c, budget, duration_s=duration_s, seed=seed,
                                max_rms_error_m=max_rms_error_m, population=population,
                                span_decades=span_decades, **tune_kwargs))  # fmt: skip
        used = {c: out[c][-1].evaluations for c in out}
        if used["pid"] != used["vg"] or used["pid"] != budget:
            raise StudyError(f"unequal tuning budgets on the {path} (seed {seed}): {used}, "
                             f"both must use {budget}")  # fmt: skip
    return out


def _best(results: list[TuneResult]) -> TuneResult | None:
    ok = [r for r in results if r.mean_S is not None]
    return min(ok, key=lambda r: r.mean_S) if ok else None


def _controller(kind: str, gains: dict[str, float]) -> Controller:
    return Controller(PIDGains(**gains) if kind == "pid" else VGGains(**gains))


def measured_mean_S(run: TrialRun, sigma_m: float, rng: np.random.Generator) -> float | None:
    """Mean S of ``run`` as a tip sensor with white noise of ``sigma_m`` per axis would
    measure it. The servo in this study closes its loop on the rod encoders
    (docs/model.md), so tip noise changes what is measured, not what the arm does."""
    cols = dict(run.columns)
    cols["x_actual"] = cols["x_actual"] + rng.normal(0.0, sigma_m, cols["x_actual"].shape)
    stats, _ = series_from_columns(cols, run.plan.rate_hz, SAMPLE_PERIOD_S, name="noisy",
                                   controller=run.controller.kind, path_kind="",
                                   status=run.result.status)  # fmt: skip
    return stats.mean_S


def _gains_text(gains: dict[str, float]) -> str:
    return ", ".join(f"{k} {v:.4g}" for k, v in gains.items())


def _mm(value: float | None) -> str:
    return "n/a" if value is None else f"{value * 1000:.3f}"


def _ok_S(result) -> float | None:
    """Mean S of a trial that completed, else None (no comparison)."""
    return result.mean_S if result.status == "completed" else None


def edge_side(r: TuneResult, name: str) -> str:
    """'upper' or 'lower': which edge of its range gain ``name`` of ``r`` ended at."""
    return "upper" if r.gains[name] > r.start_gains[name] else "lower"


def edge_names(r: TuneResult) -> list[str]:
    """The gains of ``r`` at an edge of the range, each with its side, e.g. 'ki (lower)'."""
    return [f"{n} ({edge_side(r, n)})" for n in r.at_bounds]


def gains_cell(r: TuneResult, digits: int = 4) -> str:
    """The gains of ``r``, each at an edge marked '(upper edge)' or '(lower edge)'."""
    return ", ".join(f"{k} {v:.{digits}g}"
                     + (f" ({edge_side(r, k)} edge)" if k in r.at_bounds else "")
                     for k, v in r.gains.items())  # fmt: skip


def _edge_gains(r: TuneResult) -> str:
    return "no qualifying run" if r.mean_S is None else gains_cell(r)


def _ratio_text(ours: dict[str, float], paper: dict[str, float]) -> str:
    return ", ".join(f"{k} ×{ours[k] / paper[k]:.2g}" for k in ours)


def _red(a: float | None, b: float | None) -> float | None:
    return reduction_percent(a, b) if a and b is not None else None


def red_higher(reduction: float) -> str:
    """How much higher B is, for a negative reduction: '43.0 % higher', '3,550× PID's'."""
    if reduction < -100.0:
        return f"{format_ratio(1.0 - reduction / 100.0)} PID's"
    return f"{-reduction:.1f} % higher"


def _verdict(reduction: float | None, where: str) -> str:
    if reduction is None:
        return f"no comparison on the {where} (a controller had no qualifying run)"
    if reduction >= 0:
        return f"VG reduced mean S on the {where} by {reduction:.1f} %"
    return f"PID beat VG on the {where}: VG's mean S was {red_higher(reduction)}"


def like_for_like(pid, vg, matched) -> dict[str, object]:
    """What separates stiffness, lag and the varying gain in a paper-gain comparison:
    S_osc reductions (VG and matched VG against PID), VG's mean kp and kd over PID's,
    and each trial's share of S that is not oscillation (the lag slope)."""

    def share(r) -> float | None:
        return 1.0 - r.mean_S_osc / r.mean_S if r.mean_S and r.mean_S_osc is not None else None

    return {
        "osc_reduction": _red(pid.mean_S_osc, vg.mean_S_osc),
        "matched_osc_reduction": _red(pid.mean_S_osc, matched.mean_S_osc),
        "matched_result": matched,
        "kp_ratio": vg.kp.mean / pid.kp.mean if vg.kp and pid.kp else None,
        "kd_ratio": vg.kd.mean / pid.kd.mean if vg.kd and pid.kd else None,
        "lag_share": {c: share(r) for c, r in (("pid", pid), ("vg", vg))},
    }


def damping_reading(kind: str, duration_s: float, damping_per: str) -> dict[str, object]:
    """(a) on another reading of Table 1's dampers (docs/model.md): PID and VG at the
    paper's gains and VG matched to that PID, their mean S and S_osc reductions."""

    def sim() -> Simulator:
        return Simulator(dynamics=ArmDynamics(damping_per=damping_per))

    path = default_path(kind)
    pid_gains = paper_gains(kind, "pid")
    pid = run_series(Controller(pid_gains), path, duration_s, simulator=sim()).result
    vg = run_series(Controller(paper_gains(kind, "vg")), path, duration_s,
                    simulator=sim()).result  # fmt: skip
    lam = pid.lambda_norm.mean
    matched_gains = VGGains(k1=pid_gains.kp * lam, ki=pid_gains.ki, k2=pid_gains.kd / lam)
    matched = run_series(Controller(matched_gains), path, duration_s, simulator=sim()).result
    return {"damping_per": damping_per, "pid": pid, "vg": vg,
            "reduction": _red(pid.mean_S, vg.mean_S),
            "matched_reduction": _red(pid.mean_S, matched.mean_S),
            **like_for_like(pid, vg, matched)}  # fmt: skip


@dataclass(frozen=True)
class ComparisonFigure:
    """One figure of the section: VG (B) against PID (A) on one path, drawn as ``vgc
    compare`` draws two recordings (the layout of the paper's Figs. 8, 9, 11)."""

    name: str
    """PNG file name, relative to the figures folder."""
    title: str
    """Title written above the figure."""
    comparison: Comparison
    """The two runs' signals and statistics (mean S in m², errors in m)."""


@dataclass(frozen=True)
class TrackingResults:
    """Every number experiment 3 reports, measured by ``measure`` and only read by the
    rendering functions, so that the text can change without re-running the study.

    ``table2`` and ``other_damping`` hold, per path, the dict of ``damping_reading``:
    "pid", "vg" (TrialResult at the paper's gains; mean S in m²), "reduction",
    "matched_reduction", "osc_reduction", "matched_osc_reduction" (VG against PID, %),
    "matched_result" (VG matched to PID's gains at the mean |Λ|), "kp_ratio",
    "kd_ratio" (VG's mean gain over PID's) and "lag_share" (fraction of S that is not
    oscillation); ``table2`` adds "matched" (those VGGains) and "lambda_mean" (-)."""

    settings: Settings
    """Trial lengths (s), tuning budget (trials per controller per seed), seeds, population."""
    quick: bool
    """True for the quick pipeline check, which skips the re-tuning of (e)."""
    force_per_volt: float
    """The direct drive's motor constant K_m (N/V) that turns the paper's V-gains into force."""
    table2: dict[str, dict[str, Any]]
    """(a) per path: the paper's gains on Eq. 16's damping (see the class docstring)."""
    other_damping: dict[str, dict[str, Any]]
    """(a) per path: the same on the n c reading of Table 1's dampers (``damping_reading``)."""
    tuned: dict[str, dict[str, list[TuneResult]]]
    """(b) per path and controller: the equal-budget tuning result of each seed."""
    best: dict[str, dict[str, TuneResult | None]]
    """(b) per path and controller: the seed's result with the lowest mean S (None: none)."""
    tuned_reduction: dict[str, float | None]
    """(b) per path: best VG against best PID on a re-run, mean S reduction in % (None: no pair)."""
    seed_reductions: dict[str, list[float]]
    """(b) per path: VG against PID seed by seed, mean S reduction in %, where both qualified."""
    chatter: dict[tuple[str, str, str | int], dict[str, float]]
    """(b) "hf_rms" (m) and "S_1khz" (m²) per ("table2", path, controller) and (path, ctl, seed)."""
    cross: dict[tuple[str, str], dict[str, float | None]]
    """(c) per (tuned on, run on): mean S per controller (m², None if not completed), RMS (m)."""
    noise: dict[tuple[str, str, float], dict[str, float | None]]
    """(d) per ("table2" | "tuned", path, σ in m): mean S through the noisy tip sensor, m²."""
    noise_floor: dict[float, float]
    """(d) per σ (m): mean S of the tip-sensor noise alone, m²."""
    task: dict[tuple[str, str, float], dict[str, TrialResult]]
    """(d) per (path, gain set, σ in m): the task-space servo's trial per controller (true tip)."""
    wide: dict[str, dict[str, list[TuneResult]]]
    """(e) per re-tuned path and controller: tuning at ±WIDE_SPAN_DECADES (empty if quick)."""
    figures: tuple[ComparisonFigure, ...]
    """The comparisons to draw, in report order: the paper's gains per path, then tuned ones."""


def run(quick: bool, figures_dir: Path, *, seed: int = 0) -> Section:
    """PID vs VG on the three paths: paper gains, fair tuning, cross-path, sensor noise."""
    results = measure(quick, seed)
    return render_section(results, draw_figures(results.figures, figures_dir))


def measure(quick: bool, seed: int = 0) -> TrackingResults:
    """Run every trial and tuning of the experiment and keep the numbers. Nothing here
    writes text or files, so the rendering can be read and tested on its own. The steps
    run in a fixed order: (d)'s noise draws come from one generator, in ``runs`` order."""
    cfg = settings(quick, seed)
    km = DirectDrive().force_per_volt
    runs: dict[tuple[str, str, str], TrialRun] = {}
    figures: list[ComparisonFigure] = []
    table2: dict[str, dict[str, Any]] = {}
    for kind in PATHS:  # (a) the paper's gains
        table2[kind], paper_runs, figure = _measure_paper_gains(kind, cfg.durations_s[kind])
        runs.update({("table2", kind, c): paper_runs[c] for c in ("pid", "vg")})
        figures.append(figure)
    other_damping = {
        kind: damping_reading(kind, cfg.durations_s[kind], "platform") for kind in PATHS
    }  # (a) again on the n c reading of the dampers
    tuned: dict[str, dict[str, list[TuneResult]]] = {}
    best: dict[str, dict[str, TuneResult | None]] = {}
    tuned_red: dict[str, float | None] = {}
    seed_reds: dict[str, list[float]] = {}
    tuned_figures: list[ComparisonFigure] = []
    for kind in PATHS:  # (b) equal-budget tuning
        dur = cfg.durations_s[kind]
        tuned[kind] = tune_fairly(kind, dur, cfg.budget, cfg.seeds, population=cfg.population)
        best[kind] = {c: _best(tuned[kind][c]) for c in ("pid", "vg")}
        seed_reds[kind] = [r for p, v in zip(tuned[kind]["pid"], tuned[kind]["vg"], strict=True)
                           if (r := _red(p.mean_S, v.mean_S)) is not None]  # fmt: skip
        tuned_red[kind] = None
        bp, bv = best[kind]["pid"], best[kind]["vg"]
        if bp is not None and bv is not None:
            for c, b in (("pid", bp), ("vg", bv)):
                runs[("tuned", kind, c)] = run_series(_controller(c, b.gains),
                                                      default_path(kind), dur)  # fmt: skip
            cmp = compare_runs(runs[("tuned", kind, "pid")], runs[("tuned", kind, "vg")],
                               "tuned", "tuned")  # fmt: skip
            tuned_red[kind] = cmp.mean_S_reduction_percent
            tuned_figures.append(ComparisonFigure(
                f"tracking_{kind}_tuned.png", f"{kind}: each controller tuned for it (equal "
                f"budget), PID (A) vs VG (B), {dur:g} s", cmp))  # fmt: skip
    cross = _measure_cross_path(cfg, best)  # (c)
    rng = np.random.default_rng(seed)  # (d) tip-sensor noise in the measurement
    noise = _measure_sensor_noise(runs, rng)
    floor = {sigma: _noise_floor(sigma, rng) for sigma in NOISE_LEVELS_M}
    chat = _measure_chatter(cfg, runs, tuned)  # (b) chatter
    task = _measure_task_space(cfg, best, seed)  # (d) the task-space servo
    wide = {} if quick else _measure_wide(cfg, best)  # (e)
    return TrackingResults(
        settings=cfg, quick=quick, force_per_volt=km,
        table2=table2, other_damping=other_damping, tuned=tuned, best=best,
        tuned_reduction=tuned_red, seed_reductions=seed_reds, chatter=chat, cross=cross,
        noise=noise, noise_floor=floor, task=task, wide=wide,
        figures=(*figures, *tuned_figures),
    )  # fmt: skip


def _measure_paper_gains(
    kind: str, duration_s: float
) -> tuple[dict[str, Any], dict[str, TrialRun], ComparisonFigure]:
    """(a) on one path: PID and VG at the paper's gains, and VG matched to PID's gains
    at the path's mean |Λ| under PID, so that only the variation of the gains differs.
    Returns the path's ``table2`` entry, the two paper-gain runs and their figure."""
    pid_run, vg_run = (run_series(Controller(paper_gains(kind, c)), default_path(kind),
                                  duration_s) for c in ("pid", "vg"))  # fmt: skip
    cmp = compare_runs(pid_run, vg_run, "paper gains", "paper gains")
    figure = ComparisonFigure(f"tracking_{kind}_paper_gains.png",
                              f"{kind}: the paper's gains, PID (A) vs VG (B), {duration_s:g} s",
                              cmp)  # fmt: skip
    pid_gains = paper_gains(kind, "pid")
    lam_mean = pid_run.result.lambda_norm.mean
    matched = VGGains(k1=pid_gains.kp * lam_mean, ki=pid_gains.ki, k2=pid_gains.kd / lam_mean)
    matched_run = run_series(Controller(matched), default_path(kind), duration_s)
    entry = {
        "matched": matched,
        "matched_reduction": _red(pid_run.result.mean_S, matched_run.result.mean_S),
        "lambda_mean": lam_mean,
        **like_for_like(pid_run.result, vg_run.result, matched_run.result),
        "reduction": cmp.mean_S_reduction_percent,
        "pid": pid_run.result,
        "vg": vg_run.result,
    }
    return entry, {"pid": pid_run, "vg": vg_run}, figure


def _measure_cross_path(
    cfg: Settings, best: dict[str, dict[str, TuneResult | None]]
) -> dict[tuple[str, str], dict[str, float | None]]:
    """(c): the best gains of (b) of each path scored on every path, so that a reader can
    see whether tuning for one path only fits that path."""
    sim = Simulator()
    cross: dict[tuple[str, str], dict[str, float | None]] = {}
    for on in PATHS:
        plan = plan_trial(sim.geometry, default_path(on), 1000.0, cfg.durations_s[on])
        for src in PATHS:
            ctrls = {c: best[src][c] for c in ("pid", "vg") if best[src][c] is not None}
            row: dict[str, float | None] = {"pid": None, "vg": None}
            if ctrls:
                sc = run_batch(sim, [_controller(c, b.gains) for c, b in ctrls.items()],
                               plan, sample_stride(plan.dt))  # fmt: skip
                for (c, _), s in zip(ctrls.items(), sc, strict=True):
                    row[c] = float(s[0]) if s[3] == 1.0 and math.isfinite(s[0]) else None
                    row[c + "_rms"] = float(s[1])
            cross[(src, on)] = row
    return cross


def _measure_sensor_noise(
    runs: dict[tuple[str, str, str], TrialRun], rng: np.random.Generator
) -> dict[tuple[str, str, float], dict[str, float | None]]:
    """(d): mean S of each paper-gain and tuned run as a noisy tip sensor would measure
    it, at each of ``NOISE_LEVELS_M``; draws from ``rng`` in the order of ``runs``."""
    noise: dict[tuple[str, str, float], dict[str, float | None]] = {}
    for (which, kind, c), r in runs.items():
        for sigma in NOISE_LEVELS_M:
            noise.setdefault((which, kind, sigma), {})[c] = measured_mean_S(r, sigma, rng)
    return noise


def _measure_chatter(
    cfg: Settings, runs: dict[tuple[str, str, str], TrialRun],
    tuned: dict[str, dict[str, list[TuneResult]]],
) -> dict[tuple[str, str, str | int], dict[str, float]]:  # fmt: skip
    """(b): chatter of the paper's gains and of every qualifying tuned result (re-run,
    since the tuner keeps scores, not signals), which S's 10 ms sampling cannot see."""
    chat: dict[tuple[str, str, str | int], dict[str, float]] = {}
    for kind in PATHS:
        dur = cfg.durations_s[kind]
        for c in ("pid", "vg"):
            chat[("table2", kind, c)] = chatter(runs[("table2", kind, c)])
            for r in tuned[kind][c]:
                if r.mean_S is not None:
                    tr = run_series(_controller(c, r.gains), default_path(kind), dur)
                    chat[(kind, c, r.seed)] = chatter(tr)
    return chat


def _measure_task_space(
    cfg: Settings, best: dict[str, dict[str, TuneResult | None]], seed: int
) -> dict[tuple[str, str, float], dict[str, TrialResult]]:
    """(d): the task-space servo on a noisy tip sensor, with the paper's gains and (where
    both controllers qualified) the gains tuned in (b), at each of ``TASK_NOISE_LEVELS_M``."""
    task: dict[tuple[str, str, float], dict[str, TrialResult]] = {}
    for kind in PATHS:
        dur = cfg.durations_s[kind]
        sets = {"paper gains": {c: paper_gains(kind, c) for c in ("pid", "vg")}}
        if best[kind]["pid"] is not None and best[kind]["vg"] is not None:
            sets["tuned in (b)"] = {c: _controller(c, best[kind][c].gains).gains
                                    for c in ("pid", "vg")}  # fmt: skip
        for which, gains in sets.items():
            for sigma in TASK_NOISE_LEVELS_M:
                task[(kind, which, sigma)] = {
                    c: task_space_run(gains[c], kind, sigma, dur, seed).result
                    for c in ("pid", "vg")}  # fmt: skip
    return task


def _measure_wide(
    cfg: Settings, best: dict[str, dict[str, TuneResult | None]]
) -> dict[str, dict[str, list[TuneResult]]]:
    """(e): re-tune with ``WIDE_SPAN_DECADES`` each path whose best gains in (b) sit at
    the edge of the range, since the optimum may lie beyond it (full run only)."""
    wide: dict[str, dict[str, list[TuneResult]]] = {}
    for kind in PATHS:
        if any(best[kind][c] is not None and best[kind][c].at_bounds for c in ("pid", "vg")):
            wide[kind] = tune_fairly(kind, cfg.durations_s[kind], cfg.budget,
                                     (cfg.seeds[0],), population=cfg.population,
                                     span_decades=WIDE_SPAN_DECADES)  # fmt: skip
    return wide


def draw_figures(figures: tuple[ComparisonFigure, ...], figures_dir: Path) -> list[str]:
    """Write each comparison as a PNG under ``figures_dir``; returns the file names in
    order, as ``Section["figures"]`` lists them."""
    figures_dir.mkdir(parents=True, exist_ok=True)
    for f in figures:
        comparison_figure(f.comparison, figures_dir / f.name, title=f.title)
    return [f.name for f in figures]


def transfer_ratios(
    cross: dict[tuple[str, str], dict[str, float | None]], src: str, on: str
) -> dict[str, float]:
    """(c): mean S of the gains tuned on ``src`` run on ``on``, over that of the gains
    tuned on ``on`` (1 = as good as tuning there), per controller with both numbers."""
    row, own = cross[(src, on)], cross[(on, on)]
    return {c: row[c] / own[c] for c in ("pid", "vg") if row[c] is not None and own[c]}


def transfer_penalties(
    cross: dict[tuple[str, str], dict[str, float | None]],
) -> dict[str, list[float]]:
    """(c): every ``transfer_ratios`` of gains run on a path other than their own, per
    controller: how much tuning for one path costs on the others."""
    penalty: dict[str, list[float]] = {"pid": [], "vg": []}
    for src in PATHS:
        for on in PATHS:
            if src != on:
                for c, ratio in transfer_ratios(cross, src, on).items():
                    penalty[c].append(ratio)
    return penalty


def noisy_reductions(r: TrackingResults) -> dict[str, float | None]:
    """(d): VG against PID at the paper's gains as measured through the noisier tip
    sensor, % per path."""
    big = max(NOISE_LEVELS_M)
    return {k: _red((v := r.noise.get(("table2", k, big), {})).get("pid"), v.get("vg"))
            for k in PATHS}  # fmt: skip


def wide_reductions(r: TrackingResults) -> dict[str, tuple[float | None, float | None]]:
    """(e): VG against PID with the first seed, % per re-tuned path, at the usual range
    and at the wide one."""
    return {kind: (_red(r.tuned[kind]["pid"][0].mean_S, r.tuned[kind]["vg"][0].mean_S),
                   _red(res["pid"][0].mean_S, res["vg"][0].mean_S))
            for kind, res in r.wide.items()}  # fmt: skip


def _like_for_like_md(table2: dict[str, dict], other: dict[str, dict]) -> str:
    """(a)'s numbers that say what a reduction is made of, on both damping readings."""

    def ratio(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.2f}"

    def lag(t: dict) -> str:
        return " / ".join("n/a" if (x := t["lag_share"][c]) is None else f"{100 * x:.1f} %"
                          for c in ("pid", "vg"))  # fmt: skip

    rows = []
    for reading, tables in (("c per coordinate (Eq. 16, default)", table2),
                            ("n c per module (one damper per platform)", other)):  # fmt: skip
        for k in PATHS:
            t = tables[k]
            rows.append([k, reading, ratio(t["kp_ratio"]), ratio(t["kd_ratio"]), lag(t),
                         red(t["reduction"]), red(t["osc_reduction"]),
                         red(t["matched_reduction"]), red(t["matched_osc_reduction"])])  # fmt: skip
    return (
        "\n**Stiffness, lag and the varying gain.** The oscillation index S_osc is S of "
        "the error after removing each window's straight-line trend (docs/model.md): zero "
        "for a smooth lag. 'lag share' is the part of S that S_osc removes. 'VG mean kp / "
        "PID's' over 1 means the paper's VG is the stiffer servo. 'matched' is VG with PID's "
        "gains at the path's mean |Λ|, so that only the variation of its gains differs. "
        "Both readings of Table 1's dampers (docs/model.md, 'What the damping reading "
        "changes'):\n\n"
        + md_table(["path", "damping", "VG mean kp / PID's", "VG mean kd / PID's",
                    "lag share of S, PID / VG", "VG vs PID (S)", "VG vs PID (S_osc)",
                    "matched VG vs PID (S)", "matched VG vs PID (S_osc)"], rows)
    )  # fmt: skip


LAG_DOMINATED = 0.9
"""A trial whose S is more than 90 % lag slope (S_osc under 10 % of S) is lag-dominated."""


def _lag_text(lags: list[float]) -> str:
    """How many paper-gain trials have an S that is mostly lag slope, and how much of S
    is oscillation in the others."""
    lagging = [x for x in lags if x > LAG_DOMINATED]
    text = (f"in {len(lagging)} of {len(lags)} paper-gain trials more than "
            f"{100 * LAG_DOMINATED:.0f} % of S is lag slope")  # fmt: skip
    others = [1.0 - x for x in lags if x <= LAG_DOMINATED]
    if others:
        text += f"; in the others S_osc is {100 * min(others):.0f}-{100 * max(others):.0f} % of S"
    return text


def _tracking_verdicts(table2: dict[str, dict], other: dict[str, dict],
                       tuned_red: dict[str, float | None]) -> list[Verdict]:  # fmt: skip
    """Experiment 3's rows of the opening table, decided from its numbers."""
    paper = " / ".join(f"{PAPER_REDUCTION[k]:g} %" for k in PATHS)

    def per_path(values: dict[str, float | None]) -> str:
        return ", ".join(f"{k} {red(values[k])}" for k in PATHS)

    def wins(values: dict[str, float | None]) -> list[str]:
        return [k for k in PATHS if values[k] is not None and values[k] > 0]

    s_red = {k: table2[k]["reduction"] for k in PATHS}
    kp = [r for k in PATHS if (r := table2[k]["kp_ratio"]) is not None]
    stiff = bool(kp) and max(kp) > GAIN_TOLERANCE
    lags = [x for k in PATHS for x in table2[k]["lag_share"].values() if x is not None]
    s_wins = wins(s_red)
    if len(s_wins) == len(PATHS):
        v1 = "partly" if stiff else "reproduced"
    else:
        v1 = "partly" if s_wins else "not reproduced"
    reason1 = f"VG's S is lower on {len(s_wins)} of 3 paths"
    if stiff:
        reason1 += (f", but its mean kp is {min(kp):.1f}-{max(kp):.1f}x PID's: mostly "
                    "stiffness, not the varying gain")  # fmt: skip
    if lags:
        reason1 += f"; {_lag_text(lags)}"
    osc = {k: table2[k]["matched_osc_reduction"] for k in PATHS}
    osc_alt = {k: other[k]["matched_osc_reduction"] for k in PATHS}
    osc_wins, alt_wins = wins(osc), wins(osc_alt)
    tuned_wins = wins(tuned_red)
    return [
        verdict("VG lowers mean S against PID with the paper's gains (4.2.1, 4.2.2, 5.2)",
                paper, per_path(s_red), v1, reason1),
        verdict("the varying gain itself suppresses oscillation (VG matched to PID's mean "
                "gains, measured by S_osc)", "yes (the paper's reading of its results)",
                per_path(osc), share_verdict(len(osc_wins), len(PATHS)),
                f"lower S_osc on {', '.join(osc_wins) or 'no path'} with Eq. 16's damping; "
                f"on {', '.join(alt_wins) or 'no path'} with the n c reading (the choice "
                "decides it)" if set(osc_wins) != set(alt_wins) else
                f"lower S_osc on {', '.join(osc_wins) or 'no path'} on both damping readings"),
        verdict("VG beats PID when each is tuned for the path (Table 2's gains 'achieve the "
                "best control performance')", paper, per_path(tuned_red),
                share_verdict(len(tuned_wins), len(PATHS)),
                "equal-budget cross-entropy tuning, the same error bound for both"),
    ]  # fmt: skip


def _tracking_findings(table2: dict[str, dict], other: dict[str, dict],
                       tuned_red: dict[str, float | None]) -> list[str]:  # fmt: skip
    """Experiment 3's sentences for the report's opening paragraph."""
    lags = [x for k in PATHS for x in table2[k]["lag_share"].values() if x is not None]
    kp = [r for k in PATHS if (r := table2[k]["kp_ratio"]) is not None]
    s_wins = [k for k in PATHS if (r := table2[k]["reduction"]) is not None and r > 0]
    osc_wins = [k for k in PATHS if (r := table2[k]["matched_osc_reduction"]) is not None
                and r > 0]  # fmt: skip
    alt_wins = [k for k in PATHS if (r := other[k]["matched_osc_reduction"]) is not None
                and r > 0]  # fmt: skip
    tuned_wins = [k for k in PATHS if (r := tuned_red[k]) is not None and r > 0]
    out = []
    if lags:
        out.append(f"What S measures: {_lag_text(lags)} (the slope of a smooth tracking error "
                   "inside the 40 ms window, which S_osc removes); a lower S there means less "
                   "lag, not less oscillation.")  # fmt: skip
    if kp:
        out.append(
            f"With the paper's gains VG has the lower S on {len(s_wins)} of 3 paths "
            f"({', '.join(s_wins) or 'none'}), but its mean kp is {min(kp):.1f}-{max(kp):.1f}x "
            "PID's: Table 2's k1, k2 were set for the paper's larger |Λ|, so on this model "
            "the comparison is mostly one of stiffness."
        )
    out.append(
        "Like for like (VG with PID's mean gains), VG's S_osc is lower on "
        f"{', '.join(osc_wins) or 'no path'} with Eq. 16's damping and on "
        f"{', '.join(alt_wins) or 'no path'} with the n c reading; after equal-budget tuning "
        f"VG beats PID on {', '.join(tuned_wins) or 'no path'}."
    )
    if osc_wins:
        out.append(
            "Where the claim could still hold: the varying gain does lower oscillation like "
            f"for like on the {', '.join(osc_wins)} of the Eq. 16 arm"
            + (
                "; the three times more damped n c arm "
                + (f"only on the {', '.join(alt_wins)}" if alt_wins else "on no path")
                + ", so it needs an arm light enough to ring under fixed gains."
                if set(alt_wins) < set(osc_wins)
                else "."
            )
        )
    return out


def task_space_run(gains: PIDGains | VGGains, kind: str, sigma_m: float, duration_s: float,
                   seed: int = 0) -> TrialRun:  # fmt: skip
    """One trial of the task-space servo (``error_source="task"``: the error is the tip
    error mapped to the rods, Eq. 4) on the direct drive whose tip sensor has white
    noise of ``sigma_m`` per axis. The noise acts in the loop; the recorded tip, and so
    the run's mean S, is the true one."""
    sim = Simulator(plant=DirectDrive(tip_noise_m=sigma_m, seed=seed))
    ctl = Controller(gains, ServoSettings(error_source="task"))
    return run_series(ctl, default_path(kind), duration_s, simulator=sim)


def chatter(run: TrialRun) -> dict[str, float]:
    """What S at 10 ms hardly sees: the RMS of the tracking error above
    ``CHATTER_CUTOFF_HZ`` (m) and mean S computed from every 1 kHz step (m²); NaN for
    a run that did not complete."""
    if run.result.status != "completed":
        return {"hf_rms": math.nan, "S_1khz": math.nan}
    err = run.columns["x_actual"] - run.columns["x_desired"]
    # over the whole trial, as mean S is: start-up chatter counts (it is often there)
    return {"hf_rms": high_frequency_rms(err, run.plan.rate_hz, skip_s=0.0),
            "S_1khz": float(np.nanmean(fluctuation_index(err)))}  # fmt: skip


def _chatter_conclusions(best, chat) -> list[str]:
    """Does the tuned winner (lower mean S at 10 ms) chatter more than the loser, and do
    tuned gains chatter more than the paper's?"""
    out: list[str] = []
    more: list[str] = []
    matters: list[str] = []
    for kind in PATHS:
        bp, bv = best[kind]["pid"], best[kind]["vg"]
        if bp is None or bv is None:
            continue
        hf = {c: chat.get((kind, c, b.seed), {}).get("hf_rms", math.nan)
              for c, b in (("pid", bp), ("vg", bv))}  # fmt: skip
        if not all(math.isfinite(v) for v in hf.values()):
            continue
        win, lose = ("pid", "vg") if bp.mean_S <= bv.mean_S else ("vg", "pid")
        paper = chat[("table2", kind, win)]["hf_rms"]
        ratio = hf[win] / hf[lose] if hf[lose] > 0 else math.inf
        rms = {"pid": bp.rms_error_m, "vg": bv.rms_error_m}[win]
        share = 100.0 * hf[win] / rms if rms else math.nan
        if hf[win] > hf[lose]:
            more.append(kind)
            if share >= CHATTER_MATTERS_PERCENT:
                matters.append(kind)
        out.append(
            f"Chatter above {CHATTER_CUTOFF_HZ:g} Hz on the {kind}: the tuned winner by mean S "
            f"({win.upper()}) has {hf[win] * 1e6:.3g} µm RMS ({share:.2g}% of its RMS "
            f"tracking error) against {hf[lose] * 1e6:.3g} µm for tuned {lose.upper()} "
            f"({ratio:.3g}×), and {hf[win] / paper:.3g}× what {win.upper()} has with the "
            f"paper's gains ({paper * 1e6:.3g} µm)."
        )
    if more:
        out.append("Tuned winners chatter more than the tuned losers on: " + ", ".join(more)
                   + "; " + (("mean S at 10 ms does not count that motion, and on "
                              + ", ".join(matters) + f" it is at least "
                              f"{CHATTER_MATTERS_PERCENT:g}% of the RMS error, so part of "
                              "the winner's lower S may be chatter that S cannot see.")
                             if matters else
                             f"but everywhere below {CHATTER_MATTERS_PERCENT:g}% of the "
                             "winner's RMS tracking error: too small to change the "
                             "verdict."))  # fmt: skip
    elif out:
        out.append("On no path does the tuned winner chatter more than the loser.")
    return out


def _task_conclusions(task) -> list[str]:
    """One sentence per gain set and noise level for the task-space servo: VG against
    PID on the true tip, per path, beside the noise-free task servo."""
    out = []
    groups = sorted({(which, sigma) for (_, which, sigma) in task if sigma > 0.0},
                    key=lambda g: (g[0] != "paper gains", g[1]))  # fmt: skip
    for which, sigma in groups:
        parts, unstable = [], []
        for (kind, w, sg), v in task.items():
            if (w, sg) != (which, sigma):
                continue
            unstable += [f"{c.upper()} on the {kind}" for c in ("pid", "vg")
                         if v[c].status != "completed"]  # fmt: skip
            clean = task.get((kind, which, 0.0))
            clean_red = _red(_ok_S(clean["pid"]), _ok_S(clean["vg"])) if clean else None
            parts.append(f"{kind} {red(_red(_ok_S(v['pid']), _ok_S(v['vg'])))} (noise-free "
                         f"{red(clean_red)})")  # fmt: skip
        out.append(f"Task-space servo on a tip sensor with {sigma * 1000:g} mm noise, {which}: "
                   "VG's mean-S reduction against PID on the true tip was "
                   + ", ".join(parts)
                   + ("; did not complete (unstable): " + ", ".join(unstable) if unstable
                      else "; every trial completed") + ".")  # fmt: skip
    return out


def _noise_floor(sigma: float, rng: np.random.Generator) -> float:
    """Mean S of noise alone (a tip exactly on the path), 10 s at the 10 ms sampling."""
    from vgc_core import fluctuation_index

    s = fluctuation_index(rng.normal(0.0, sigma, (1000, 3)))
    return float(np.nanmean(s))


def render_section(r: TrackingResults, figures: list[str]) -> Section:
    """The section the report prints, from measured numbers only (``figures``: the PNG
    names ``draw_figures`` wrote), so that a change of wording needs no re-run."""
    return Section(title="Line, circle and spiral tracking: PID vs VG", markdown=_markdown(r),
                   claims=_claims(r), figures=figures, conclusions=_conclusions(r),
                   data=_data(r),
                   verdicts=_tracking_verdicts(r.table2, r.other_damping, r.tuned_reduction),
                   findings=_tracking_findings(r.table2, r.other_damping,
                                               r.tuned_reduction))  # fmt: skip


def _markdown(r: TrackingResults) -> str:
    """The section's text: the gains paragraph, then (a) to (e) in the order of the
    module docstring."""
    return "".join([_gains_md(r), _paper_gains_md(r), _tuned_md(r), _chatter_md(r),
                    _seed_spread_md(r), _cross_path_md(r), _sensor_noise_md(r),
                    _task_space_md(r), _wide_md(r)])  # fmt: skip


def _gains_md(r: TrackingResults) -> str:
    """How the paper's V/m gains become force on our plant, and the trial lengths: our
    choices, stated before any number that depends on them."""
    km = r.force_per_volt
    return (
        "**Gains on our plant.** The paper's gains are used as printed (kp in V/m, ki in "
        "V/(m s), kd in V/(m/s)), on the rod-length error from the encoders; our motor is "
        f"a proportional element with K_m = {km:g} N/V (`DirectDrive`, a documented "
        "choice: the paper gives none), so kp = 200 V/m is a servo rod stiffness of "
        f"{200 * km:.3g} N/m. Trial lengths: "
        + ", ".join(f"{k} {v:g} s" for k, v in r.settings.durations_s.items())
        + " (the paper gives none).\n\n"
    )


def _paper_gains_md(r: TrackingResults) -> str:
    """(a): the paper's gains beside what they become on our arm (VG's kp, kd over the
    trial, and VG matched to PID), since a reduction of S means little without the
    stiffness each servo had."""

    def pid_text(k: str) -> str:
        return _gains_text(paper_gains(k, "pid").to_dict())

    rows = [[k, pid_text(k), _gains_text(paper_gains(k, "vg").to_dict()), sci(t["pid"].mean_S),
             sci(t["vg"].mean_S),
             f"{t['pid'].rms_error_m * 1000:.3f} / {t['vg'].rms_error_m * 1000:.3f}",
             red(t["reduction"]), red(PAPER_REDUCTION[k]),
             f"kp {t['vg'].kp.min:.4g}…{t['vg'].kp.max:.4g}, kd {t['vg'].kd.min:.3g}…"
             f"{t['vg'].kd.max:.3g} (PID {pid_text(k)})",
             f"{red(t['matched_reduction'])} ({_gains_text(t['matched'].to_dict())})"]
            for k, t in r.table2.items()]  # fmt: skip
    table = md_table(["path", "PID gains", "VG gains", "mean S PID (m²)", "mean S VG (m²)",
                      "RMS error PID / VG (mm)", "VG vs PID", "paper", "VG kp, kd over the trial",
                      "VG matched to PID at mean |Λ|: VG vs PID"], rows)  # fmt: skip
    return (
        "### (a) The paper's gains\n\n"
        + table
        + "\nTable 2's k1, k2 were chosen for the paper's |Λ| (tens to hundreds); ours is "
        "smaller (experiment 1), so on our arm they give VG stiffer gains than the PID it is "
        "compared with (the kp, kd column). The last column runs VG with k1 = kp·mean|Λ|, "
        "k2 = kd/mean|Λ| from the same row's PID gains and the path's mean |Λ| under PID: "
        "VG then has PID's gains on average and differs only in how it varies them.\n"
        + _like_for_like_md(r.table2, r.other_damping)
    )


def _tuned_md(r: TrackingResults) -> str:
    """(b): how the tuning was made fair, and every seed's best gains with its chatter,
    so that a reader can check the rules were the same for both controllers."""
    cfg = r.settings
    rows = []
    for kind in PATHS:
        for c in ("pid", "vg"):
            for t in r.tuned[kind][c]:
                rms = "n/a" if t.rms_error_m is None else f"{t.rms_error_m * 1000:.3f}"
                ch = r.chatter.get((kind, c, t.seed), {})
                hf = ch.get("hf_rms", math.nan)
                rows.append([kind, c.upper(), str(t.seed), gains_cell(t), sci(t.mean_S), rms,
                             num(hf * 1e6, 3), sci(ch.get("S_1khz")),
                             f"{t.evaluations}/{t.budget}", sci(t.start_mean_S)])  # fmt: skip
    table = md_table(["path", "controller", "seed", "best gains", "mean S (m²)",
                      "RMS error (mm)", f"chatter > {CHATTER_CUTOFF_HZ:g} Hz, RMS (µm)",
                      "mean S at 1 kHz (m²)", "trials", "mean S at paper gains"],
                     rows)  # fmt: skip
    return (
        "\n### (b) Each controller tuned for the path, equal budget\n\n"
        f"Cross-entropy search in log-gain space (`vgc_core.tuning.tune`), {cfg.budget} "
        f"simulated trials per controller per seed, population {cfg.population}, seeds "
        f"{', '.join(str(s) for s in cfg.seeds)}, the same range rule for both (the paper's "
        f"gains for the path × 10^±{SPAN_DECADES:g}), and the same bound: RMS tracking "
        f"error ≤ {MAX_RMS_ERROR_M * 1000:g} mm. '(edge)' marks a gain that ended at the "
        "upper or lower edge of its range (the optimum may lie beyond).\n\n" + table
    )


def _chatter_md(r: TrackingResults) -> str:
    """(b)'s note on chatter: what S at 10 ms cannot see and how the chatter column is
    measured, with the paper's gains' chatter as the reference."""
    chat = r.chatter
    return (
        f"\n**Chatter.** S samples the error every 10 ms, so it cannot resolve what lies "
        f"above {CHATTER_CUTOFF_HZ:g} Hz (its Nyquist frequency): such motion aliases into S "
        "by the chance of its phase, and a tone at a multiple of 100 Hz vanishes from it. "
        "The chatter column is the RMS of the 3-D tracking error (1 kHz, every step, the "
        "whole trial as for mean S, start-up included) after an ideal FFT high-pass at "
        f"{CHATTER_CUTOFF_HZ:g} Hz "
        "(`vgc_study.metrics.high_frequency_rms`): a distance a user can compare with the "
        "RMS error; mean S at 1 kHz is S with the paper's m = 5 over every control step "
        "(a 5 ms window). Neither is what the tuner minimises (mean S at 10 ms, as the "
        "paper); they are measured afterwards on a re-run of each tuned gain set. With "
        "the paper's gains: "
        + "; ".join(f"{k} PID {num(chat[('table2', k, 'pid')]['hf_rms'] * 1e6, 3)} µm, VG "
                    f"{num(chat[('table2', k, 'vg')]['hf_rms'] * 1e6, 3)} µm" for k in PATHS)
        + ".\n"
    )  # fmt: skip


def _seed_spread_md(r: TrackingResults) -> str:
    """(b)'s summary: the spread of mean S over seeds beside the best-of-seeds
    reduction, since one seed's winner could be luck."""
    summary = []
    for kind in PATHS:
        spread = {}
        for c in ("pid", "vg"):
            vals = [t.mean_S for t in r.tuned[kind][c] if t.mean_S is not None]
            spread[c] = f"{sci(min(vals))} … {sci(max(vals))}" if vals else "n/a"
        sr = r.seed_reductions[kind]
        rng_text = f"{red(min(sr))} … {red(max(sr))}" if sr else "n/a"
        summary.append([kind, spread["pid"], spread["vg"], red(r.tuned_reduction[kind]),
                        rng_text, red(PAPER_REDUCTION[kind])])  # fmt: skip
    table = md_table(["path", "mean S PID over seeds", "mean S VG over seeds",
                      "VG vs PID (best of seeds)", "VG vs PID per seed", "paper"],
                     summary)  # fmt: skip
    return (
        "\nSpread over seeds and the reduction of the best VG against the best PID "
        "(and seed by seed):\n\n" + table
    )


def _cross_path_md(r: TrackingResults) -> str:
    """(c): gains tuned on one path run on every path, with each ratio to the gains
    tuned there, which says whether a tuned winner only fits its own path."""
    rows = []
    for src in PATHS:
        for on in PATHS:
            row = r.cross[(src, on)]
            ratio = transfer_ratios(r.cross, src, on)
            rows.append([src, on, sci(row["pid"]), sci(row["vg"]),
                         red(_red(row["pid"], row["vg"])), num(ratio.get("pid"), 3),
                         num(ratio.get("vg"), 3)])  # fmt: skip
    table = md_table(["tuned on", "run on", "mean S PID", "mean S VG", "VG vs PID",
                      "PID ÷ own", "VG ÷ own"], rows)  # fmt: skip
    return (
        "\n### (c) Tuned on one path, run on another\n\nMean S (m²) of the best "
        "gains of (b); the last columns divide by the mean S of the gains tuned on "
        "the path they run on (1 = as good as tuning there).\n\n" + table
    )


def _sensor_noise_md(r: TrackingResults) -> str:
    """(d): mean S as a noisy EM tracker would measure it (the paper's instrument),
    beside what the noise alone gives, so the reader sees when noise hides a result."""
    rows = [[f"{kind}, {'paper gains' if which == 'table2' else 'tuned'}",
             f"{sigma * 1000:g} mm", sci(v.get("pid")), sci(v.get("vg")),
             red(_red(v.get("pid"), v.get("vg")))]
            for (which, kind, sigma), v in r.noise.items()]  # fmt: skip
    table = md_table(["trial", "σ", "measured mean S PID", "measured mean S VG",
                      "VG vs PID"], rows)  # fmt: skip
    return (
        "\n### (d) Tip-sensor noise\n\nWhite Gaussian noise of σ per axis added to the "
        "measured tip before S is computed (the paper measured S with an EM tracker). The "
        "servo closes its loop on the rod encoders, so the noise changes the measurement, "
        "not the motion. Noise alone (tip exactly on the path) gives mean S of "
        + ", ".join(f"{sci(v)} m² at σ = {s * 1000:g} mm" for s, v in r.noise_floor.items())
        + ".\n\n"
        + table
    )


def _task_space_md(r: TrackingResults) -> str:
    """(d)'s second half: a servo that closes its loop on the noisy tip, where the noise
    changes the motion itself (S on the true tip)."""
    rows = []
    for (kind, which, sigma), v in r.task.items():
        p_, g_ = v["pid"], v["vg"]
        rows.append([f"{kind}, {which}", f"{sigma * 1000:g} mm",
                     f"{p_.status} / {g_.status}", sci(p_.mean_S), sci(g_.mean_S),
                     _mm(p_.rms_error_m) + " / " + _mm(g_.rms_error_m),
                     red(_red(_ok_S(p_), _ok_S(g_)))])  # fmt: skip
    table = md_table(["trial (task-space servo)", "σ", "status PID / VG",
                      "mean S PID (m², true tip)", "mean S VG (m², true tip)",
                      "RMS error PID / VG (mm)", "VG vs PID"], rows)  # fmt: skip
    return (
        "\n**Feedback from a noisy tip sensor (task-space servo).** The same controllers "
        'with `ServoSettings(error_source="task")`: the servo\'s error is the measured '
        "tip error mapped to the rods (dl = J_lψ J_xψ⁺ (x_desired − x_measured)), and the "
        "direct drive's `tip_noise_m` adds white noise of σ per axis to the tip it "
        "measures, every 1 ms step (a sensor as fast as the loop, without the latency of a "
        "real tracker). 'tuned in (b)' are the gains tuned for the encoder servo, not "
        "re-tuned for this one. Mean S and RMS error are of the TRUE tip. 'completed' = the trial "
        "ran to its end (a diverging one is aborted by the loop's error limit).\n\n" + table
    )


def _wide_md(r: TrackingResults) -> str:
    """(e): the re-tuning with a wider range where (b)'s best gains hit its edge, beside
    the same seed at the usual range, since an edge means the optimum may lie beyond."""
    head = "\n### (e) Wider search range where (b) hit its edge\n\n"
    if r.quick:
        return head + ("Skipped in the quick run (the full run re-tunes each path whose best "
                       f"gains in (b) sit at the edge of the range with ±{WIDE_SPAN_DECADES:g} "
                       "decades).\n")  # fmt: skip
    if not r.wide:
        return head + "No best gain of (b) sits at the edge of its range; nothing re-tuned.\n"
    rows = []
    for kind, res in r.wide.items():
        narrow = {c: r.tuned[kind][c][0] for c in ("pid", "vg")}
        wider = {c: res[c][0] for c in ("pid", "vg")}
        for span, rr in ((SPAN_DECADES, narrow), (WIDE_SPAN_DECADES, wider)):
            rows.append([kind, f"±{span:g}", _edge_gains(rr["pid"]), sci(rr["pid"].mean_S),
                         _edge_gains(rr["vg"]), sci(rr["vg"].mean_S),
                         red(_red(rr["pid"].mean_S, rr["vg"].mean_S))])  # fmt: skip
    table = md_table(["path", "range (decades)", "PID best gains", "mean S PID (m²)",
                      "VG best gains", "mean S VG (m²)", "VG vs PID"], rows)  # fmt: skip
    rules = (
        f"Each path whose best gains in (b) sit at the edge was tuned again for BOTH "
        f"controllers with the paper's gains × 10^±{WIDE_SPAN_DECADES:g}, the same budget "
        f"({r.settings.budget} trials), search, error bound and seed {r.settings.seeds[0]}; "
        f"beside it the same seed's result at ±{SPAN_DECADES:g}.\n\n"
    )
    return head + rules + table


def _claims(r: TrackingResults) -> list[Claim]:
    """The claims table's rows: each of the paper's reductions at its gains and at our
    tuned best, and whether Table 2's gains are the best, as the paper says."""
    claims = []
    for kind in PATHS:
        t = r.table2[kind]
        claims.append(claim(
            f"VG cuts mean S on the {kind}, paper's gains ({PAPER_WHERE[kind]})",
            f"{PAPER_REDUCTION[kind]}%" + (" ('up to')" if kind == "spiral" else ""),
            red(t["reduction"]),
            points_apart(t["reduction"], PAPER_REDUCTION[kind]),
            f"mean S PID {sci(t['pid'].mean_S)}, VG {sci(t['vg'].mean_S)} m²"
            + ("; the paper's spiral is the real robot, ours is simulated and its size is "
               "our choice" if kind == "spiral" else "")))  # fmt: skip
    for kind in PATHS:
        sr = r.seed_reductions[kind]
        claims.append(claim(
            f"VG cuts mean S on the {kind}, each controller at its best (equal-budget tuning)",
            f"{PAPER_REDUCTION[kind]}% (Table 2's gains 'achieve the best control performance')",
            red(r.tuned_reduction[kind]),
            points_apart(r.tuned_reduction[kind], PAPER_REDUCTION[kind]),
            f"per seed {red(min(sr))} … {red(max(sr))}" if sr
            else "no qualifying run"))  # fmt: skip
    where = {"line": "Table 2", "circle": "Table 2", "spiral": "Sec. 5.2"}
    for kind in PATHS:
        for c in ("pid", "vg"):
            paper = paper_gains(kind, c).to_dict()
            b = r.best[kind][c]
            t2 = r.table2[kind][c].mean_S
            claims.append(claim(
                f"{where[kind]} {c.upper()} gains for the {kind} are the best (min S)",
                _gains_text(paper), "no qualifying run" if b is None else _gains_text(b.gains),
                "n/a" if b is None else _ratio_text(b.gains, paper),
                "n/a" if b is None or not t2 else
                f"paper's gains give {t2 / b.mean_S:.3g}× the tuned mean S"
                + (f"; at the edge of the range: {', '.join(edge_names(b))}" if b.at_bounds
                   else "")))  # fmt: skip
    return claims


def _conclusions(r: TrackingResults) -> list[str]:
    """The section's conclusions, each sentence chosen by the measured numbers."""
    return (_reduction_conclusions(r) + _transfer_and_noise_conclusions(r)
            + _chatter_conclusions(r.best, r.chatter) + _task_conclusions(r.task)
            + _wide_conclusions(r))  # fmt: skip


def _reduction_conclusions(r: TrackingResults) -> list[str]:
    """(a) and (b): who wins at the paper's gains, matched, and tuned, and which tuned
    gains sit at the edge of the search range (the verdict may change beyond it)."""
    t2, cfg, tuned_red = r.table2, r.settings, r.tuned_reduction
    out = [f"With the paper's gains, {_verdict(t2[k]['reduction'], k)} (paper "
           f"{PAPER_REDUCTION[k]}%)." for k in PATHS]  # fmt: skip
    out += [f"With VG's k1, k2 matched to the paper's PID gains at the mean |Λ| of the {k} "
            f"({t2[k]['lambda_mean']:.3g}), "
            + _verdict(t2[k]["matched_reduction"], k).replace(f" on the {k}", "") + "."
            for k in PATHS]  # fmt: skip
    out += [f"After equal-budget tuning ({len(cfg.seeds)} seed(s) × {cfg.budget} "
            f"trials per controller), {_verdict(tuned_red[k], k)}." for k in PATHS]  # fmt: skip
    lost = [k for k in PATHS if tuned_red[k] is not None and tuned_red[k] < 0]
    if lost:
        out.append("PID beat VG after equal-budget tuning on: " + ", ".join(lost) + ".")
    edges = [f"{k} {c.upper()} ({', '.join(edge_names(b))})" for k in PATHS
             for c in ("pid", "vg") if (b := r.best[k][c]) is not None and b.at_bounds]  # fmt: skip
    if edges:
        out.append("Tuned gains at the edge of the search range (the optimum may lie "
                   "outside it): " + "; ".join(edges) + ".")  # fmt: skip
    return out


def _transfer_and_noise_conclusions(r: TrackingResults) -> list[str]:
    """(c) and (d): whose tuned gains transfer better to other paths, and whether a
    tip sensor as noisy as an EM tracker could resolve the paper's reductions."""
    out = []
    penalty = transfer_penalties(r.cross)
    if penalty["pid"] and penalty["vg"]:
        gp = float(np.exp(np.mean(np.log(penalty["pid"]))))
        gv = float(np.exp(np.mean(np.log(penalty["vg"]))))
        better = "VG's" if gv < gp else "PID's"
        out.append(
            f"Gains tuned on one path and run on another gave on average {gp:.3g}× (PID) and "
            f"{gv:.3g}× (VG) the mean S of gains tuned there (geometric mean over "
            f"{len(penalty['vg'])} pairs): {better} gains transferred better."
        )
    big = max(NOISE_LEVELS_M)
    noisy = noisy_reductions(r)
    clean_max = max((t[c].mean_S or 0.0) for t in r.table2.values() for c in ("pid", "vg"))
    floor = r.noise_floor[big]
    out.append(
        f"Measured through a tip sensor with {big * 1000:g} mm noise, the reductions with the "
        "paper's gains become " + ", ".join(f"{k} {red(noisy[k])}" for k in PATHS)
        + " (noise-free: " + ", ".join(f"{k} {red(r.table2[k]['reduction'])}" for k in PATHS)
        + f"); the noise alone gives mean S {sci(floor)} m², "
        + ("more than any noise-free trial here, so such a sensor could not resolve the "
           "difference." if floor > clean_max else "below the noise-free values.")
    )  # fmt: skip
    return out


def _wide_conclusions(r: TrackingResults) -> list[str]:
    """(e): whether the verdict of (b) survives a wider search range, per re-tuned path."""
    out = []
    for kind, (narrow, wider) in wide_reductions(r).items():
        res = r.wide[kind]
        edges = [f"{c.upper()} {', '.join(edge_names(res[c][0]))}" for c in ("pid", "vg")
                 if res[c][0].at_bounds]  # fmt: skip
        same = narrow is not None and wider is not None and (narrow >= 0) == (wider >= 0)
        out.append(
            f"Re-tuned on the {kind} with ±{WIDE_SPAN_DECADES:g} decades (seed "
            f"{r.settings.seeds[0]}): {_verdict(wider, kind)} (±{SPAN_DECADES:g}: "
            f"{red(narrow)}); " + ("the verdict is unchanged" if same else "the verdict CHANGES")
            + (f"; still at the edge: {'; '.join(edges)}" if edges else "") + "."
        )  # fmt: skip
    return out


def _data(r: TrackingResults) -> dict[str, object]:
    """``Section["data"]``: the numbers behind the text, for tests and reuse (keys as
    before the results were a dataclass)."""
    pc = ("pid", "vg")
    other = r.other_damping
    return {
        "table2_reduction": {k: r.table2[k]["reduction"] for k in PATHS},
        "matched_reduction": {k: r.table2[k]["matched_reduction"] for k in PATHS},
        "tuned_reduction": r.tuned_reduction, "seed_reductions": r.seed_reductions,
        "best_gains": {k: {c: (b.gains if (b := r.best[k][c]) else None) for c in pc}
                       for k in PATHS},
        "budget": r.settings.budget, "seeds": list(r.settings.seeds),
        "evaluations": {k: {c: [t.evaluations for t in r.tuned[k][c]] for c in pc}
                        for k in PATHS},
        "noise_floor": r.noise_floor, "noisy_reduction_table2": noisy_reductions(r),
        "chatter": {"/".join(map(str, k)): v for k, v in r.chatter.items()},
        "task_space": {f"{k}/{w}/{sg:g}": {c: t.to_dict() for c, t in v.items()}
                       for (k, w, sg), v in r.task.items()},
        "wide_span_reduction": wide_reductions(r),
        "matched_osc_reduction": {k: r.table2[k]["matched_osc_reduction"] for k in PATHS},
        "kp_ratio": {k: r.table2[k]["kp_ratio"] for k in PATHS},
        "other_damping": {k: {key: other[k][key] for key in (
            "reduction", "osc_reduction", "matched_reduction", "matched_osc_reduction",
            "kp_ratio")} for k in PATHS},
    }  # fmt: skip
