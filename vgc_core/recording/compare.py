"""Comparing two recorded trials: the paper's Figs. 8, 9 and 11 for any pair.

Both trials are aligned on time since their start when they last equally long, and on
path progress (t / duration) when they do not. S(k) is recomputed for each from the
recorded x_desired and x_actual with the one definition in ``fluctuation``, so the
numbers do not depend on what the recording software computed at the time; so is the
oscillation index S_osc (S with each window's straight-line trend removed), which is
therefore there for recordings written before it existed too.
The reduction is that of B's mean S relative to A's: 100 (S_A - S_B) / S_A, and the
same for the mean S_osc.

A recording's signals may hold NaN or infinite values (a trial aborted for a
non-finite state records them; a crafted file can hold anything), so the numbers are
computed without warnings and ``to_dict()`` gives None for any non-finite one: what
clients receive is always strict JSON.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import NotARecording
from ..fluctuation import WINDOW, fluctuation_index, oscillation_index, sample_stride
from ..loop import Range
from ..reduction import Headline, headline, reduction_percent
from .caveats import gain_ratio, warnings_for
from .reader import Recording

__all__ = [
    "TrialStats",
    "Comparison",
    "compare_recordings",
    "compare_series",
    "comparison_figure",
    "series_from_columns",
    "trial_series",
]


@dataclass(frozen=True)
class TrialStats:
    """The numbers of one side of a comparison."""

    name: str
    controller: str
    path_kind: str
    status: str
    duration_s: float
    steps: int
    mean_S: float | None
    mean_S_osc: float | None
    rms_error_m: float
    max_error_m: float
    lambda_norm: Range
    kp: Range
    kd: Range

    def to_dict(self) -> dict[str, object]:
        d = {k: _finite(v) for k, v in self.__dict__.items()}
        for key in ("lambda_norm", "kp", "kd"):
            d[key] = {k: _finite(v) for k, v in getattr(self, key).to_dict().items()}
        return d


def _finite(value: object) -> object:
    """``value``, or None for a float that is NaN or infinite."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


@dataclass(frozen=True)
class Comparison:
    """Trial B against trial A; ``to_dict()`` is what `vgc compare --json` prints."""

    a: TrialStats
    b: TrialStats
    aligned_on: str
    """'time' (equal durations) or 'progress' (t / duration)."""
    mean_S_reduction_percent: float | None
    mean_S_osc_reduction_percent: float | None
    """100 (S_osc_A - S_osc_B) / S_osc_A: how much of the reduction in S is one in
    oscillation rather than in the slope of a smooth lag (docs/model.md)."""
    series: dict[str, dict[str, np.ndarray]]
    """Per side: x (time or progress at each step), S and S_osc at their sample times,
    and the signals for the figure."""

    @property
    def gain_ratio(self) -> dict[str, float | None]:
        """B's mean kp and kd over A's (``caveats.gain_ratio``)."""
        return gain_ratio(self.a, self.b)

    @property
    def warnings(self) -> list[str]:
        """Why the comparison may not be like for like (``caveats.warnings_for``)."""
        return warnings_for(self.a, self.b, self.aligned_on)

    def headline(self, quantity: str = "mean S") -> Headline:
        """The reduction of ``quantity`` ('mean S' or 'mean S_osc') as one readable
        figure and sentence (``reduction.headline``), the sides named by their
        controllers when those differ ("VG's mean S is 62.1 % lower than PID's."), else
        as A and B."""
        percent = (self.mean_S_reduction_percent if quantity == "mean S"
                   else self.mean_S_osc_reduction_percent)  # fmt: skip
        ctl_a, ctl_b = self.a.controller.upper(), self.b.controller.upper()
        names = (ctl_a, ctl_b) if ctl_a and ctl_b and ctl_a != ctl_b else ("A", "B")
        return headline(percent, quantity, *names)

    def to_dict(self) -> dict[str, object]:
        return {
            "a": self.a.to_dict(),
            "b": self.b.to_dict(),
            "aligned_on": self.aligned_on,
            "mean_S_reduction_percent": self.mean_S_reduction_percent,
            "mean_S_osc_reduction_percent": self.mean_S_osc_reduction_percent,
            "gain_ratio": {k: _finite(v) for k, v in self.gain_ratio.items()},
            "headline": self.headline().to_dict(),
            "headline_osc": self.headline("mean S_osc").to_dict(),
            "warnings": self.warnings,
        }


