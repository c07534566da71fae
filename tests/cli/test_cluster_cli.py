"""``--scheduler ADDRESS`` of `vgc tune`, `vgc reproduce` and `vgc experiment run`: on a
Dask LocalCluster of two workers (``dask_scheduler``, tests/conftest.py) the command
prints what it prints without one; a bad address is one sentence and exit 2; and
``--help`` still loads nothing of Dask."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vgc_cli.main import main

EXPERIMENT = """
name = "cluster grid"
repeats = 2
seed = 5

[grid]
paths = ["step"]
controllers = ["pid", "vg"]
gain_presets = ["matched"]
duration_s = 0.3
"""


def vgc(capsys, *args: str) -> tuple[int, str, str]:
    """``vgc ARGS`` in this process (a subprocess would start its own interpreter and
    load the kernels: ~2.5 s each)."""
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_vgc_tune_on_the_cluster_prints_what_it_prints_here(capsys, dask_scheduler):
    args = ("tune", "--path", "circle", "--budget", "16", "--duration", "0.3", "--json")
    code, here, err = vgc(capsys, *args)
    assert code == 0, err
    code, there, err = vgc(capsys, *args, "--scheduler", dask_scheduler)
    assert code == 0, err
    assert json.loads(there) == json.loads(here)  # the search is seeded; scores are exact
    assert set(json.loads(there)) == {"pid", "vg"}


def _runs(state: dict) -> list[tuple]:
    return [(t["label"], t["repeat"], t["seed"], t["status"], t["scores"])
            for t in sorted(state["trials"], key=lambda t: t["index"])]  # fmt: skip


def test_a_simulated_experiment_on_the_cluster_gives_the_same_runs(
    capsys, tmp_path, dask_scheduler
):
    (tmp_path / "exp.toml").write_text(EXPERIMENT)
    code, out, err = vgc(capsys, "experiment", "run", "exp.toml", "--json",
                         "--recordings", "here")  # fmt: skip
    assert code == 0, err
    here = json.loads(out)
    code, out, err = vgc(capsys, "experiment", "run", "exp.toml", "--json",
                         "--recordings", "there", "--scheduler", dask_scheduler)  # fmt: skip
    assert code == 0, err
    there = json.loads(out)
    assert there["status"] == "completed" and there["done"] == 4
    assert _runs(there) == _runs(here)  # the noise seeds and every score
    assert there["summary"] == here["summary"]
    # Each run's recording came back from its worker into --recordings, named in its record.
    stored = sorted(Path("there").glob("*.mcap"))
    assert len(stored) == 4
    assert {t["recording"] for t in there["trials"]} == {p.name for p in stored}
    state = Path("there") / "experiments" / f"{there['id']}.json"
    assert json.loads(state.read_text())["status"] == "completed"
    code, report, err = vgc(capsys, "experiment", "report", str(state))
    assert code == 0 and "VG step matched vs PID step matched:" in report, err


@pytest.mark.parametrize("args,says", [
    (("tune", "--budget", "4", "--duration", "0.1", "--scheduler", "garbage"),
     "scheduler 'garbage' is not a Dask scheduler address like tcp://HOST:8786"),
    (("reproduce", "--quick", "--out", "study", "--scheduler", "nonsense://h:1"),
     "unknown scheme 'nonsense'"),
    (("experiment", "run", "exp.toml", "--scheduler", "tcp://127.0.0.1"), "missing port"),
    (("experiment", "run", "exp.toml", "--server", "http://127.0.0.1:9",
      "--scheduler", "tcp://127.0.0.1:8786"), "give one or the other"),
])  # fmt: skip
def test_a_bad_scheduler_is_one_sentence_and_exit_2(capsys, tmp_path, args, says):
    (tmp_path / "exp.toml").write_text(EXPERIMENT)
    code, out, err = vgc(capsys, *args)
    assert code == 2 and out == ""
    assert err.startswith("vgc: error: ") and says in err and "Traceback" not in err
    assert not Path("study").exists()  # refused before any experiment ran


@pytest.mark.parametrize("command", ["tune", "reproduce", "experiment run"])
def test_help_names_the_option_and_loads_nothing_of_dask(command):
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "vgc_cli",
                           *command.split(), "--help"], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "--scheduler ADDRESS" in proc.stdout and "vgc-lab[cluster]" in proc.stdout
    loaded = {line.rsplit("|", 1)[1].strip().split(".")[0]
              for line in proc.stderr.splitlines() if line.startswith("import time:")}  # fmt: skip
    assert loaded.isdisjoint({"dask", "distributed", "tornado", "vgc_core"})
