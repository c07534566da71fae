"""Experiment 2: the small moves of Sec. 3.3.2 and 3.3.3 with fixed PID gains, and the
question behind them: does a fixed-gain servo overshoot and oscillate more where |Lambda|
is higher?

The paper's protocol, as it states it: the tip moves 0.01 m in 0.1 s along +X from
point 1 and from point 2 with kp = 200, ki = 25, kd = 4 (Sec. 3.3.2), and along +X and
+Y from point A with kp = 300, ki = 40, kd = 10 (Sec. 3.3.3). Where it is silent we
chose (and the report says so): the time law of the move (minimum jerk, ``StepPath``),
the record length after it, the settling band (``metrics.SETTLING_BAND``), and, to see
a trend rather than two pairs, a sweep of further start configurations with the
Sec. 3.3.2 gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vgc_core import Controller, PIDGains, StepPath, UnreachablePath

from .contract import Claim, Section, Verdict, claim, md_table, num, pct, sci, verdict
from .figures import pyplot, save
from .metrics import SETTLING_BAND, StepMetrics, rank_correlation, step_metrics
from .simulate import TrialRun, run_series

__all__ = ["run", "measure", "render_section", "SmallMovesResults", "CASES", "StepCase",
           "measure_step"]  # fmt: skip

PI = math.pi
GAINS_332 = PIDGains(kp=200.0, ki=25.0, kd=4.0)
GAINS_333 = PIDGains(kp=300.0, ki=40.0, kd=10.0)
MOVE_M = 0.01
MOVE_TIME_S = 0.1


@dataclass(frozen=True)
class StepCase:
    name: str
    start: tuple[float, float, float, float]
    direction: str
    gains: PIDGains


CASES = (
    StepCase("point 1, +X", (0.0, -PI / 64, 0.0, PI / 60), "x", GAINS_332),
    StepCase("point 2, +X", (0.0, -PI / 64, 0.0, PI / 64), "x", GAINS_332),
    StepCase("point A, +X", (0.0, -PI / 24, 0.0, PI / 12), "x", GAINS_333),
    StepCase("point A, +Y", (0.0, -PI / 24, 0.0, PI / 12), "y", GAINS_333),
)
_AXIS = {"x": (MOVE_M, 0.0, 0.0), "y": (0.0, MOVE_M, 0.0)}


@dataclass(frozen=True)
class StepOutcome:
    run: TrialRun
    metrics: StepMetrics
    lambda0: float
    """|Lambda| at the start along the move direction."""
    mean_S: float | None
    max_S: float | None


def measure_step(start: tuple[float, ...], direction: str, gains: PIDGains,
                 duration_s: float) -> StepOutcome:  # fmt: skip
    """One small move from ``start`` along +``direction`` and its measures."""
    path = StepPath(start=tuple(start), displacement_m=_AXIS[direction],
                    move_time_s=MOVE_TIME_S)  # fmt: skip
    r = run_series(Controller(gains), path, duration_s)
    c = r.columns
    m = step_metrics(c["t"], c["x_actual"], c["x_desired"][0], np.array(_AXIS[direction]))
    _, series = r.series(direction)
    s = series["S"][~np.isnan(series["S"])]
    return StepOutcome(r, m, float(c["lambda_norm"][0]), r.result.mean_S,
                       float(s.max()) if s.size else None)  # fmt: skip


def _sweep_starts(n: int) -> list[tuple[float, float, float, float]]:
    """Start configurations bending in the X-Z plane, |beta| <= pi/12 per platform."""
    axis = np.linspace(-PI / 12, PI / 12, n)
    return [(0.0, float(b1), 0.0, float(b2)) for b1 in axis for b2 in axis]


def _settle(m: StepMetrics, duration_s: float) -> str:
    return f"> {duration_s:g} s" if m.settling_time_s is None else f"{m.settling_time_s:.3f} s"


def _response_figure(outcomes: dict[str, StepOutcome], figures_dir: Path) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), constrained_layout=True)
    fig.suptitle("Small moves of 10 mm in 0.1 s with fixed PID gains (cf. paper Figs. 5, 6)")
    pairs = (("Sec. 3.3.2: two nearby points, +X", CASES[:2]),
             ("Sec. 3.3.3: point A, two directions", CASES[2:]))  # fmt: skip
    for col, (title, cases) in enumerate(pairs):
        ax, ax_s = axes[0, col], axes[1, col]
        for case in cases:
            o = outcomes[case.name]
            c = o.run.columns
            unit = np.array(_AXIS[case.direction]) / MOVE_M
            travel = (c["x_actual"] - c["x_desired"][0]) @ unit * 1000
            label = f"{case.name} (|Λ| = {o.lambda0:.3g})"
            (line,) = ax.plot(c["t"], travel, lw=1.0, label=label)
            ax.plot(c["t"], (c["x_desired"] - c["x_desired"][0]) @ unit * 1000, "--",
                    color=line.get_color(), lw=0.8)  # fmt: skip
            _, ser = o.run.series(case.name)
            ax_s.semilogy(ser["t_S"], ser["S"], lw=1.0, label=case.name)
        ax.set_title(f"{title}\n(solid: tip travel along the move; dashed: desired)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("travel (mm)")
        ax.legend(fontsize=8)
        ax_s.set_title("fluctuation index S(k)")
        ax_s.set_xlabel("time (s)")
        ax_s.set_ylabel("S (m²)")
        ax_s.legend(fontsize=8)
    return save(fig, figures_dir, "small_moves.png")


def _sweep_figure(sweep: list[dict], figures_dir: Path) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
    fig.suptitle("Fixed PID (kp 200, ki 25, kd 4): small-move measures against |Λ| at the "
                 "start")  # fmt: skip
    for d, marker in (("x", "o"), ("y", "s")):
        rows = [r for r in sweep if r["direction"] == d]
        lam = [r["lambda"] for r in rows]
        axes[0].plot(lam, [r["overshoot"] for r in rows], marker, ms=4, label=f"+{d.upper()}")
        axes[1].plot(lam, [r["settling"] if r["settling"] is not None else np.nan for r in rows],
                     marker, ms=4, label=f"+{d.upper()}")  # fmt: skip
        axes[2].semilogy(lam, [r["mean_S"] for r in rows], marker, ms=4, label=f"+{d.upper()}")
    for ax, ylabel in zip(axes, ("overshoot (%)", f"settling time, {SETTLING_BAND:.0%} band (s)",
                                 "mean S (m²)"), strict=True):  # fmt: skip
        ax.set_xlabel("|Λ| at the start along the move")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8)
    return save(fig, figures_dir, "small_moves_vs_lambda.png")


def _trend(rho: float) -> str:
    if math.isnan(rho):
        return "undefined"
    if abs(rho) < 0.3:
        return "shows no clear trend with |Λ|"
    return "grows with |Λ|" if rho > 0 else "falls as |Λ| grows"


@dataclass(frozen=True)
class SmallMovesResults:
    """Every number experiment 2 reports, measured by ``measure`` and only read by the
    rendering functions, so that the text can change without re-running the moves."""

    duration_s: float
    """Record length of each move from its start, s (a move that does not settle counts so)."""
    n_sweep: int
    """Values per bending angle in the sweep (n_sweep² start configurations, two directions)."""
    outcomes: dict[str, StepOutcome]
    """The paper's four moves by ``StepCase.name``, in ``CASES`` order."""
    sweep: list[dict[str, Any]]
    """Completed sweep moves: start, direction, lambda, overshoot (%), settling (s), mean_S (m²)."""
    skipped: int
    """Sweep moves refused (unreachable) or that did not complete."""
    rho: dict[str, float]
    """Spearman rank correlation (-) with |Λ| at the start: overshoot, settling, mean_S."""


