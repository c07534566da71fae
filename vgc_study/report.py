"""Runs the registered experiments and writes ``reproduction.md`` with its figures.

The report holds only text generated here from the experiments' returned sections:
fixed sentences that state what was run, tables filled with measured numbers, and the
experiments' own conditional conclusions. Nothing is written around a number by hand.
"""

from __future__ import annotations

import importlib
import inspect
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from . import EXPERIMENTS
from .contract import Section, md_table

__all__ = ["ReportResult", "reproduce", "run_experiment", "render"]

REPORT_NAME = "reproduction.md"
FIGURES_DIR = "figures"
Progress = Callable[[str], None]


@dataclass
class ReportResult:
    """What ``reproduce`` produced."""

    report: Path
    sections: dict[str, Section]
    seconds: dict[str, float] = field(default_factory=dict)
    """Wall time per experiment, s."""
    total_s: float = 0.0


def run_experiment(name: str, quick: bool, figures_dir: Path, seed: int) -> Section:
    """Import ``vgc_study.<name>`` and call its ``run``; ``seed`` only if it takes one."""
    module = importlib.import_module(f"{__package__}.{name}")
    kwargs = {"seed": seed} if "seed" in inspect.signature(module.run).parameters else {}
    section = module.run(quick, figures_dir, **kwargs)
    for key in ("title", "markdown", "claims", "figures"):
        if key not in section:
            raise KeyError(f"experiment {name} returned no {key!r}")
    return section


def _git_commit(root: Path) -> str:
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=root,
            text=True,
            capture_output=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            text=True,
            capture_output=True,
            timeout=10,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown (git not available)"
    return sha + (" with uncommitted changes" if dirty.strip() else "")


def _machine() -> str:
    import os

    import numba
    import numpy

    return (f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, numpy {numpy.__version__}, numba "
            f"{numba.__version__}")  # fmt: skip


def _our_choices() -> list[str]:
    """The choices the paper does not make, named as ours, with their values read from
    the code (so the list cannot drift from what ran)."""
    from vgc_core import ArmDynamics, DirectDrive, Geometry, Simulator
    from vgc_core.fluctuation import SAMPLE_PERIOD_S, WINDOW

    plant, arm, geometry = DirectDrive(), ArmDynamics(), Geometry()
    sim = Simulator()
    return [
        f"Integration: the simulator's `{sim.integrator}` step, {sim.substeps} per 1 ms "
        "control period, for the paper's direct drive (within 0.03 % of RK4 at 25 us on "
        "the circle and spiral; ROS2, the default before issue 16, overstated PID's mean S "
        "by 65-160 %: docs/model.md). The two-mass drive of experiment 4 steps with ROS2 "
        "at 1 ms, which understates its tracking error about twofold (docs/model.md): its "
        "verdicts are qualitative.",
        f"S is sampled every {SAMPLE_PERIOD_S * 1000:g} ms with a window of m = {WINDOW} "
        "samples (the paper gives m, not the sampling period), and the control rate is "
        "1 kHz: both ours.",
        f"Arm damping: Table 1's c once per generalized coordinate (Eq. 16, "
        f"`damping_per={arm.damping_per!r}`); the reading with a damper per platform (n c) "
        "is run beside it where it matters (experiment 3 (a); docs/model.md).",
        f"Motor: a proportional element with K_m = {plant.force_per_volt:g} N/V and a "
        f"{plant.force_limit_n:g} N limit (the paper gives neither).",
        f"Geometry: rod circle radius {geometry.rod_radius_m * 1000:g} mm, "
        f"{geometry.platforms_per_module} platforms per module (the paper gives neither; "
        "a geometry fitted to its |Λ| numbers is in docs/model.md).",
        "Path sizes and trial lengths where the paper gives none (experiment 3).",
    ]


