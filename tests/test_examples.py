"""The examples run, and docs/model.md quotes what they print (a drift test)."""

from __future__ import annotations

import runpy
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_model_facts_match_docs_model_md():
    """If this fails, run `python examples/model_facts.py` and update docs/model.md."""
    facts = runpy.run_path(str(ROOT / "examples" / "model_facts.py"))["facts"]()
    doc = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    quoted = {
        f"{facts['A1']:.2f} vs {facts['A2']:.2f}",
        f"{facts['Ax']:.2f} vs {facts['Ay']:.2f}",
        f"{facts['top x']:.2f} vs {facts['top z']:.0f}",
        f"{facts['gap Point 1 (3.3.2)'] * 1000:.1f} mm",
        f"{facts['gap Point 2 (3.3.2)'] * 1000:.1f} mm",
        f"{facts['gap Point A (3.3.3)'] * 1000:.1f} mm",
        f"{facts['line start']:.2f} -> {facts['line max']:.2f} (peak) -> {facts['line end']:.2f}",
        f"needs {facts['line max angle']:.2f} rad",
        f"{facts['circle min']:.1f} .. {facts['circle max']:.1f}",
    }
    missing = [q for q in quoted if q not in doc]
    assert not missing, f"docs/model.md no longer quotes {missing}; rerun examples/model_facts.py"
