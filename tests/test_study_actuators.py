"""Experiment 4 (actuators): its report contract, and the verdict it writes per plant."""

from __future__ import annotations

from pathlib import Path

from vgc_study import EXPERIMENTS, actuators


def test_actuators_is_registered_and_keeps_the_contract(tmp_path: Path) -> None:
    assert EXPERIMENTS.index("actuators") == 3  # experiment 4
    result = actuators.run(True, tmp_path, seed=0)
    assert {"title", "markdown", "claims", "figures", "conclusions"} <= set(result)
    assert "| line |" in result["markdown"] and "| circle |" in result["markdown"]
    keys = {"claim", "paper", "ours", "difference", "note"}
    assert result["claims"] and all(set(c) == keys for c in result["claims"])
    assert all(not Path(f).is_absolute() and (tmp_path / f).is_file()
               for f in result["figures"])  # fmt: skip
    assert any("two_mass" in c["claim"] for c in result["claims"])
    plants = {t["plant"] for t in result["data"]["tuned"]}
    for name, scale in actuators.FIXED_CASES:
        assert f"{name}, arm damping x{scale:g}" in plants
    assert len(plants) == len(actuators.FIXED_CASES) + actuators.settings(True).extra_variants
    assert result["conclusions"][-1]  # the verdict sentences are there


def _r(plant, path, rho, red):
    return {"plant": plant, "path": path, "rho": rho, "reduction": red}


def test_the_verdict_says_none_when_no_plant_has_both() -> None:
    out = actuators.plant_verdicts([
        _r("A", "line", 0.9, -20.0),  # grows with |Lambda| but VG loses
        _r("A", "circle", 0.1, 30.0),  # VG wins but no growth
        _r("B", "line", 0.31, None),  # no qualifying tuned run
        _r("C", "line", float("nan"), 50.0),
    ])  # fmt: skip
    assert len(out) == 4
    assert "In none of the plants" in out[-1] and "did not appear" in out[-1]


def test_the_verdict_names_the_plant_where_both_hold() -> None:
    out = actuators.plant_verdicts([_r("A", "line", 0.9, -20.0), _r("B", "circle", 0.5, 12.0),
                                    _r("C", "line", 0.3, 40.0)])  # fmt: skip
    assert "hold for: B on the circle." in out[-1]
    assert "A on" not in out[-1] and "C on" not in out[-1]  # rho = 0.3 is not above 0.3


def test_the_strongest_variants_come_from_the_measured_rho() -> None:
    rows = [{"plant": p, "damping_scale": s, "rho": r}
            for p, s, r in [("direct", 0.01, 0.99), ("x", 1.0, 0.5), ("y", 0.01, 0.7),
                            ("y", 0.01, -0.2), ("direct, Table 2 gains", 1.0, 0.95),
                            ("z", 1.0, float("nan"))]]  # fmt: skip
    assert actuators.strongest_cases(rows, 2) == [("y", 0.01), ("x", 1.0)]


def test_the_verdict_says_which_controller_qualified_and_the_lambda_span() -> None:
    r = _r("A", "line", 0.9, None)
    r.update(qualified={"pid": True, "vg": False}, lam_range=(3.9, 22.1))
    out = actuators.plant_verdicts([r])
    assert "only PID found gains within the error bound" in out[0]
    assert "(|Lambda| 3.9-22.1)" in out[0] and "In none" in out[-1]
