"""`vgc --help` and usage errors answer at once: they import none of numba (the
compiled kernels), matplotlib, FastAPI or vgc_core itself (issue 16's start-up item).
The choices they print are literals in vgc_cli/choices.py; they must match vgc_core."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest

from vgc_cli import choices

HEAVY = ("numba", "matplotlib", "fastapi", "vgc_core", "viser", "mcap", "pyarrow")


def _imported(*args: str) -> tuple[subprocess.CompletedProcess[str], set[str]]:
    """Run ``vgc ARGS`` with ``-X importtime``; the top-level packages it imported."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "vgc_cli", *args],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    names = set()
    for line in proc.stderr.splitlines():
        if line.startswith("import time:") and line.count("|") == 2:
            names.add(line.rsplit("|", 1)[1].strip().split(".")[0])
    assert names, proc.stderr[-2000:]  # -X importtime reported something
    return proc, names


@pytest.mark.parametrize(
    "args",
    [("--help",), ("run", "--help"), ("serve", "--help"), ("rig", "--help"),
     ("recordings", "ls", "--help"), ("run", "--path", "nowhere")],
)  # fmt: skip
def test_help_and_usage_errors_load_nothing_heavy(args):
    proc, names = _imported(*args)
    assert proc.returncode in (0, 2), proc.stderr[-2000:]
    assert proc.stdout or "usage" in proc.stderr
    assert names.isdisjoint(HEAVY), sorted(names & set(HEAVY))


def test_a_command_that_runs_does_load_the_core():
    """The check above can fail: `vgc sensitivity` computes, so it imports vgc_core."""
    proc, names = _imported("sensitivity", "--config", "0.3", "0", "0.3", "0", "--direction", "x")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert {"vgc_core", "numba"} <= names


def test_the_literal_choices_match_the_core():
    from vgc_core.backends.rig import FAULT_HELP
    from vgc_core.backends.trackers import TRACKER_KINDS
    from vgc_core.controllers import ERROR_SOURCES
    from vgc_core.dynamics import DAMPING_PER
    from vgc_core.geometry import GEOMETRY_PRESETS
    from vgc_core.paths import PATH_KINDS
    from vgc_core.plants import PLANT_KINDS
    from vgc_core.recording.index import SORT_KEYS
    from vgc_core.spec import VG_GAIN_RULES

    assert tuple(PATH_KINDS) == choices.PATH_KINDS
    assert tuple(ERROR_SOURCES) == choices.ERROR_SOURCES
    assert tuple(VG_GAIN_RULES) == choices.VG_GAIN_RULES
    assert tuple(GEOMETRY_PRESETS) == choices.GEOMETRY_PRESETS
    assert tuple(PLANT_KINDS) == choices.PLANT_KINDS
    fields = {f.name for cls in PLANT_KINDS.values() for f in dataclasses.fields(cls)}
    assert tuple(sorted(fields)) == choices.PLANT_OPTIONS
    assert tuple(DAMPING_PER) == choices.DAMPING_PER
    assert tuple(SORT_KEYS) == choices.SORT_KEYS
    assert choices.RIG_FAULTS == FAULT_HELP
    assert tuple(TRACKER_KINDS) == choices.TRACKERS