def trial_series(
    rec: Recording, cols: dict[str, np.ndarray] | None = None
) -> tuple[TrialStats, dict[str, np.ndarray]]:
    """One recorded trial's numbers and its signals: t, x_desired, x_actual, error,
    lambda_norm, kp, kd at every step, and S(k) and S_osc(k) (recomputed) at their sample
    times t_S.
    Used by comparisons, the dashboard's plots and the 3-D replay."""
    cols = rec.columns() if cols is None else cols
    if int(cols["t"].size) == 0:
        raise NotARecording(f"{rec.name} has no recorded control steps to compare")
    return series_from_columns(
        cols, rec.rate_hz, rec.sample_period_s, name=rec.name,
        controller=rec.metadata.get("controller", ""),
        path_kind=rec.metadata.get("path_kind", ""), status=rec.status,
    )  # fmt: skip


def series_from_columns(
    cols: dict[str, np.ndarray],
    rate_hz: float,
    sample_period_s: float,
    *,
    name: str,
    controller: str,
    path_kind: str,
    status: str,
) -> tuple[TrialStats, dict[str, np.ndarray]]:
    """``trial_series`` for signals held in memory (columns t, x_desired, x_actual,
    lambda_norm, kp, kd at every control step): a trial need not be recorded to be
    compared, e.g. by the reproduction study."""
    with np.errstate(all="ignore"):  # non-finite signals give non-finite numbers, quietly
        return _stats_and_series(cols, rate_hz, sample_period_s, name, controller, path_kind,
                                 status)  # fmt: skip


def _stats_and_series(
    cols: dict[str, np.ndarray], rate_hz: float, sample_period_s: float, name: str,
    controller: str, path_kind: str, status: str,
) -> tuple[TrialStats, dict[str, np.ndarray]]:  # fmt: skip
    steps = int(cols["t"].size)
    dt = 1.0 / rate_hz
    stride = sample_stride(dt, sample_period_s)
    err = cols["x_actual"] - cols["x_desired"]
    sampled = np.ascontiguousarray(err[::stride])
    s = fluctuation_index(sampled, WINDOW)
    s_osc = oscillation_index(sampled, WINDOW)
    norms = np.linalg.norm(err, axis=1)
    duration = steps * dt
    lam, kp, kd = cols["lambda_norm"], cols["kp"], cols["kd"]
    stats = TrialStats(
        name=name,
        controller=controller,
        path_kind=path_kind,
        status=status,
        duration_s=duration,
        steps=steps,
        mean_S=_finite_mean(s),
        mean_S_osc=_finite_mean(s_osc),
        rms_error_m=float(np.sqrt(np.mean(norms**2))),
        max_error_m=float(norms.max()),
        lambda_norm=Range(float(lam.min()), float(lam.max()), float(lam.mean())),
        kp=Range(float(kp.min()), float(kp.max()), float(kp.mean())),
        kd=Range(float(kd.min()), float(kd.max()), float(kd.mean())),
    )
    series = {
        "t": cols["t"],
        "t_S": cols["t"][::stride],
        "S": s,
        "S_osc": s_osc,
        "x_desired": cols["x_desired"],
        "x_actual": cols["x_actual"],
        "error": norms,
        "lambda_norm": lam,
        "kp": kp,
        "kd": kd,
    }
    return stats, series


def _finite_mean(values: np.ndarray) -> float | None:
    """Mean of the finite values, None if there are none."""
    defined = values[np.isfinite(values)]
    return float(defined.mean()) if defined.size else None


