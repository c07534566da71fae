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

Contract: ``run(quick, figures_dir) -> {"title", "markdown", "claims", "figures"}``.
"""

from __future__ import annotations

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
from vgc_core.defaults import DEFAULT_DURATION_S, paper_gains
from vgc_core.paths import default_path
from vgc_core.plants import Plant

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
    out: dict[str, object] = {"status": result.status, "t": t_s, "S": s, "lam": lam_s}
    if result.status != "completed" or ok.sum() < 10:
        out.update(rho=float("nan"), ratio=float("nan"), mean_S=float("nan"))
        return out
    sv, lv = s[ok], lam_s[ok]
    lo, hi = np.quantile(lv, [1 / 3, 2 / 3])
    low, high = sv[lv <= lo].mean(), sv[lv >= hi].mean()
    out.update(rho=_spearman(sv, lv), ratio=float(high / low) if low > 0 else float("nan"),
               mean_S=float(sv.mean()), lam_range=(float(lv.min()), float(lv.max())))  # fmt: skip
    return out


def run(quick: bool, figures_dir: pathlib.Path) -> dict:
    """Run the experiment; figures go to ``figures_dir``. ``quick`` shortens trials."""
    figures_dir = pathlib.Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, object]] = []
    series: dict[tuple[str, str, float], dict[str, object]] = {}
    dampings = (1.0, 0.01)
    for path_kind in ("line", "circle"):
        path = default_path(path_kind)
        duration = DEFAULT_DURATION_S.get(path_kind, 10.0)
        if quick:
            duration = min(duration, 6.0)
        plan = plan_trial(Simulator().geometry, path, 1000.0, duration)
        table2 = paper_gains(path_kind, "pid")
        tenth = PIDGains(kp=table2.kp / 10, ki=table2.ki / 10, kd=table2.kd / 10)
        for scale in dampings:
            dyn = ArmDynamics(damping_scale=scale)
            runs = [(v, tenth) for v in _variants()]
            runs.insert(0, (Variant("direct, Table 2 gains", DirectDrive()), table2))
            for v, gains in runs:
                ctl = Controller(gains, ServoSettings(error_source=v.error_source))
                r = _trial(Simulator(dynamics=dyn, plant=v.plant), ctl, plan)
                series[(path_kind, v.name, scale)] = r
                rows.append({"path": path_kind, "damping_scale": scale, "plant": v.name,
                             "kp": gains.kp, "status": r["status"], "rho": r["rho"],
                             "ratio": r["ratio"], "mean_S": r["mean_S"]})  # fmt: skip
    figures = _figures(series, figures_dir)
    return {
        "title": "Does tip oscillation grow with |Lambda|? Fixed-gain PID on every plant",
        "markdown": _markdown(rows, quick),
        "claims": _claims(rows),
        "figures": [str(f) for f in figures],
    }


def _markdown(rows: list[dict[str, object]], quick: bool) -> str:
    lines = [
        "Fixed-gain PID on the paper's line and circle for each actuator model; S(k) "
        "sampled every 10 ms (m = 5), the first 0.5 s left out. rho = Spearman rank "
        "correlation of S(k) with |Lambda|(k); ratio = mean S in the top third of "
        "|Lambda| over mean S in the bottom third. Gains: a tenth of Table 2's PID for "
        "every plant (Table 2's own gains make the two-mass loop unstable), plus Table 2 "
        "on the direct drive." + (" Quick run: trials cut to 6 s." if quick else ""),
        "",
        "| path | arm damping | plant | kp V/m | status | rho | ratio | mean S (m^2) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['path']} | x{r['damping_scale']:g} | {r['plant']} | {r['kp']:g} | "
            f"{r['status']} | {r['rho']:.2f} | {r['ratio']:.2f} | {r['mean_S']:.3g} |"
        )
    lines += [
        "",
        "Caveats: a correlation along one path is not a cause: |Lambda| changes together "
        "with the configuration, the moving direction and the path's speed, any of "
        "which can change S. On the circle |Lambda| spans only about 20-24, so its rho "
        "says little about sensitivity as such. Tip noise acts only through the task "
        "error source (the encoder servo never reads the tip).",
    ]
    return "\n".join(lines)


def _claims(rows: list[dict[str, object]]) -> list[dict[str, object]]:
    claims = []
    for r in rows:
        rho = r["rho"]
        holds = bool(np.isfinite(rho) and rho > CORRELATION_HOLDS)
        claims.append({
            "claim": f"S grows with |Lambda| under fixed-gain PID ({r['path']}, "
                     f"arm damping x{r['damping_scale']:g}, {r['plant']})",
            "holds": holds,
            "evidence": f"rho = {rho:.2f}, top/bottom-third S ratio = {r['ratio']:.2f}, "
                        f"status {r['status']}",
        })  # fmt: skip
    return claims


def _figures(series: dict, figures_dir: pathlib.Path) -> list[pathlib.Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
            ax_s.set_ylabel("S(k), m^2")
            ax_l.set_ylabel("|Lambda|")
            ax_l.set_xlabel("t, s")
            ax_s.legend(fontsize=7)
        fig.tight_layout()
        out = figures_dir / f"actuators_{path_kind}.png"
        fig.savefig(out, dpi=110)
        plt.close(fig)
        paths.append(out)
    return paths


if __name__ == "__main__":  # pragma: no cover - manual use
    import sys

    res = run(quick="--quick" in sys.argv, figures_dir=pathlib.Path("figures"))
    print(res["markdown"])
