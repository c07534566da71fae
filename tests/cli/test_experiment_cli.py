"""`vgc experiment run FILE` here (the simulator, as fast as it computes) and
`vgc experiment report`: the file a run leaves is the one `vgc serve` keeps."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TOML = """
name = "cli grid"
repeats = 3
seed = 9

[grid]
paths = ["step"]
controllers = ["pid", "vg"]
gain_presets = ["matched"]
duration_s = 0.3
"""


def vgc(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vgc_cli", *args], capture_output=True,
                          text=True, timeout=300, cwd=cwd)  # fmt: skip


def vgc_here(capsys, monkeypatch, cwd: Path, *args: str) -> tuple[int, str, str]:
    """The same command in this process (no interpreter start-up: ~2.5 s each)."""
    from vgc_cli.main import main

    monkeypatch.chdir(cwd)
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_a_toml_experiment_runs_here_records_and_reports(tmp_path):
    (tmp_path / "exp.toml").write_text(TOML)
    out = vgc("experiment", "run", "exp.toml", "--json", "--figure", "fig.png", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    e = json.loads(out.stdout)
    assert e["status"] == "completed" and e["done"] == 6
    assert [t["label"] for t in e["trials"]].count("VG step matched") == 3
    recordings = sorted((tmp_path / "recordings").glob("*.mcap"))
    assert len(recordings) == 6
    assert {t["recording"] for t in e["trials"]} == {p.name for p in recordings}
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    state = tmp_path / "recordings" / "experiments" / f"{e['id']}.json"
    assert json.loads(state.read_text())["status"] == "completed"
    # Report by id (looked up in ./recordings) and by file: the same text.
    by_id = vgc("experiment", "report", e["id"], cwd=tmp_path)
    by_file = vgc("experiment", "report", str(state), cwd=tmp_path)
    assert by_id.returncode == 0 and by_id.stdout == by_file.stdout
    assert "VG step matched vs PID step matched:" in by_id.stdout
    assert "mean S " in by_id.stdout and "(paired t on log ratios)" in by_id.stdout


def test_the_same_file_and_seed_give_the_same_order_and_noise(tmp_path, capsys, monkeypatch):
    (tmp_path / "exp.toml").write_text(TOML)
    runs = []
    for _ in range(2):
        code, out, err = vgc_here(capsys, monkeypatch, tmp_path, "experiment", "run",
                                  "exp.toml", "--json")  # fmt: skip
        assert code == 0, err
        e = json.loads(out)
        runs.append([(t["label"], t["seed"], t["scores"]["mean_S"]) for t in e["trials"]])
    assert runs[0] == runs[1]  # reproducible: order, seeds and (simulated) scores


@pytest.mark.parametrize("content,says", [
    ("name = 'x'\nrepeats = 3\n", "exactly one"),
    ("name = 'x'\n[grid]\npaths = ['circle']\ncontrollers = ['lqr']\n", "grid.controllers"),
    ("this is not toml", "valid TOML"),
])  # fmt: skip
def test_a_bad_file_gets_one_sentence_and_exit_2(tmp_path, capsys, monkeypatch, content, says):
    (tmp_path / "bad.toml").write_text(content)
    code, out, err = vgc_here(capsys, monkeypatch, tmp_path, "experiment", "run", "bad.toml")
    assert code == 2 and out == ""
    assert err.startswith("vgc: error: ") and says in err
    code, _, err = vgc_here(capsys, monkeypatch, tmp_path, "experiment", "report", "e-nothing")
    assert code == 2 and "no experiment 'e-nothing'" in err