def _reduction(a: float | None, b: float | None) -> float | None:
    with np.errstate(all="ignore"):
        return reduction_percent(a, b)


def compare_recordings(a: Path | str | Recording, b: Path | str | Recording) -> Comparison:
    """Compare trial B with trial A (both files are opened and fully read; files opened
    here are closed here)."""
    opened: list[Recording] = []
    try:
        recs = []
        for side in (a, b):
            if not isinstance(side, Recording):
                side = Recording.open(side)
                opened.append(side)
            recs.append(side)
        return compare_series(trial_series(recs[0]), trial_series(recs[1]))
    finally:
        for rec in opened:
            rec.close()


def compare_series(
    a: tuple[TrialStats, dict[str, np.ndarray]], b: tuple[TrialStats, dict[str, np.ndarray]]
) -> Comparison:
    """Compare trial B with trial A given as (stats, series) pairs from ``trial_series``
    or ``series_from_columns``."""
    (stats_a, ser_a), (stats_b, ser_b) = a, b
    same = math.isclose(stats_a.duration_s, stats_b.duration_s, rel_tol=1e-6, abs_tol=1e-9)
    aligned = "time" if same else "progress"
    for stats, ser in ((stats_a, ser_a), (stats_b, ser_b)):
        scale = 1.0 if same else 1.0 / stats.duration_s
        ser["x"] = ser["t"] * scale
        ser["x_S"] = ser["t_S"] * scale
    return Comparison(
        stats_a, stats_b, aligned, _reduction(stats_a.mean_S, stats_b.mean_S),
        _reduction(stats_a.mean_S_osc, stats_b.mean_S_osc), {"a": ser_a, "b": ser_b},
    )  # fmt: skip


def comparison_figure(comparison: Comparison, out: Path | str, title: str | None = None) -> Path:
    """Write the comparison as a PNG in the layout of the paper's Figs. 8, 9, 11:
    (a) both actual paths over the desired one, (b) S(k) and S_osc(k), (c) |Lambda|, (d) kp, (e) kd,
    and under (a) the tracking error against time (millimetre errors are invisible on a
    path hundreds of millimetres long). ``title`` (optional) heads the whole figure."""
    import matplotlib

    matplotlib.use("Agg")
    # Labels carry names from the files: '$' must not start TeX-like math parsing.
    with matplotlib.rc_context({"text.parse_math": False}), np.errstate(all="ignore"):
        return _draw(comparison, Path(out), title)


_PLOT_LIMIT = 1e12
"""Larger magnitudes (only a crafted file has them) are left out of the figure."""