def run(quick: bool, figures_dir: Path) -> Section:
    """The paper's four small moves and a sweep of start configurations."""
    r = measure(quick)
    figures = [_response_figure(r.outcomes, figures_dir), _sweep_figure(r.sweep, figures_dir)]
    return render_section(r, figures)


def measure(quick: bool) -> SmallMovesResults:
    """Run the four moves and the sweep, and correlate the sweep's measures with |Λ|;
    nothing here writes text or files, so the rendering can be tested on its own."""
    duration = 1.0 if quick else 3.0
    n_sweep = 3 if quick else 7
    outcomes = {c.name: measure_step(c.start, c.direction, c.gains, duration) for c in CASES}
    sweep, skipped = [], 0
    for start in _sweep_starts(n_sweep):
        for d in "xy":
            try:
                o = measure_step(start, d, GAINS_332, duration)
            except UnreachablePath:
                skipped += 1
                continue
            if o.run.result.status != "completed":
                skipped += 1
                continue
            sweep.append({"start": start, "direction": d, "lambda": o.lambda0,
                          "overshoot": o.metrics.overshoot_percent,
                          "settling": o.metrics.settling_time_s, "mean_S": o.mean_S})  # fmt: skip
    lam = [r["lambda"] for r in sweep]
    rho = {
        "overshoot": rank_correlation(lam, [r["overshoot"] for r in sweep]),
        "settling": rank_correlation(
            lam, [r["settling"] if r["settling"] is not None else duration for r in sweep]),
        "mean_S": rank_correlation(lam, [r["mean_S"] for r in sweep]),
    }  # fmt: skip
    return SmallMovesResults(duration_s=duration, n_sweep=n_sweep, outcomes=outcomes,
                             sweep=sweep, skipped=skipped, rho=rho)  # fmt: skip