def render(result: ReportResult, quick: bool, seed: int, started: datetime) -> str:
    """The report's Markdown: the verdict first, what the study found, the choices that
    are ours, then the details."""
    root = Path(__file__).resolve().parents[1]
    names = list(result.sections)
    verdicts = [v for name in names for v in result.sections[name].get("verdicts", [])]
    findings = [f for name in names for f in result.sections[name].get("findings", [])]
    lines = [
        "# Reproduction of the paper's study",
        "",
        "Generated by `vgc reproduce" + (" --quick" if quick else "") + f" --seed {seed}`; "
        "do not edit by hand (run the command again). Paper: \"Variable-gain control for "
        "continuum robots based on velocity sensitivity\", Mechanism and Machine Theory 2021. "
        "Model and every choice: [model.md](model.md).",
        "",
        "## Verdict",
        "",
        md_table(["claim", "paper", "ours", "verdict", "why"],
                 [[v["claim"], v["paper"], v["ours"], f"**{v['verdict']}**", v["reason"]]
                  for v in verdicts]),
        "## What the study found",
        "",
        " ".join(findings),
        "",
        "## Choices that are ours",
        "",
        *[f"- {c}" for c in _our_choices()],
        "",
        "## How it was run",
        "",
        md_table(["", ""], [
            ["mode", "quick (small grids, short trials, small tuning budgets: a pipeline "
                     "check, not the study's numbers)" if quick else "full"],
            ["date (UTC)", started.strftime("%Y-%m-%d %H:%M")],
            ["git commit", _git_commit(root)],
            ["machine", _machine()],
            ["run time", ", ".join(f"{n} {result.seconds[n]:.1f} s" for n in names)
             + f"; total {result.total_s:.1f} s"],
        ]).replace("|  |  |\n|---|---|\n", "| what | value |\n|---|---|\n"),
        "## Every claim in detail: the paper's values beside ours",
        "",
    ]  # fmt: skip
    rows = [
        [str(i + 1), c["claim"], c["paper"], c["ours"], c["difference"], c["note"]]
        for i, name in enumerate(names)
        for c in result.sections[name]["claims"]
    ]
    lines.append(md_table(["exp.", "claim", "paper", "ours", "difference", "note"], rows))
    for i, name in enumerate(names):
        s = result.sections[name]
        lines += [f"## {i + 1}. {s['title']}", "", s["markdown"].rstrip(), ""]
        for fig in s["figures"]:
            lines += [f"![{Path(fig).stem}]({FIGURES_DIR}/{fig})", ""]
    lines += ["## Conclusion", ""]
    for i, name in enumerate(names):
        for sentence in result.sections[name].get("conclusions", []):
            lines.append(f"- ({i + 1}) {sentence}")
    lines.append("")
    return "\n".join(lines)


def reproduce(out: Path | str = "docs", *, quick: bool = False, seed: int = 0,
              progress: Progress | None = None,
              scheduler: str | None = None) -> ReportResult:  # fmt: skip
    """Run every experiment of ``EXPERIMENTS`` in order and write ``out/reproduction.md``
    and ``out/figures/*.png``.

    ``scheduler`` (a Dask scheduler's address) runs the study's batched simulations,
    the tuning above all, on that cluster (``vgc_core.cluster``), with the same numbers;
    single trials, maps and figures stay here."""
    from vgc_core.cluster import connect

    with connect(scheduler):  # the experiments' run_batch and tune calls find it
        return _reproduce(Path(out), quick, seed, progress)


def _reproduce(out: Path, quick: bool, seed: int, progress: Progress | None) -> ReportResult:
    """``reproduce`` after the cluster (if any) is connected."""
    figures_dir = out / FIGURES_DIR
    figures_dir.mkdir(parents=True, exist_ok=True)
    started = datetime.now(UTC)
    result = ReportResult(report=out / REPORT_NAME, sections={})
    t_all = time.perf_counter()
    for i, name in enumerate(EXPERIMENTS):
        if progress:
            progress(f"[{i + 1}/{len(EXPERIMENTS)}] {name} ...")
        t0 = time.perf_counter()
        result.sections[name] = run_experiment(name, quick, figures_dir, seed)
        result.seconds[name] = time.perf_counter() - t0
        if progress:
            progress(f"[{i + 1}/{len(EXPERIMENTS)}] {name} done in {result.seconds[name]:.1f} s")
    result.total_s = time.perf_counter() - t_all
    result.report.write_text(render(result, quick, seed, started), encoding="utf-8")
    return result


if __name__ == "__main__":  # pragma: no cover - `vgc reproduce` is the entry point
    reproduce(sys.argv[1] if len(sys.argv) > 1 else "docs", quick="--quick" in sys.argv)