def _plottable(series: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The series with non-finite or absurd values as NaN (gaps in the lines)."""
    out = {}
    for key, values in series.items():
        v = np.asarray(values, dtype=float)
        out[key] = np.where(np.isfinite(v) & (np.abs(v) < _PLOT_LIMIT), v, np.nan)
    return out


def _draw(comparison: Comparison, out_path: Path, title: str | None) -> Path:
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    a, b = _plottable(comparison.series["a"]), _plottable(comparison.series["b"])
    label_a = f"A: {comparison.a.controller.upper()} ({comparison.a.name})"
    label_b = f"B: {comparison.b.controller.upper()} ({comparison.b.name})"
    xlabel = "time since start (s)" if comparison.aligned_on == "time" else "path progress"
    fig = plt.figure(figsize=(13, 8), constrained_layout=True)
    if title:
        fig.suptitle(title)
    grid = fig.add_gridspec(3, 2, width_ratios=[1.1, 1.0])
    left = grid[:, 0].subgridspec(2, 1, height_ratios=[2.3, 1.0])
    ax_path = fig.add_subplot(left[0, 0])
    desired = a["x_desired"]
    spans = np.ptp(desired, axis=0)
    i, j = (0, 1) if spans[2] < min(spans[0], spans[1]) else (0, 2)
    names = "XYZ"
    # The desired path coloured by |Lambda| along it, as in the paper's Fig. 8(a).
    lam = a["lambda_norm"]
    ax_path.plot(desired[:, i] * 1000, desired[:, j] * 1000, "k--", lw=0.8, label="desired")
    dots = ax_path.scatter(desired[::10, i] * 1000, desired[::10, j] * 1000, c=lam[::10],
                           cmap="viridis", s=6, zorder=3, label="desired, coloured by |Λ|")  # fmt: skip
    fig.colorbar(dots, ax=ax_path, label="|Λ| along the desired path", shrink=0.8)
    ax_path.plot(a["x_actual"][:, i] * 1000, a["x_actual"][:, j] * 1000, lw=1.0, label=label_a)
    ax_path.plot(b["x_actual"][:, i] * 1000, b["x_actual"][:, j] * 1000, lw=1.0, label=label_b)
    ax_path.set_xlabel(f"{names[i]} (mm)")
    ax_path.set_ylabel(f"{names[j]} (mm)")
    flat = spans[j] < 0.1 * spans[i]
    if not flat:
        ax_path.set_aspect("equal", adjustable="datalim")
    title = "(a) tip paths" + (" (axes not to scale: the path is nearly straight)" if flat
                               else "")  # fmt: skip
    ax_path.set_title(title + "\n" + comparison.headline().sentence, fontsize=10)
    ax_path.legend(fontsize=8, loc="best")
    ax_err = fig.add_subplot(left[1, 0])
    ax_err.plot(a["x"], a["error"] * 1000, lw=0.9, label="A")
    ax_err.plot(b["x"], b["error"] * 1000, lw=0.9, label="B")
    ax_err.set_title("tracking error |x_actual − x_desired|")
    ax_err.set_ylabel("mm")
    ax_err.set_xlabel(xlabel)
    ax_err.legend(fontsize=8)
    ax_s = fig.add_subplot(grid[0, 1])
    line_a = ax_s.semilogy(a["x_S"], a["S"], lw=0.9, label="A: S")[0]
    line_b = ax_s.semilogy(b["x_S"], b["S"], lw=0.9, label="B: S")[0]
    ax_s.semilogy(a["x_S"], a["S_osc"], lw=0.7, ls="--", color=line_a.get_color(),
                  label="A: S_osc")  # fmt: skip
    ax_s.semilogy(b["x_S"], b["S_osc"], lw=0.7, ls="--", color=line_b.get_color(),
                  label="B: S_osc")  # fmt: skip
    ax_s.set_ylabel("S, S_osc (m²)")
    # Plain tick labels: mathtext is off (file names and labels come from the files).
    ax_s.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:.0e}"))
    ax_s.yaxis.set_minor_formatter(FuncFormatter(lambda _v, _pos: ""))
    ax_s.set_title("(b) fluctuation index S(k), oscillation index S_osc(k) (dashed)")
    ax_s.legend(fontsize=8)
    ax_l = fig.add_subplot(grid[1, 1], sharex=ax_s)
    ax_l.plot(a["x"], a["lambda_norm"], lw=0.9, label="A")
    ax_l.plot(b["x"], b["lambda_norm"], lw=0.9, label="B")
    ax_l.set_ylabel("|Λ|")
    ax_l.set_title("(c) velocity sensitivity")
    sub = grid[2, 1].subgridspec(1, 2)
    ax_kp = fig.add_subplot(sub[0, 0])
    ax_kd = fig.add_subplot(sub[0, 1])
    for ax, key, unit, tag in ((ax_kp, "kp", "V/m", "(d)"), (ax_kd, "kd", "V s/m", "(e)")):
        ax.plot(a["x"], a[key], lw=0.9, label="A")
        ax.plot(b["x"], b[key], lw=0.9, label="B")
        ax.set_title(f"{tag} {key}")
        ax.set_ylabel(unit)
        ax.set_xlabel(xlabel)
    ax_l.set_xlabel(xlabel)
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return out_path
