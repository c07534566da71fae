"""No function over 80 lines in the project's packages: a long function mixes concerns
(the study's 356-line ``_section`` computed, judged and rendered at once), and a small
one is read, tested and changed alone. Nested functions count on their own."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("vgc_core", "server", "vgc_cli", "vgc_study")
MAX_LINES = 80


def _long_functions() -> list[str]:
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    lines = (node.end_lineno or node.lineno) - node.lineno + 1
                    if lines > MAX_LINES:
                        where = path.relative_to(ROOT)
                        found.append(f"{where}:{node.lineno} {node.name} ({lines} lines)")
    return found


def test_no_function_is_longer_than_80_lines():
    assert _long_functions() == [], "split these into functions that each do one thing"


def test_the_check_sees_a_long_function(tmp_path, monkeypatch):
    package = tmp_path / "vgc_study"
    package.mkdir()
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    (package / "long.py").write_text(f"def too_long():\n{body}\n", encoding="utf-8")
    monkeypatch.setattr(f"{__name__}.ROOT", tmp_path)
    monkeypatch.setattr(f"{__name__}.PACKAGES", ("vgc_study",))
    assert _long_functions() == [f"vgc_study/long.py:1 too_long ({MAX_LINES + 1} lines)"]
