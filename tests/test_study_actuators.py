"""The actuator experiment keeps its contract (the report is built around it)."""

from __future__ import annotations

from pathlib import Path


def test_actuators_experiment_contract(tmp_path: Path) -> None:
    from vgc_study import actuators

    result = actuators.run(quick=True, figures_dir=tmp_path)
    assert set(result) == {"title", "markdown", "claims", "figures"}
    assert "| line |" in result["markdown"] and "| circle |" in result["markdown"]
    assert result["claims"] and all({"claim", "holds", "evidence"} <= set(c)
                                    for c in result["claims"])  # fmt: skip
    assert all(Path(f).is_file() for f in result["figures"])
    assert any("two_mass" in c["claim"] for c in result["claims"])