def render_section(r: SmallMovesResults, figures: list[str]) -> Section:
    """The section the report prints, from measured numbers only (``figures``: the PNG
    names already written), so that a change of wording needs no re-run."""
    return Section(title="Small moves with fixed PID gains (Sec. 3.3.2, 3.3.3)",
                   markdown=_markdown(r), claims=_claims(r), figures=figures,
                   conclusions=_conclusions(r), data=_data(r), verdicts=_verdicts(r),
                   findings=_findings(r))  # fmt: skip


def _worse_on_both(a: StepOutcome, b: StepOutcome) -> str:
    """'yes' if move ``b`` overshoots more AND has the higher mean S than move ``a``: the
    paper's 'more overshoot and oscillation' needs both."""
    return "yes" if (b.metrics.overshoot_percent > a.metrics.overshoot_percent
                     and (b.mean_S or 0) > (a.mean_S or 0)) else "no"  # fmt: skip


def _markdown(r: SmallMovesResults) -> str:
    """The protocol with the choices that are ours, the four moves, and the sweep's
    correlations with |Λ| (the trend two pairs of moves cannot show)."""
    rows = []
    for c in CASES:
        o, g = r.outcomes[c.name], c.gains
        rows.append([c.name, f"{g.kp:g} / {g.ki:g} / {g.kd:g}", num(o.lambda0),
                     pct(o.metrics.overshoot_percent), _settle(o.metrics, r.duration_s),
                     f"{o.metrics.final_error_m * 1000:.3f}", sci(o.mean_S),
                     sci(o.max_S)])  # fmt: skip
    moves = md_table(["move", "kp / ki / kd", "|Λ| at start", "overshoot", "settling",
                      "error at end (mm)", "mean S (m²)", "max S (m²)"], rows)  # fmt: skip
    trend = md_table(["measure", "ρ with |Λ|", "reading"],
                     [[k, num(v, 3), _trend(v)] for k, v in r.rho.items()])  # fmt: skip
    return (
        "Protocol (paper): 0.01 m in 0.1 s, gains as listed, one start point per move. "
        f"Chosen where the paper is silent: a minimum-jerk move, a {r.duration_s:g} s record "
        f"from the start of the move, settling = staying within {SETTLING_BAND:.0%} of the "
        "move (0.5 mm) of the target, overshoot = the largest travel along the move beyond "
        "10 mm, S over the whole record (10 ms samples, m = 5).\n\n"
        + moves
        + f"\n**Sweep** ({len(r.sweep)} moves, {r.skipped} refused or unfinished): start "
        f"configurations β1, β2 ∈ [−π/12, π/12] ({r.n_sweep} values each, α = 0), moves "
        "along +X and +Y, the Sec. 3.3.2 gains; a move that does not settle counts with "
        "the record length. Spearman rank correlation with |Λ| at the start:\n\n" + trend
    )


def _claims(r: SmallMovesResults) -> list[Claim]:
    """The claims table's rows: the paper's two pairs of moves and the premise of VG."""
    p1, p2, ax_, ay_ = (r.outcomes[c.name] for c in CASES)
    rho, sweep = r.rho, r.sweep
    return [
        claim("point 2 (|Λ| 4.3x higher) overshoots and oscillates more than point 1 "
              "under the same PID (3.3.2, Fig. 5)", "yes: 'obvious overshoot and "
              "oscillations' at point 2, point 1 'stabler and slower'",
              f"overshoot {pct(p1.metrics.overshoot_percent)} vs "
              f"{pct(p2.metrics.overshoot_percent)}, mean S {sci(p1.mean_S)} vs "
              f"{sci(p2.mean_S)} m²; |Λ| {num(p1.lambda0)} vs {num(p2.lambda0)}",
              f"point 2 worse on both: {_worse_on_both(p1, p2)}; |Λ2| / |Λ1| = "
              f"{p2.lambda0 / p1.lambda0:.2f} (paper 4.34)",
              "our points 1 and 2 have nearly equal |Λ| (experiment 1)"),
        claim("at point A the move along Y (|Λ| 2.7x higher) is rougher than along X "
              "(3.3.3, Fig. 6)", "yes: 'the movement in the X direction is smoother'",
              f"overshoot {pct(ax_.metrics.overshoot_percent)} vs "
              f"{pct(ay_.metrics.overshoot_percent)}, mean S {sci(ax_.mean_S)} vs "
              f"{sci(ay_.mean_S)} m²; |Λ| {num(ax_.lambda0)} vs {num(ay_.lambda0)}",
              f"Y worse on both: {_worse_on_both(ax_, ay_)}; |Λy| / |Λx| = "
              f"{ay_.lambda0 / ax_.lambda0:.2f} (paper 2.67)", ""),
        claim("with fixed gains, oscillation grows with |Λ| (3.3, the premise of VG)",
              "yes (two pairs of moves)",
              f"Spearman ρ(mean S, |Λ|) = {num(rho['mean_S'], 3)}, ρ(overshoot, |Λ|) = "
              f"{num(rho['overshoot'], 3)} over {len(sweep)} moves",
              _trend(rho["mean_S"]) + " (mean S)", "sweep of start configurations"),
    ]  # fmt: skip


