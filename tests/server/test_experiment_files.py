"""The experiments folder is hostile input like the rest of the recordings folder:
damaged, foreign, linked, huge or half-written files are skipped with a reason, and
the good ones come back interrupted (a server that starts never moves the robot)."""

from __future__ import annotations

import json
import os

import pytest

from server.experiment_models import parse_experiment
from server.experiments import FOLDER, STATE_FILE_BYTES, ExperimentQueue

BODY = {"name": "files", "grid": {"paths": ["step"], "duration_s": 0.2}, "repeats": 2}


@pytest.fixture
def folder(tmp_path):
    return tmp_path / "recordings"


def _queue(folder) -> ExperimentQueue:
    return ExperimentQueue(None, folder, simulated=True)  # never opened: nothing runs


def test_a_queued_experiment_comes_back_interrupted_with_its_definition(folder):
    first = _queue(folder).submit(parse_experiment(BODY))
    again = _queue(folder)
    state = again.get(first.id)
    assert state.status == "interrupted" and "restart" in state.message
    assert [r.run for r in state.records] == first.experiment.schedule()
    assert state.experiment.noise == first.experiment.noise  # stored resolved
    assert again.skipped == []
    # What it wrote is the file it reads back: a complete JSON document.
    doc = json.loads((folder / FOLDER / f"{first.id}.json").read_text())
    assert doc["format"] == "vgc-lab experiment" and doc["definition"]["noise"] != "none"


def test_bad_files_are_skipped_with_a_reason_and_the_good_one_still_loads(folder, tmp_path):
    good = _queue(folder).submit(parse_experiment(BODY))
    d = folder / FOLDER
    (d / "garbage.json").write_bytes(b"\x00\xff{not json")
    (d / "list.json").write_text("[1, 2, 3]")
    (d / "foreign.json").write_text(json.dumps({"format": "something else", "version": 1}))
    doc = json.loads((d / f"{good.id}.json").read_text())
    doc["records"] = doc["records"][:-1]  # runs that do not match the definition
    (d / "short.json").write_text(json.dumps({**doc, "id": "short"}))
    doc = json.loads((d / f"{good.id}.json").read_text())
    doc["definition"]["repeats"] = "many"
    (d / "badvalue.json").write_text(json.dumps({**doc, "id": "badvalue"}))
    outside = tmp_path / "elsewhere.json"
    outside.write_text((d / f"{good.id}.json").read_text().replace(good.id, "linked"))
    os.symlink(outside, d / "linked.json")
    os.mkdir(d / "folder.json")
    os.mkfifo(d / "pipe.json")
    with open(d / "huge.json", "wb") as f:
        f.truncate(STATE_FILE_BYTES + 10)
    (d / f"{good.id}.json.tmp").write_text("{half written")  # a crash mid-save
    q = _queue(folder)
    assert [e.id for e in q.list()] == [good.id]
    skipped = {line.split(":")[0]: line for line in q.skipped}
    assert set(skipped) == {"garbage.json", "list.json", "foreign.json", "short.json",
                            "badvalue.json", "linked.json", "folder.json", "pipe.json",
                            "huge.json"}  # fmt: skip
    assert "do not match" in skipped["short.json"]
    assert "larger than" in skipped["huge.json"]
    assert "not a regular file" in skipped["pipe.json"]


def test_a_folder_that_cannot_be_written_says_so_instead_of_failing(folder):
    folder.mkdir()
    (folder / FOLDER).write_text("a file where the folder should be")
    state = _queue(folder).submit(parse_experiment(BODY))
    assert "not saved to disk" in state.message
