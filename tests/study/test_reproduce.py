"""`vgc reproduce --quick` end to end in a temp folder, and the experiment registry."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import pytest

import vgc_study
from vgc_cli.main import build_parser
from vgc_core.reduction import reduction_text
from vgc_study.contract import VERDICTS
from vgc_study.report import reproduce, run_experiment

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    result = reproduce(out, quick=True, seed=0)
    return result, result.report.read_text(encoding="utf-8")


def test_every_registered_experiment_has_a_section(quick):
    result, text = quick
    assert list(result.sections) == vgc_study.EXPERIMENTS
    for i, name in enumerate(vgc_study.EXPERIMENTS):
        section = result.sections[name]
        assert f"## {i + 1}. {section['title']}" in text
        assert section["markdown"].strip() in text
    assert "quick" in text and "## Conclusion" in text


def test_every_figure_in_the_report_is_a_valid_png(quick):
    result, text = quick
    named = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text)
    listed = [f"figures/{f}" for s in result.sections.values() for f in s["figures"]]
    assert named == listed and len(named) >= 6
    for rel in named:
        data = (result.report.parent / rel).read_bytes()
        assert data[:8] == PNG and data[12:16] == b"IHDR" and len(data) > 5000


def test_the_claims_table_has_the_paper_s_value_and_ours_in_every_row(quick):
    result, text = quick
    table = text.split("## Every claim in detail")[1].split("\n## ")[0]
    rows = [r for r in table.splitlines() if r.startswith("| ") and not r.startswith("| exp.")]
    claims = [c for s in result.sections.values() for c in s["claims"]]
    assert len(rows) == len(claims) >= 15
    for row, c in zip(rows, claims, strict=True):
        cells = [x.strip() for x in re.split(r"(?<!\\)\|", row)[1:-1]]
        assert cells[2] and cells[3], row  # paper, ours
        assert cells[2] == c["paper"].replace("|", "\\|")
        assert cells[3] == c["ours"].replace("|", "\\|")


def test_the_report_s_numbers_are_the_returned_ones(quick):
    result, text = quick
    tracking = result.sections["tracking"]["data"]
    for kind, red in tracking["table2_reduction"].items():
        assert f"| {kind} |" in text and reduction_text(red) in text
    for k, v in result.sections["workspace_maps"]["data"]["sec33"].items():
        assert f"{v:.4g}" in text, k
    for sentence in (s for sec in result.sections.values() for s in sec.get("conclusions", [])):
        assert sentence in text


def test_the_report_opens_with_its_verdict_and_what_it_found(quick):
    """Issue 13: a reader meets the verdict before 36 rows of detail, and the choices
    that are ours are named as ours."""
    result, text = quick
    head = text.split("## Every claim in detail")[0]
    assert (
        head.index("## Verdict")
        < head.index("## What the study found")
        < head.index("## Choices that are ours")
    )
    verdicts = [v for s in result.sections.values() for v in s.get("verdicts", [])]
    assert len(verdicts) >= 8 and {v["verdict"] for v in verdicts} <= set(VERDICTS)
    table = head.split("## Verdict")[1].split("\n## ")[0]
    rows = [r for r in table.splitlines() if r.startswith("| ") and not r.startswith("| claim")]
    assert len(rows) == len(verdicts)
    for row, v in zip(rows, verdicts, strict=True):
        assert f"**{v['verdict']}**" in row and v["ours"].replace("|", "\\|") in row
    for sentence in (f for s in result.sections.values() for f in s.get("findings", [])):
        assert sentence in head
    # the headline claim of the paper is judged with its stiffness and lag caveats
    main = next(v for v in verdicts if v["claim"].startswith("VG lowers mean S"))
    kp = result.sections["tracking"]["data"]["kp_ratio"]
    if max(kp.values()) > 1.25:
        assert main["verdict"] != "reproduced" and "stiffness" in main["reason"]
    choices = head.split("## Choices that are ours")[1]
    assert "10 ms" in choices and "ours" in head
    # the report says which integrator ran (issue 16: it changed the study's numbers)
    assert "the simulator's `exponential` step" in choices and "ROS2" in choices


def test_the_registry_takes_one_more_line(monkeypatch, tmp_path):
    """Another experiment (e.g. vgc_study.actuators) needs only its module and a name."""
    extra = types.ModuleType("vgc_study.extra_probe")

    def run(quick, figures_dir):  # no seed parameter: it is optional
        return {"title": "Extra", "markdown": "measured 1.5", "figures": [],
                "claims": [{"claim": "c", "paper": "1", "ours": "1.5", "difference": "+0.5",
                            "note": ""}]}  # fmt: skip

    extra.run = run
    monkeypatch.setitem(sys.modules, "vgc_study.extra_probe", extra)
    assert run_experiment("extra_probe", True, tmp_path, seed=3)["title"] == "Extra"
    monkeypatch.setattr("vgc_study.report.EXPERIMENTS", ["extra_probe"])
    text = reproduce(tmp_path, quick=True).report.read_text(encoding="utf-8")
    assert "## 1. Extra" in text and "| 1 | c | 1 | 1.5 | +0.5 |" in text


def test_the_cli_parses_reproduce():
    args = build_parser().parse_args(["reproduce", "--quick", "--out", "x", "--seed", "3"])
    assert (args.quick, args.out, args.seed) == (True, "x", 3)
    assert args.handler.__module__ == "vgc_cli.reproduce"
    assert Path(args.out).name == "x"
