"""`vgc run` records; `vgc recordings ls/recover` and `vgc compare` read the files."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vgc_core.recording import compare_recordings


def vgc(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "vgc_cli", *args], capture_output=True,
                          text=True, timeout=300, cwd=cwd)  # fmt: skip


@pytest.fixture(scope="module")
def _recorded_once(tmp_path_factory) -> tuple[Path, dict]:
    """Two `vgc run`s (PID, VG) in a folder of their own, once for the module."""
    folder = tmp_path_factory.mktemp("two-trials")
    out = {}
    for kind in ("pid", "vg"):
        run = vgc("run", "--path", "circle", "--controller", kind, "--duration", "2", "--json",
                  cwd=folder)  # fmt: skip
        assert run.returncode == 0, run.stderr
        out[kind] = json.loads(run.stdout)
    return folder, out


@pytest.fixture
def two_trials(_recorded_once, tmp_path) -> dict:
    """The two runs' results, their recordings copied into this test's folder (the
    current one): a test may tag, cut or list them without touching the others'."""
    folder, results = _recorded_once
    shutil.copytree(folder / "recordings", tmp_path / "recordings")
    for result in results.values():  # printed relative to the folder it ran in
        assert not Path(result["recording"]).is_absolute(), result["recording"]
    return {kind: dict(result) for kind, result in results.items()}


def test_run_records_by_default_and_says_where(two_trials):
    for kind, result in two_trials.items():
        path = Path(result["recording"])
        assert path.is_file() and path.parent.name == "recordings" and kind in path.name


def test_no_record_writes_nothing(tmp_path):
    run = vgc("run", "--path", "step", "--duration", "0.2", "--no-record", "--json")
    assert run.returncode == 0 and json.loads(run.stdout)["recording"] is None
    assert not (tmp_path / "recordings").exists()


def test_ls_lists_both_with_their_summaries(two_trials):
    ls = vgc("recordings", "ls", "--json")
    assert ls.returncode == 0
    rows = {r["controller"]: r for r in json.loads(ls.stdout)["recordings"]}
    assert set(rows) == {"pid", "vg"}
    for kind, row in rows.items():
        assert row["status"] == "completed" and row["path_kind"] == "circle"
        assert row["mean_S"] == pytest.approx(two_trials[kind]["mean_S"], rel=1e-12)
        assert row["mean_S_osc"] == two_trials[kind]["mean_S_osc"]
        assert row["duration_s"] == pytest.approx(2.0) and row["backend"] == "sim"
    table = vgc("recordings", "ls")
    assert "completed" in table.stdout and "circle" in table.stdout