def _conclusions(r: SmallMovesResults) -> list[str]:
    """Whether the sweep supports the paper's premise, in one measured sentence."""
    rho = r.rho
    return [
        f"With fixed PID gains, mean S of a small move {_trend(rho['mean_S'])} "
        f"(ρ = {num(rho['mean_S'], 3)}) and overshoot {_trend(rho['overshoot'])} "
        f"(ρ = {num(rho['overshoot'], 3)}) over {len(r.sweep)} moves from different "
        "configurations and directions; the paper's premise is "
        + ("supported." if rho["mean_S"] >= 0.3 else "not supported by our model.")
    ]


def _data(r: SmallMovesResults) -> dict[str, object]:
    """``Section["data"]``: the numbers behind the text, for tests and reuse."""
    return {"cases": {n: {"lambda": o.lambda0, "overshoot": o.metrics.overshoot_percent,
                          "settling": o.metrics.settling_time_s, "mean_S": o.mean_S,
                          "max_S": o.max_S} for n, o in r.outcomes.items()},
            "sweep": r.sweep, "rho": r.rho}  # fmt: skip


def _verdicts(r: SmallMovesResults) -> list[Verdict]:
    """Experiment 2's rows of the opening table, decided from its numbers."""
    p1, p2, ax_, ay_ = (r.outcomes[c.name] for c in CASES)
    worse_y = _worse_on_both(ax_, ay_) == "yes"
    premise = r.rho["mean_S"]
    return [
        verdict(
            "with fixed gains, oscillation grows with |Λ| (Sec. 3.3: the premise of VG)",
            "yes (two pairs of moves)", f"Spearman ρ(mean S, |Λ|) = {num(premise, 2)} over "
            f"{len(r.sweep)} small moves",
            "reproduced" if premise >= 0.3 else "not reproduced",
            f"mean S {_trend(premise)} on this model's sweep of start configurations",
        ),
        verdict(
            "at point A the move along Y (higher |Λ|) is rougher than along X (3.3.3, Fig. 6)",
            "yes", f"overshoot {pct(ax_.metrics.overshoot_percent)} vs "
            f"{pct(ay_.metrics.overshoot_percent)}, mean S {sci(ax_.mean_S)} vs "
            f"{sci(ay_.mean_S)} m²",
            "reproduced" if worse_y else "not reproduced",
            "Y is worse on overshoot and mean S" if worse_y else
            "Y is not worse on both overshoot and mean S",
        ),
        verdict(
            "point 2 (|Λ| 4.3x higher) overshoots more than point 1 (3.3.2, Fig. 5)", "yes",
            f"|Λ2| / |Λ1| = {p2.lambda0 / p1.lambda0:.2f}",
            "not testable on this model" if p2.lambda0 / p1.lambda0 < 2 else
            ("reproduced" if _worse_on_both(p1, p2) == "yes" else "not reproduced"),
            "our points 1 and 2 have nearly equal |Λ| (experiment 1), so they cannot test "
            "the effect of |Λ|" if p2.lambda0 / p1.lambda0 < 2 else "",
        ),
    ]  # fmt: skip


def _findings(r: SmallMovesResults) -> list[str]:
    """Experiment 2's sentence for the report's opening paragraph."""
    premise = r.rho["mean_S"]
    return [
        "With fixed PID gains, this model's small moves "
        + ("oscillate more" if premise >= 0.3 else "do not oscillate more")
        + f" where |Λ| is high (ρ(mean S, |Λ|) = {num(premise, 2)}): the premise VG is built "
        + ("on holds here." if premise >= 0.3 else "on does not hold on this model's arm.")
    ]
