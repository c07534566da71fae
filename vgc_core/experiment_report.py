"""An experiment's summary for a reader: a text table and a figure of the condition
means with their 95 % intervals. Both take the ``summarize`` dict (what
``GET /api/experiments/{id}`` answers as ``summary``), so the CLI, the API and the
dashboard show the same numbers."""

from __future__ import annotations

import io
from collections.abc import Mapping
from typing import Any

__all__ = ["report_text", "report_figure_png"]

_METRICS = (("mean_S", "mean S", "m^2"), ("mean_S_osc", "mean S_osc", "m^2"),
            ("rms_error_m", "RMS error", "m"))  # fmt: skip


def _g(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"


def _with_ci(stat: Mapping[str, Any]) -> str:
    low, high = stat["ci95"]
    if stat["mean"] is None:
        return "-"
    if low is None:
        return _g(stat["mean"])
    return f"{_g(stat['mean'])} [{_g(low)}, {_g(high)}]"


def report_text(name: str, status: str, summary: Mapping[str, Any]) -> str:
    """The summary as lines of text: per condition n and each metric's mean [95 % CI],
    then each PID/VG pair's verdict per metric, then warnings."""
    lines = [f"experiment {name!r}: {status}, {summary['done']} of {summary['runs']} runs done",
             "", "per condition (mean [95 % CI] over completed repeats):"]  # fmt: skip
    width = max([len(c["label"]) for c in summary["conditions"]] + [9])
    head = f"  {'condition':<{width}}  {'n':>2}  " + "  ".join(
        f"{label + ' (' + unit + ')':<34}" for _, label, unit in _METRICS
    )
    lines.append(head.rstrip())
    for c in summary["conditions"]:
        cells = "  ".join(f"{_with_ci(c[key]):<34}" for key, _, _ in _METRICS)
        lines.append(f"  {c['label']:<{width}}  {c['mean_S']['n']:>2}  {cells}".rstrip())
    if summary["comparisons"]:
        lines += ["", "VG against PID (reduction, 95 % CI; paired by repeat):"]
        for p in summary["comparisons"]:
            lines.append(f"  {p['b_label']} vs {p['a_label']}:")
            for key, label, _ in _METRICS:
                method = p[key].get("method") or ""
                lines.append(f"    {label:<10} {p[key]['verdict']}"
                             + (f"  ({method})" if method else ""))  # fmt: skip
    else:
        lines += ["", "no pair of conditions differs only in the controller: no verdict"]
    for w in summary.get("warnings", []):
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def report_figure_png(name: str, summary: Mapping[str, Any]) -> bytes:
    """One panel per metric: each condition's mean with its 95 % interval as an error
    bar (PID and VG in their own colours), the verdicts in the title. PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = summary["conditions"]
    fig, axes = plt.subplots(
        1, len(_METRICS), figsize=(4.2 * len(_METRICS), 3.8 + 0.12 * len(conds))
    )
    colours = {"pid": "#d95f02", "vg": "#1b9e77"}
    for ax, (key, label, unit) in zip(axes, _METRICS, strict=True):
        for i, c in enumerate(conds):
            stat = c[key]
            if stat["mean"] is None:
                continue
            low, high = stat["ci95"]
            err = None if low is None else [[stat["mean"] - low], [high - stat["mean"]]]
            ax.errorbar([stat["mean"]], [i], xerr=err, fmt="o", capsize=4,
                        color=colours.get(c["controller"], "k"))  # fmt: skip
        ax.set_yticks(range(len(conds)), [c["label"] for c in conds])
        ax.invert_yaxis()
        ax.set_xlabel(f"{label} ({unit})")
        ax.grid(axis="x", alpha=0.3)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-2, 3))
    verdicts = [f"{p['b_label']} vs {p['a_label']}: {p['verdict']}" for p in summary["comparisons"]]
    fig.suptitle(f"{name}: condition means with 95 % intervals" + ("\n" if verdicts else "")
                 + "\n".join(verdicts), fontsize=9)  # fmt: skip
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()
