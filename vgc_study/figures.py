"""Matplotlib set-up shared by the study's figures (headless, one DPI, one file type).

The tracking figures are the recording module's ``comparison_figure`` (the layout of
the paper's Figs. 8, 9, 11); the rest are drawn by the experiment that owns them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["pyplot", "save"]

DPI = 110


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, figures_dir: Path, name: str) -> str:
    """Write ``fig`` as ``figures_dir/name`` (PNG), close it, return ``name``."""
    figures_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(figures_dir / name, dpi=DPI)
    pyplot().close(fig)
    return name
