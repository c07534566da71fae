"""The type checker passes on vgc_core, server and vgc_cli ([tool.mypy] in pyproject.toml
says what it checks, with the pydantic plugin for the API models).

mypy keeps an incremental cache (.mypy_cache): a run with nothing changed takes a
second or two, a cold one about fifteen seconds.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_reports_no_errors():
    out = subprocess.run(
        [sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, f"mypy failed (exit {out.returncode}):\n{out.stdout}{out.stderr}"
