"""PID against VG with the paper's gains on a variant of the model (docs/model.md).

The model has readings the paper leaves open (how Table 1's dampers enter the
generalized coordinates, the geometry it does not give). This measures what a reading
changes in the paper's main claim, in the way experiment 3 (a) of the study does it:
the line, circle and spiral at their default durations, PID and VG with the paper's
gains (Table 2; Sec. 5.2 for the spiral), and VG matched to PID at the path's mean
|Lambda| (k1 = kp |Lambda|_mean, k2 = kd / |Lambda|_mean, ki equal; |Lambda|_mean
under PID, as ``vgc_study.tracking`` computes it), so that VG differs from PID only
in how it varies its gains. Nothing here is tuned.

Regenerate the tables docs/model.md quotes::

    PYTHONPATH=. python -m vgc_study.model_variants
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from vgc_core import GEOMETRY_PRESETS, ArmDynamics, Controller, ControlLoop, Simulator, VGGains
from vgc_core.defaults import DEFAULT_DURATION_S, paper_gains
from vgc_core.loop import TrialResult
from vgc_core.paths import default_path
from vgc_core.planning import plan_trial
from vgc_core.reduction import reduction_percent, reduction_text

__all__ = ["PATHS", "PaperGainRow", "paper_gain_rows", "rows_markdown", "VARIANTS"]

PATHS = ("line", "circle", "spiral")


@dataclass(frozen=True)
class Run:
    """One trial's result and how hard it drove the rods.

    Mean S samples the tip every 10 ms, so a servo that chatters at the control rate
    (a period-2 limit cycle, sign flipping every 1 ms) can score a low S; the share of
    steps at the drive's force limit shows it."""

    result: TrialResult
    peak_force_n: float
    """max |K_m u| over the trial and the six rods, N (before the drive's limit)."""
    saturated_share: float
    """Share of control steps in which some rod's commanded force reached the limit."""


@dataclass(frozen=True)
class PaperGainRow:
    """PID, VG (paper's gains) and VG matched to PID on one path of one variant."""

    variant: str
    path: str
    pid: Run
    vg: Run
    matched: Run
    matched_gains: VGGains
    lambda_mean: float
    """Mean |Lambda| along the PID trial (what the matched VG gains use)."""

    def reduction(self, which: str, index: str = "mean_S") -> float | None:
        """VG's (``"vg"`` or ``"matched"``) reduction of ``index`` (mean_S or
        mean_S_osc) against PID, % (None if a trial did not complete)."""
        return reduction_percent(_ok(self.pid, index), _ok(getattr(self, which), index))


def _ok(run: Run, index: str = "mean_S") -> float | None:
    r = run.result
    return getattr(r, index) if r.status == "completed" else None


def _run(sim: Simulator, controller: Controller, kind: str, duration_s: float) -> Run:
    """Plan and run one trial on ``sim``, keeping only the peak commanded rod force."""
    plan = plan_trial(sim.geometry, default_path(kind), 1000.0, duration_s)
    loop = ControlLoop(sim, controller, plan)
    forces: list[np.ndarray] = []
    loop.subscribe(lambda block: forces.append(np.max(np.abs(block.voltage), axis=1)))
    result = loop.run()
    f = np.concatenate(forces) * sim.plant.force_per_volt if forces else np.zeros(1)
    limit = sim.plant.force_limit_n
    return Run(result, float(f.max()), float(np.mean(f >= limit * (1.0 - 1e-12))))


def paper_gain_rows(
    variant: str,
    make_simulator: Callable[[], Simulator],
    paths: Iterable[str] = PATHS,
    durations_s: dict[str, float] | None = None,
) -> list[PaperGainRow]:
    """The comparison on each path, every trial on a fresh ``make_simulator()``."""
    rows = []
    for kind in paths:
        dur = (durations_s or DEFAULT_DURATION_S)[kind]
        pid_gains = paper_gains(kind, "pid")
        pid = _run(make_simulator(), Controller(pid_gains), kind, dur)
        vg = _run(make_simulator(), Controller(paper_gains(kind, "vg")), kind, dur)
        lam = pid.result.lambda_norm.mean if pid.result.lambda_norm else float("nan")
        matched_gains = VGGains(k1=pid_gains.kp * lam, ki=pid_gains.ki, k2=pid_gains.kd / lam)
        matched = _run(make_simulator(), Controller(matched_gains), kind, dur)
        rows.append(PaperGainRow(variant, kind, pid, vg, matched, matched_gains, lam))
    return rows


def _s(run: Run, index: str = "mean_S") -> str:
    s = _ok(run, index)
    return f"{s:.3e}" if s is not None else run.result.status


def _range(r) -> str:
    return "-" if r is None else f"{r.min:.3g}..{r.max:.3g}"


def rows_markdown(rows: list[PaperGainRow]) -> str:
    """The table docs/model.md shows (mean S and S_osc in m², VG's mean kp in V/m)."""
    head = ("| variant | path | mean S PID | mean S VG | VG vs PID | mean S_osc PID | "
            "mean S_osc VG | VG vs PID (S_osc) | VG mean kp / PID kp | "
            "matched VG vs PID (S) | matched VG vs PID (S_osc) |")  # fmt: skip
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        kp_pid, kp_vg = r.pid.result.kp, r.vg.result.kp
        ratio = kp_vg.mean / kp_pid.mean if kp_vg and kp_pid and kp_pid.mean else None
        lines.append(
            f"| {r.variant} | {r.path} | {_s(r.pid)} | {_s(r.vg)} | "
            f"{reduction_text(r.reduction('vg'))} | {_s(r.pid, 'mean_S_osc')} | "
            f"{_s(r.vg, 'mean_S_osc')} | {reduction_text(r.reduction('vg', 'mean_S_osc'))} | "
            f"{'n/a' if ratio is None else f'{ratio:.2f}'} | "
            f"{reduction_text(r.reduction('matched'))} | "
            f"{reduction_text(r.reduction('matched', 'mean_S_osc'))} |"
        )
    return "\n".join(lines)


VARIANTS: dict[str, Callable[[], Simulator]] = {
    "damping per coordinate (default)": lambda: Simulator(),
    "damping per platform (n c)": lambda: Simulator(dynamics=ArmDynamics(damping_per="platform")),
}
"""The damping readings of docs/model.md's table, on the default geometry."""


def main(argv: list[str] | None = None) -> int:
    """Print the damping table (and, with ``--geometry NAME``, that preset's rows)."""
    args = sys.argv[1:] if argv is None else argv
    variants = dict(VARIANTS)
    if args[:1] == ["--geometry"] and len(args) == 2:
        geometry = GEOMETRY_PRESETS[args[1]]
        variants = {f"geometry {args[1]}": lambda: Simulator(geometry=geometry)}
    rows = [row for name, make in variants.items() for row in paper_gain_rows(name, make)]
    print(rows_markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