def test_compare_prints_the_same_numbers_as_the_library_and_draws_the_figure(two_trials, tmp_path):
    a, b = two_trials["pid"]["recording"], two_trials["vg"]["recording"]
    out = vgc("compare", a, b, "--json", "--plot", str(tmp_path / "cmp.png"))
    assert out.returncode == 0, out.stderr
    printed = json.loads(out.stdout)
    lib = compare_recordings(a, b)
    assert printed["mean_S_reduction_percent"] == pytest.approx(lib.mean_S_reduction_percent)
    assert printed["a"]["mean_S"] == pytest.approx(two_trials["pid"]["mean_S"], rel=1e-12)
    expected = 100 * (printed["a"]["mean_S"] - printed["b"]["mean_S"]) / printed["a"]["mean_S"]
    assert printed["mean_S_reduction_percent"] == pytest.approx(expected)
    # S_osc per trial (recomputed from the samples: equal to what the trial measured),
    # and its reduction by the same convention
    for side, kind in (("a", "pid"), ("b", "vg")):
        assert printed[side]["mean_S_osc"] == pytest.approx(two_trials[kind]["mean_S_osc"],
                                                            rel=1e-12)  # fmt: skip
        assert 0 < printed[side]["mean_S_osc"] < printed[side]["mean_S"]
    osc_a, osc_b = printed["a"]["mean_S_osc"], printed["b"]["mean_S_osc"]
    assert printed["mean_S_osc_reduction_percent"] == pytest.approx(100 * (osc_a - osc_b) / osc_a)
    assert printed["mean_S_osc_reduction_percent"] == pytest.approx(
        lib.mean_S_osc_reduction_percent
    )
    png = (tmp_path / "cmp.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    text = vgc("compare", a, b)
    assert text.returncode == 0, text.stderr
    for line in text.stdout.splitlines()[:2]:
        assert "mean S " in line and "mean S_osc " in line
    assert lib.headline("mean S_osc").sentence in text.stdout
    assert lib.headline("mean S").sentence in text.stdout


def test_recover_a_truncated_file(two_trials, tmp_path):
    src = Path(two_trials["vg"]["recording"])
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    out = vgc("recordings", "recover", str(cut), "--json")
    assert out.returncode == 0, out.stderr
    fixed = Path(json.loads(out.stdout)["recovered"])
    assert fixed.is_file() and fixed.name == "cut.recovered.mcap"
    again = vgc("recordings", "recover", str(cut), "--out", str(fixed))
    assert again.returncode == 2 and "already exists" in again.stderr


def test_compare_refuses_a_file_that_is_not_a_recording(tmp_path, two_trials):
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    out = vgc("compare", str(junk), two_trials["vg"]["recording"])
    assert out.returncode == 2 and "not an MCAP file" in out.stderr
    missing = vgc("compare", str(tmp_path / "none.mcap"), two_trials["vg"]["recording"])
    assert missing.returncode == 2 and "cannot open" in missing.stderr


def test_compare_says_when_it_is_not_like_for_like(two_trials):
    """The paper's VG gains are ~2.5x stiffer than its PID's on this model (issue 13):
    the comparison says so; VG matched to the PID is like for like and does not."""
    pid = two_trials["pid"]["recording"]
    out = vgc("compare", pid, two_trials["vg"]["recording"], "--json")
    paper = json.loads(out.stdout)
    assert paper["gain_ratio"]["kp"] > 2
    assert any("mostly stiffness" in w for w in paper["warnings"]), paper["warnings"]
    assert any("lag slope" in w for w in paper["warnings"]), paper["warnings"]
    assert paper["headline"]["sentence"].startswith("VG's mean S is")
    run = vgc("run", "--path", "circle", "--controller", "vg", "--vg-gains", "matched",
              "--duration", "2", "--json")  # fmt: skip
    assert run.returncode == 0, run.stderr
    matched = json.loads(vgc("compare", pid, json.loads(run.stdout)["recording"], "--json").stdout)
    assert matched["gain_ratio"]["kp"] == pytest.approx(1.0, abs=0.1)
    assert matched["gain_ratio"]["kd"] == pytest.approx(1.0, abs=0.1)
    assert not any("stiffness" in w for w in matched["warnings"]), matched["warnings"]


def test_notes_and_tags_from_the_command_line_filter_the_listing(two_trials, capsys):
    from vgc_cli.main import main

    def here(*args: str) -> tuple[int, str, str]:  # in this process: no start-up per call
        code = main(list(args))
        out = capsys.readouterr()
        return code, out.out, out.err

    pid = Path(two_trials["pid"]["recording"]).name
    vg = Path(two_trials["vg"]["recording"]).name
    assert here("recordings", "tag", pid, "baseline", "day 1")[0] == 0
    assert here("recordings", "tag", vg, "day 1")[0] == 0
    code, out, _ = here("recordings", "note", vg, "tip marker loose")
    assert code == 0 and "tip marker loose" in out
    listed = json.loads(here("recordings", "ls", "--tag", "day 1", "--json")[1])
    assert {r["name"] for r in listed["recordings"]} == {pid, vg}
    only = json.loads(here("recordings", "ls", "--search", "MARKER", "--json")[1])
    assert [r["name"] for r in only["recordings"]] == [vg]
    assert only["recordings"][0]["tags"] == ["day 1"]
    code, out, _ = here("recordings", "tag", pid, "--remove", "baseline")
    assert code == 0 and "tags [day 1]" in out
    table = here("recordings", "ls", "--controller", "vg")[1]
    assert vg in table and pid not in table and "day 1" in table
    code, _, err = here("recordings", "tag", pid, "no;semicolons")
    assert code == 2 and "tags" in err
    code, _, err = here("recordings", "note", "nothing.mcap", "x")
    assert code == 2 and "nothing.mcap" in err
