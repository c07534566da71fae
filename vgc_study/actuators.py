"""Does the tip oscillate more where |Lambda| is large, and does that depend on the plant?

The paper's premise for the VG law is that a fixed-gain servo makes the tip fluctuate
more where the velocity sensitivity |Lambda| is high. This experiment runs one
fixed-gain PID on the paper's line and circle for every actuator model in
``vgc_core.plants`` (the paper's direct drive; the two-mass drive; the two-mass drive
with each non-ideality on its own) and two arm dampings (Table 1, and x0.01), and
measures how S(k) follows |Lambda|(k): the rank correlation over the moving part of
the trial, and the ratio of mean S in the top third of |Lambda| to the bottom third.

Gains: Table 2's PID makes the two-mass loop unstable (docs/model.md), so every plant
runs the *same* gains, a tenth of Table 2's for the path (stable on all of them); the
direct drive also runs Table 2's own gains for reference. Nothing is tuned to the
result; the numbers are reported as they come out.

Second half (the issue's question): for a few plants -- the direct drive and the
two-mass drive, each with Table 1's arm damping and with x0.01, and the variant(s)
with the strongest rho in the first half -- PID and VG are each tuned on the line and
the circle by ``tracking.tune_fairly`` (the same search, range rule, RMS-error bound
and budget for both), and VG's mean-S reduction after tuning is set beside rho. A
plant shows the paper's phenomenon when both hold on a path: (i) rho >
``CORRELATION_HOLDS`` and (ii) tuned VG has the lower mean S (``plant_verdicts``).

Contract: ``run(quick, figures_dir, *, seed) -> Section`` (``vgc_study.contract``).
``run`` is ``measure`` (every trial and tuning, into a frozen ``ActuatorsResults``)
followed by ``draw_figures`` and ``render_section`` (text, claims, conclusions and data
from those numbers only, one function per subsection), so that wording can change and
be tested without the minutes of simulation.
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass

import numpy as np

from vgc_core import (
    ArmDynamics,
    Controller,
    ControlLoop,
    DirectDrive,
    PIDGains,
    ServoSettings,
    Simulator,
    TwoMassDrive,
    fluctuation_index,
    plan_trial,
    sample_stride,
)
from vgc_core.cluster import run_batch
from vgc_core.defaults import DEFAULT_DURATION_S, paper_gains
from vgc_core.paths import default_path
from vgc_core.plants import Plant
from vgc_core.tuning import SPAN_DECADES

from .contract import (
    Claim,
    Section,
    Verdict,
    claim,
    md_table,
    num,
    red,
    reduction_percent,
    sci,
    share_verdict,
    verdict,
)
from .figures import pyplot, save
from .tracking import (
    MAX_RMS_ERROR_M,
    PAPER_REDUCTION,
    WIDE_SPAN_DECADES,
    gains_cell,
    tune_fairly,
)

SKIP_S = 0.5
"""Start-up transient left out of the statistics, s."""
CORRELATION_HOLDS = 0.3
"""Rank correlation S vs |Lambda| above which we say S grows with |Lambda|."""


@dataclass(frozen=True)
class Variant:
    name: str
    plant: Plant
    error_source: str = "encoder"


def _variants() -> list[Variant]:
    """Each non-ideality alone at a typical magnitude (docs/model.md's table)."""
    return [
        Variant("direct", DirectDrive()),
        Variant("two_mass", TwoMassDrive()),
        Variant("two_mass+friction 5 N (x1.3 stiction)",
                TwoMassDrive(friction_n=5.0, stiction_ratio=1.3)),
        Variant("two_mass+backlash 30 um", TwoMassDrive(backlash_m=30e-6)),
        Variant("two_mass+encoder 2.048e6 /m", TwoMassDrive(encoder_counts_per_m=2.048e6)),
        Variant("two_mass+disturbance 3 N @ 2 Hz", TwoMassDrive(disturbance_n=3.0)),
        Variant("two_mass+tip noise 0.1 mm (task servo)", TwoMassDrive(tip_noise_m=1e-4),
                "task"),
    ]  # fmt: skip


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def _trial(sim: Simulator, ctl: Controller, plan) -> dict[str, object]:
    blocks: list = []
    loop = ControlLoop(sim, ctl, plan)
    loop.subscribe(blocks.append)
    result = loop.run()
    err = np.concatenate([b.tracking_error for b in blocks])
    lam = np.concatenate([b.lambda_norm for b in blocks])
    t = np.concatenate([b.t for b in blocks])
    stride = sample_stride(plan.dt)
    s = fluctuation_index(err[::stride])
    lam_s, t_s = lam[::stride], t[::stride]
    ok = np.isfinite(s) & (t_s >= SKIP_S)
    rms = float(np.sqrt(np.mean(np.sum(err * err, axis=1)))) if err.size else float("nan")
    out: dict[str, object] = {"status": result.status, "t": t_s, "S": s, "lam": lam_s,
                              "rms": rms}  # fmt: skip
    if result.status != "completed" or ok.sum() < 10:
        out.update(rho=float("nan"), ratio=float("nan"), mean_S=float("nan"))
        return out
    sv, lv = s[ok], lam_s[ok]
    lo, hi = np.quantile(lv, [1 / 3, 2 / 3])
    low, high = sv[lv <= lo].mean(), sv[lv >= hi].mean()
    out.update(rho=_spearman(sv, lv), ratio=float(high / low) if low > 0 else float("nan"),
               mean_S=float(sv.mean()), lam_range=(float(lv.min()), float(lv.max())))  # fmt: skip
    return out


@dataclass(frozen=True)
class Settings:
    """Trial lengths and the tuning budget of the second half."""

    durations_s: dict[str, float]
    first_half_s: float | None
    """Cap on the first half's trial length (None: the paths' default lengths)."""
    budget: int
    """Simulated trials per controller, per plant, per path (one seed)."""
    population: int
    extra_variants: int
    """How many first-half variants with the strongest rho are tuned as well."""


def settings(quick: bool) -> Settings:
    """Full: 10 s trials, 192 trials per controller (under ~8 min on 2 cores).
    Quick: a pipeline check (3 s trials, 8 trials)."""
    if quick:
        return Settings({"line": 3.0, "circle": 3.0}, 6.0, 8, 8, 1)
    return Settings({k: DEFAULT_DURATION_S[k] for k in PATHS}, None, 192, 16, 2)


PATHS = ("line", "circle")
FIXED_CASES = (("direct", 1.0), ("direct", 0.01), ("two_mass", 1.0), ("two_mass", 0.01))
"""(variant name, arm damping scale) always tuned in the second half."""


def _label(name: str, scale: float) -> str:
    return f"{name}, arm damping x{scale:g}"


def strongest_cases(rows: list[dict[str, object]], n: int,
                    exclude: tuple[tuple[str, float], ...] = FIXED_CASES
                    ) -> list[tuple[str, float]]:  # fmt: skip
    """The ``n`` (variant, damping) pairs of the first half with the highest rho on
    either path, leaving out ``exclude`` and the Table 2 reference rows."""
    best: dict[tuple[str, float], float] = {}
    for r in rows:
        key = (str(r["plant"]), float(r["damping_scale"]))
        rho = float(r["rho"])
        if key in exclude or "Table 2" in key[0] or not np.isfinite(rho):
            continue
        best[key] = max(best.get(key, -math.inf), rho)
    return sorted(best, key=lambda k: -best[k])[:n]


def plant_verdicts(results: list[dict[str, object]],
                   threshold: float = CORRELATION_HOLDS) -> list[str]:  # fmt: skip
    """Sentences, one per plant, then one naming the plants where both conditions
    hold on some path, or saying plainly that none does.

    Each result: {"plant": label, "path": str, "rho": float, "reduction": % or None
    (VG's mean-S reduction against PID after equal-budget tuning)}, optionally
    "qualified": {"pid": bool, "vg": bool} (which controller found a gain set within
    the error bound) and "lam_range": (min, max) of |Lambda| over the trial."""
    by_plant: dict[str, list[dict[str, object]]] = {}
    for r in results:
        by_plant.setdefault(str(r["plant"]), []).append(r)
    out, both = [], []
    for plant, rs in by_plant.items():
        parts = []
        for r in rs:
            rho, reduction = float(r["rho"]), r["reduction"]
            i = bool(np.isfinite(rho) and rho > threshold)
            ii = reduction is not None and float(reduction) > 0
            if i and ii:
                both.append(f"{plant} on the {r['path']}")
            q = r.get("qualified") or {}
            found = [c.upper() for c in ("pid", "vg") if q.get(c)]
            if reduction is not None:
                red_text = f"VG vs PID mean S {red(float(reduction))}"
            elif len(found) == 1:
                red_text = f"only {found[0]} found gains within the error bound"
            else:
                red_text = "neither controller found gains within the error bound"
            lam = r.get("lam_range")
            span = f" (|Lambda| {lam[0]:.3g}-{lam[1]:.3g})" if lam else ""
            parts.append(f"on the {r['path']}{span} (i) rho = {rho:.2f}, "
                         f"{'above' if i else 'not above'} {threshold:g}, and (ii) after "
                         f"tuning {red_text}")  # fmt: skip
        out.append(f"{plant}: " + "; ".join(parts) + ".")
    if both:
        out.append("Both conditions (tip oscillation growing with |Lambda| under fixed "
                   "gains, and VG reducing mean S after fair tuning) hold for: "
                   + "; ".join(both) + ".")  # fmt: skip
    else:
        out.append("In none of the plants tried do both conditions hold (tip oscillation "
                   "growing with |Lambda| under fixed gains, and VG reducing mean S after "
                   "fair tuning): the paper's phenomenon did not appear.")  # fmt: skip
    return out


def _holds(t: dict[str, object], threshold: float = CORRELATION_HOLDS) -> bool:
    """Both conditions on one plant and path: rho above the threshold, VG lower S."""
    rho, reduction = float(t["rho"]), t["reduction"]
    return bool(np.isfinite(rho) and rho > threshold and reduction is not None
                and float(reduction) > 0)  # fmt: skip


def _paper_gains_qualify(sim: Simulator, servo: ServoSettings, plan) -> dict[str, bool]:
    """Whether the paper's gains for the path (the search's start) stay finite within
    the RMS-error bound on this plant."""
    kind = plan.path.kind
    ctrls = [Controller(paper_gains(kind, c), servo) for c in ("pid", "vg")]
    sc = run_batch(sim, ctrls, plan, sample_stride(plan.dt))
    return {c: bool(s[3] == 1.0 and np.isfinite(s[0]) and s[1] <= MAX_RMS_ERROR_M)
            for c, s in zip(("pid", "vg"), sc, strict=True)}  # fmt: skip


def _tuned_case(v: Variant, scale: float, path_kind: str, cfg: Settings, seed: int,
                span_decades: float = SPAN_DECADES) -> dict[str, object]:  # fmt: skip
    sim = Simulator(dynamics=ArmDynamics(damping_scale=scale), plant=v.plant)
    servo = ServoSettings(error_source=v.error_source)
    dur = cfg.durations_s[path_kind]
    res = tune_fairly(path_kind, dur, cfg.budget, (seed,), population=cfg.population,
                      simulator=sim, servo=servo, span_decades=span_decades)  # fmt: skip
    best = {c: res[c][0] for c in ("pid", "vg")}
    s_pid, s_vg = best["pid"].mean_S, best["vg"].mean_S
    red = reduction_percent(s_pid, s_vg) if s_pid and s_vg is not None else None
    plan = plan_trial(sim.geometry, default_path(path_kind), 1000.0, dur)
    rho_tuned = float("nan")
    if s_pid is not None:  # rho again, under the tuned fixed PID
        tuned_pid = Controller(PIDGains(**best["pid"].gains), servo)
        rho_tuned = float(_trial(Simulator(dynamics=sim.dynamics, plant=v.plant),
                                 tuned_pid, plan)["rho"])  # fmt: skip
    return {"best": best, "reduction": red, "rho_tuned_pid": rho_tuned,
            "qualified": {c: best[c].mean_S is not None for c in best},
            "paper_qualifies": _paper_gains_qualify(sim, servo, plan)}  # fmt: skip


@dataclass(frozen=True)
class ActuatorsResults:
    """Every number experiment 4 reports, measured by ``measure`` and only read by the
    rendering functions, so that the text can change without re-running the trials
    and the tuning."""

    settings: Settings
    """Trial lengths (s), tuning budget (trials per controller), population, extra variants."""
    quick: bool
    """True for the quick pipeline check, which skips the re-tuning at the wide range."""
    seed: int
    """Seed of the tuner (the plants' own noise keeps its default seed)."""
    rows: list[dict[str, object]]
    """(a) per path, arm damping and plant: path, damping_scale (-), plant, kp (V/m),
    status, rho (-), rms_mm (RMS tracking error, mm), ratio (-), mean_S (m²)."""
    series: dict[tuple[str, str, float], dict[str, object]]
    """(a) per (path, variant name, damping scale): ``_trial``'s dict: t (s), S (m²) and
    lam (|Λ|, -) every 10 ms, rms (m), rho, ratio (-), mean_S (m²), lam_range (-)."""
    cases: list[tuple[str, float]]
    """(b) the (variant name, damping scale) pairs tuned: ``FIXED_CASES``, then the
    first-half variants with the strongest rho (``strongest_cases``)."""
    tuned: list[dict[str, object]]
    """(b) per case and path: ``_tuned_case``'s dict (best TuneResults, reduction in %,
    rho_tuned_pid, qualified, paper_qualifies) with plant (label), name, scale, path,
    and rho and lam_range of (a)."""
    wide: dict[int, dict[str, object]]
    """(b) per index into ``tuned`` of a case where both conditions hold: ``_tuned_case``
    again at ±``WIDE_SPAN_DECADES`` (full run only; empty if quick)."""


def run(quick: bool, figures_dir: pathlib.Path, *, seed: int = 0) -> Section:
    """Run the experiment; figures go to ``figures_dir``. ``quick`` shortens trials and
    tuning; ``seed`` seeds the tuner (the plants' own noise keeps its default seed)."""
    results = measure(quick, seed=seed)
    return render_section(results, draw_figures(results, pathlib.Path(figures_dir)))


def measure(quick: bool, *, seed: int = 0) -> ActuatorsResults:
    """Run every fixed-gain trial and tuning of the experiment and keep the numbers.
    Nothing here writes text or files, so the rendering can be read and tested on its
    own. One set of plants serves every step, in a fixed order, as a plant's own noise
    carries on from one trial to the next."""
    cfg = settings(quick)
    variants = {v.name: v for v in _variants()}
    rows, series = _measure_fixed_gains(cfg, variants)
    cases = list(FIXED_CASES) + strongest_cases(rows, cfg.extra_variants)
    tuned = _measure_tuned(cfg, variants, cases=cases, rows=rows, series=series, seed=seed)
    wide = {} if quick else _measure_wide(cfg, variants, tuned, seed=seed)
    return ActuatorsResults(settings=cfg, quick=quick, seed=seed, rows=rows, series=series,
                            cases=cases, tuned=tuned, wide=wide)  # fmt: skip


def _measure_fixed_gains(
    cfg: Settings, variants: dict[str, Variant]
) -> tuple[list[dict[str, object]], dict[tuple[str, str, float], dict[str, object]]]:
    """(a): one fixed-gain PID trial per path, arm damping and plant (a tenth of Table
    2's gains; Table 2's own on the direct drive for reference), so that S can be set
    against |Λ| with nothing tuned. Returns the table's rows and the trials' signals."""
    rows: list[dict[str, object]] = []
    series: dict[tuple[str, str, float], dict[str, object]] = {}
    for path_kind in PATHS:
        duration = DEFAULT_DURATION_S.get(path_kind, 10.0)
        if cfg.first_half_s is not None:
            duration = min(duration, cfg.first_half_s)
        plan = plan_trial(Simulator().geometry, default_path(path_kind), 1000.0, duration)
        table2 = paper_gains(path_kind, "pid")
        tenth = PIDGains(kp=table2.kp / 10, ki=table2.ki / 10, kd=table2.kd / 10)
        for scale in (1.0, 0.01):
            dyn = ArmDynamics(damping_scale=scale)
            runs = [(v, tenth) for v in variants.values()]
            runs.insert(0, (Variant("direct, Table 2 gains", DirectDrive()), table2))
            for v, gains in runs:
                ctl = Controller(gains, ServoSettings(error_source=v.error_source))
                r = _trial(Simulator(dynamics=dyn, plant=v.plant), ctl, plan)
                series[(path_kind, v.name, scale)] = r
                rows.append({"path": path_kind, "damping_scale": scale, "plant": v.name,
                             "kp": gains.kp, "status": r["status"], "rho": r["rho"],
                             "rms_mm": 1000 * r["rms"],
                             "ratio": r["ratio"], "mean_S": r["mean_S"]})  # fmt: skip
    return rows, series


def _measure_tuned(
    cfg: Settings, variants: dict[str, Variant], *, cases: list[tuple[str, float]],
    rows: list[dict[str, object]], series: dict[tuple[str, str, float], dict[str, object]],
    seed: int,
) -> list[dict[str, object]]:  # fmt: skip
    """(b): PID and VG tuned fairly on each case and path, each result carrying the rho
    and |Λ| span of its (a) trial, so that the verdict can set the two side by side."""
    rho_of = {(r["plant"], r["damping_scale"], r["path"]): r["rho"] for r in rows}
    tuned: list[dict[str, object]] = []
    for name, scale in cases:
        for path_kind in PATHS:
            t = _tuned_case(variants[name], scale, path_kind, cfg, seed)
            t.update(plant=_label(name, scale), name=name, scale=scale, path=path_kind,
                     rho=float(rho_of[(name, scale, path_kind)]),
                     lam_range=series[(path_kind, name, scale)].get("lam_range"))  # fmt: skip
            tuned.append(t)
    return tuned


def _measure_wide(
    cfg: Settings, variants: dict[str, Variant], tuned: list[dict[str, object]], *, seed: int
) -> dict[int, dict[str, object]]:
    """(b), full run only: every case where both conditions hold tuned again with
    ``WIDE_SPAN_DECADES`` (as experiment 3(e)), since the one win might come from the
    range's edge. Keyed by the case's index in ``tuned``."""
    return {i: _tuned_case(variants[str(t["name"])], float(t["scale"]), str(t["path"]), cfg,
                           seed, WIDE_SPAN_DECADES)
            for i, t in enumerate(tuned) if _holds(t)}  # fmt: skip


def draw_figures(r: ActuatorsResults, figures_dir: pathlib.Path) -> list[str]:
    """Write S(k) and |Λ|(k) per path, then the per-plant verdict, as PNGs under
    ``figures_dir``; returns the file names in order, as ``Section["figures"]`` lists them."""
    return [*_figures(r.series, figures_dir), _verdict_figure(r.tuned, figures_dir)]


def render_section(r: ActuatorsResults, figures: list[str]) -> Section:
    """The section the report prints, from measured numbers only (``figures``: the PNG
    names ``draw_figures`` wrote), so that a change of wording needs no re-run."""
    return Section(
        title="Does tip oscillation grow with |Lambda|, and does tuned VG win? Per plant",
        markdown=_markdown(r),
        claims=_claims(r),
        figures=figures,
        conclusions=_conclusions(r),
        verdicts=_verdicts(r),
        findings=_findings(r),
        data=_data(r),
    )


def _both(r: ActuatorsResults) -> list[tuple[int, dict[str, object]]]:
    """The tuned cases (with their index in ``r.tuned``) where both conditions hold at
    the usual range: the ones the full run re-tunes wider."""
    return [(i, t) for i, t in enumerate(r.tuned) if _holds(t)]


def _wide_reduction(r: ActuatorsResults, i: int) -> object:
    """VG's mean-S reduction (%, or None) of case ``i`` re-tuned at the wide range;
    None where it was not re-tuned."""
    return r.wide[i]["reduction"] if i in r.wide else None


def _holding(r: ActuatorsResults) -> list[dict[str, object]]:
    """The cases where both conditions hold, judged on the wide range's reduction where
    the case was re-tuned there (a win that does not survive it does not count)."""
    out = []
    for i, t in _both(r):
        reduction = r.wide[i]["reduction"] if i in r.wide else t["reduction"]
        if reduction is not None and float(reduction) > 0:
            out.append(t)
    return out


def _markdown(r: ActuatorsResults) -> str:
    """The section's text: (a) the fixed-gain table, (b) the tuned table, and the
    re-tuning at the wide range where both conditions held."""
    return _fixed_gains_md(r) + _tuned_md(r) + _wide_md(r)


def _wide_md(r: ActuatorsResults) -> str:
    """Where both conditions hold: the same case re-tuned at ±``WIDE_SPAN_DECADES``
    (a note in the quick run, which skips it), since a win might sit at the range's edge."""
    both = _both(r)
    if not both:
        return ""
    if r.quick:
        return (
            "\n\nThe full run re-tunes every plant and path where both conditions "
            f"hold with ±{WIDE_SPAN_DECADES:g} decades; skipped in the quick run.\n"
        )
    rows = []
    for i, t in both:
        w = r.wide[i]
        best = w["best"]
        rows.append([t["plant"], t["path"], red(t["reduction"]), red(w["reduction"]),
                     gains_cell(best["pid"], 3), gains_cell(best["vg"], 3)])  # fmt: skip
    return ("\n\nWhere both conditions hold, PID and VG re-tuned with the paper's "
            f"gains × 10^±{WIDE_SPAN_DECADES:g} (same budget, seed and bound):\n\n"
            + md_table(["plant", "path", f"VG vs PID, ±{SPAN_DECADES:g}",
                        f"VG vs PID, ±{WIDE_SPAN_DECADES:g}", "PID gains", "VG gains"],
                       rows))  # fmt: skip


def _conclusions(r: ActuatorsResults) -> list[str]:
    """The section's conclusions: one verdict per plant and the overall one, whether a
    win survives the wide range, and notes on the search range where the paper's own
    gains do not qualify."""
    return plant_verdicts(r.tuned) + _wide_conclusions(r) + _range_notes(r.tuned, r.rows)


def _wide_conclusions(r: ActuatorsResults) -> list[str]:
    """Per re-tuned case (full run only): does condition (ii) still hold at the wide range?"""
    out = []
    for i, w in r.wide.items():
        t = r.tuned[i]
        still = w["reduction"] is not None and w["reduction"] > 0
        out.append(
            f"Re-tuned with ±{WIDE_SPAN_DECADES:g} decades (same budget for both), "
            f"{t['plant']} on the {t['path']}: VG vs PID {red(w['reduction'])} (±"
            f"{SPAN_DECADES:g}: {red(t['reduction'])}); condition (ii) "
            + ("still holds." if still else "no longer holds.")
        )
    return out


def _verdicts(r: ActuatorsResults) -> list[Verdict]:
    """Experiment 4's row of the opening table: in how many plant and path cases both
    conditions held."""
    holds = _holding(r)
    where = "; ".join(f"{t['plant']} on the {t['path']}" for t in holds) or "none"
    return [verdict(
        "oscillation grows with |Λ| under fixed gains and a tuned VG beats a tuned PID, "
        "across drive models and arm damping (Sec. 3.3, 4.2)",
        "yes (one plant, the real robot)",
        f"both held in {len(holds)} of {len(r.tuned)} plant and path cases",
        share_verdict(len(holds), len(r.tuned)),
        f"where both held: {where}" + ("" if r.quick else
                                       f" (the win re-checked at ±{WIDE_SPAN_DECADES:g} decades)"),
    )]  # fmt: skip


def _findings(r: ActuatorsResults) -> list[str]:
    """Experiment 4's sentence for the report's opening paragraph."""
    holds = _holding(r)
    where = "; ".join(f"{t['plant']} on the {t['path']}" for t in holds) or "none"
    return [
        f"Across {len(r.tuned)} drive models, arm dampings and paths, the premise (ρ > "
        f"{CORRELATION_HOLDS:g}) and a tuned VG win held together in {len(holds)}"
        + (f" ({where})." if holds else ".")
    ]


def _data(r: ActuatorsResults) -> dict[str, object]:
    """``Section["data"]``: the numbers behind the text, for tests and reuse (keys as
    before the results were a dataclass)."""
    keys = ("plant", "path", "rho", "reduction", "rho_tuned_pid")
    return {"first_half": r.rows, "cases": [list(c) for c in r.cases],
            "tuned": [{**{k: t.get(k) for k in keys}, "wide_reduction": _wide_reduction(r, i)}
                      for i, t in enumerate(r.tuned)]}  # fmt: skip


def _fixed_gains_md(r: ActuatorsResults) -> str:
    """(a): how the fixed-gain trials were run, one row per path, damping and plant,
    and why a correlation along one path is not a cause."""
    cfg = r.settings
    lines = [
        "### (a) Fixed gains: does S follow |Lambda|?",
        "",
        "Fixed-gain PID on the paper's line and circle for each actuator model; S(k) "
        "sampled every 10 ms (m = 5), the first 0.5 s left out. rho = Spearman rank "
        "correlation of S(k) with |Lambda|(k); ratio = mean S in the top third of "
        "|Lambda| over mean S in the bottom third. Gains: a tenth of Table 2's PID for "
        "every plant (Table 2's own gains make the two-mass loop unstable), plus Table 2 "
        "on the direct drive."
        + (f" Quick run: trials cut to {cfg.first_half_s:g} s." if r.quick else ""),
        "",
        "| path | arm damping | plant | kp V/m | status | RMS error (mm) | rho | ratio | "
        "mean S (m^2) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in r.rows:
        lines.append(
            f"| {row['path']} | x{row['damping_scale']:g} | {row['plant']} | {row['kp']:g} | "
            f"{row['status']} | {row['rms_mm']:.3g} | {row['rho']:.2f} | {row['ratio']:.2f} | "
            f"{row['mean_S']:.3g} |"
        )
    lines += [
        "",
        "Caveats: a correlation along one path is not a cause: |Lambda| changes together "
        "with the configuration, the moving direction and the path's speed, any of "
        "which can change S. On the circle |Lambda| spans only about 20-24, so its rho "
        "says little about sensitivity as such. Tip noise acts only through the task "
        "error source (the encoder servo never reads the tip).",
        "",
        "",
    ]
    return "\n".join(lines)


def _tuned_md(r: ActuatorsResults) -> str:
    """(b): how the tuning was made fair, and per case and path the best gains, mean S
    and reduction beside rho, so the reader can check both conditions."""
    cfg, seed = r.settings, r.seed
    lines = [
        "### (b) Each controller tuned on each plant, equal budget",
        "",
        f"Plants: the direct and two-mass drives at both arm dampings, and the "
        f"{cfg.extra_variants} first-half variant(s) with the highest rho on either path "
        "(chosen by the code from table (a)). Each: PID and VG tuned by "
        f"`tracking.tune_fairly` ({cfg.budget} trials per controller, population "
        f"{cfg.population}, seed {seed}, range the paper's gains x 10^+-{SPAN_DECADES:g} "
        f"for both, RMS error <= {MAX_RMS_ERROR_M * 1000:g} mm, trials of "
        + ", ".join(f"{k} {v:g} s" for k, v in cfg.durations_s.items())
        + "); the same servo error source as in (a). S is measured on the true tip. rho "
        "is (a)'s, under a tenth of Table 2's PID; 'rho, tuned PID' repeats it under the "
        "tuned PID gains. 'paper gains qualify' says whether the search's start (the "
        "paper's gains) is stable within the error bound on that plant.",
        "",
    ]
    rows = [_tuned_row(t) for t in r.tuned]
    lines.append(md_table(["plant", "path", "rho (a)", "rho, tuned PID", "PID gains",
                           "mean S PID (m²)", "VG gains", "mean S VG (m²)", "VG vs PID",
                           "paper gains qualify"], rows))  # fmt: skip
    return "\n".join(lines)


def _tuned_row(t: dict[str, object]) -> list[str]:
    """One row of (b)'s table: the case, both rhos, each controller's gains and mean S,
    the reduction, and whether the paper's gains qualify on that plant."""
    b = t["best"]
    cells = []
    for c in ("pid", "vg"):
        r = b[c]
        g = gains_cell(r, 3)
        cells.append("no qualifying run" if r.mean_S is None else g)
        cells.append(sci(r.mean_S))
    pq = t["paper_qualifies"]
    return [
        t["plant"],
        t["path"],
        f"{t['rho']:.2f}",
        num(t["rho_tuned_pid"], 2),
        *cells,
        red(t["reduction"]),
        f"PID {'yes' if pq['pid'] else 'no'}, VG {'yes' if pq['vg'] else 'no'}",
    ]


def _range_notes(tuned: list[dict[str, object]], rows: list[dict[str, object]]) -> list[str]:
    """Whether the range rule (paper x 10^+-span) held stable gains where the paper's
    own gains do not qualify."""
    notes = []
    tenth_ok = {(r["plant"], r["damping_scale"], r["path"]): r["status"] == "completed"
                and np.isfinite(float(r["mean_S"])) for r in rows}  # fmt: skip
    tenth_rms = {(r["plant"], r["damping_scale"], r["path"]): r["rms_mm"] for r in rows}
    for t in tuned:
        bad = [c.upper() for c, ok in t["paper_qualifies"].items() if not ok]
        if not bad:
            continue
        found = [c.upper() for c in ("pid", "vg") if t["best"][c].mean_S is not None]
        ok10 = tenth_ok.get((t["name"], t["scale"], t["path"]), False)
        notes.append(
            f"{t['plant']}, {t['path']}: the paper's {' and '.join(bad)} gains do not qualify "
            f"(unstable or RMS error > {MAX_RMS_ERROR_M * 1000:g} mm); the search range "
            f"(paper's gains x 10^+-{SPAN_DECADES:g}) contains gains a tenth of the paper's "
            "(-1 decade); a tenth of Table 2's PID "
            + (
                f"completed stably in (a), with RMS error "
                f"{tenth_rms[(t['name'], t['scale'], t['path'])]:.3g} mm"
                if ok10
                else "did not complete in (a)"
            )
            + "; the tuner found a qualifying gain set for "
            + (" and ".join(found) if found else "neither controller")
            + ". The range was used unchanged, the same rule for both controllers."
        )
    return notes


def _claims(r: ActuatorsResults) -> list[Claim]:
    """The claims table's rows: per plant and path, whether both conditions held."""
    out = []
    for t in r.tuned:
        rho, reduction = float(t["rho"]), t["reduction"]
        i = bool(np.isfinite(rho) and rho > CORRELATION_HOLDS)
        ii = reduction is not None and float(reduction) > 0
        out.append(
            claim(
                f"fixed-gain oscillation grows with |Λ| and tuned VG cuts mean S "
                f"({t['plant']}, {t['path']})",
                f"yes (Sec. 3.3); VG cuts S by {PAPER_REDUCTION[t['path']]}%",
                f"ρ = {rho:.2f}; VG vs PID {red(reduction)}",
                f"(i) ρ > {CORRELATION_HOLDS:g}: {'yes' if i else 'no'}; (ii) VG lower S: "
                f"{'yes' if ii else 'no'}",
                f"ρ under a tenth of Table 2's PID; tuning {r.settings.budget} trials each, "
                f"seed {r.seed}",
            )
        )
    return out


def _figures(series: dict, figures_dir: pathlib.Path) -> list[str]:
    plt = pyplot()
    paths = []
    for path_kind in ("line", "circle"):
        fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
        for col, scale in enumerate((1.0, 0.01)):
            ax_s, ax_l = axes[0, col], axes[1, col]
            for name in ("direct", "two_mass", "two_mass+friction 5 N (x1.3 stiction)"):
                r = series.get((path_kind, name, scale))
                if r is None:
                    continue
                ax_s.semilogy(r["t"], r["S"], label=name, lw=0.8)
            r = series[(path_kind, "direct", scale)]
            ax_l.plot(r["t"], r["lam"], color="k", lw=0.8)
            ax_s.set_title(f"{path_kind}, arm damping x{scale:g}")
            for ax in (ax_s, ax_l):  # the start-up left out of rho
                ax.axvspan(0.0, SKIP_S, color="0.9", lw=0)
            ax_s.set_ylabel("S(k), m^2")
            ax_l.set_ylabel("|Lambda|")
            ax_l.set_xlabel("t, s")
            ax_s.legend(fontsize=7)
        fig.suptitle(f"{path_kind}: fixed PID at a tenth of Table 2's gains on three plants "
                     f"(grey: first {SKIP_S:g} s, left out of rho)", fontsize=10)  # fmt: skip
        fig.tight_layout()
        paths.append(save(fig, figures_dir, f"actuators_{path_kind}.png"))
    return paths


def _verdict_figure(tuned: list[dict[str, object]], figures_dir: pathlib.Path) -> str:
    """rho (fixed gains) against VG's mean S over PID's after tuning (log axis: a
    reduction of 90 % is 0.1, a VG 100x worse is 100), one point per plant and path;
    the shaded quadrant is where the paper's phenomenon would sit."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 5.5))
    markers = {"line": "o", "circle": "s"}
    plants = list(dict.fromkeys(str(t["plant"]) for t in tuned))
    labelled: set[str] = set()
    ratios = []
    for t in tuned:
        reduction, plant = t["reduction"], str(t["plant"])
        if reduction is None:
            continue
        ratio = 1.0 - float(reduction) / 100.0
        ratios.append(ratio)
        ax.scatter(float(t["rho"]), ratio, marker=markers.get(str(t["path"]), "o"),
                   color=f"C{plants.index(plant) % 10}", s=40,
                   label=None if plant in labelled else plant)  # fmt: skip
        labelled.add(plant)
    ax.set_yscale("log")
    lo = min([*ratios, 0.1]) / 2.0
    hi = max([*ratios, 10.0]) * 2.0
    ax.set_ylim(lo, hi)
    ax.set_xlim(-1.0, 1.0)
    ax.fill_between([CORRELATION_HOLDS, 1.0], lo, 1.0, color="#d8f0d8", lw=0,
                    label=f"both hold: rho > {CORRELATION_HOLDS:g} and VG lower S")  # fmt: skip
    ax.axhline(1.0, color="k", lw=0.6)
    ax.axvline(CORRELATION_HOLDS, color="k", lw=0.6, ls=":")
    ax.set_xlabel("rho of S(k) with |Lambda|(k), fixed PID (a tenth of Table 2)")
    ax.set_ylabel("VG's mean S / PID's after tuning (log; below 1: VG lower)")
    ax.set_title("Per plant: circles = line, squares = circle; points without a "
                 "qualifying tuned pair are left out", fontsize=9)  # fmt: skip
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return save(fig, figures_dir, "actuators_verdict.png")


if __name__ == "__main__":  # pragma: no cover - manual use
    import sys

    res = run("--quick" in sys.argv, pathlib.Path("figures"))
    print(res["markdown"])
