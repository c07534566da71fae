"""The recordings index: it lists what the folder holds (the files are the truth), keeps
notes and tags through a deleted or damaged index, and never breaks on a hostile folder."""

from __future__ import annotations

import os
import shutil
import sqlite3

import pytest

from vgc_core import CirclePath, Controller, InvalidParameter, Simulator, StepPath, run_trial
from vgc_core.defaults import paper_gains
from vgc_core.errors import UnknownRecording
from vgc_core.recording import list_recordings
from vgc_core.recording.index import INDEX_NAME, NOTES_FOLDER, Query, RecordingIndex


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """Four short recordings (2 paths x 2 controllers), written once for the module."""
    folder = tmp_path_factory.mktemp("index-source")
    for kind, path in (("step", StepPath()), ("circle", CirclePath())):
        for ctl in ("pid", "vg"):
            run_trial(Simulator(), Controller(paper_gains(kind, ctl)), path, duration_s=0.1,
                      recordings=folder)  # fmt: skip
    return folder


@pytest.fixture
def folder(source, tmp_path):
    f = tmp_path / "recordings"
    shutil.copytree(source, f)
    return f


def _names(rows) -> set[str]:
    return {r["name"] for r in rows}


def test_the_index_lists_what_the_folder_holds_sorted_and_filtered(folder):
    idx = RecordingIndex(folder)
    rows = idx.query()
    direct = list_recordings(folder)
    assert [r["name"] for r in rows] == [s.name for s in direct]  # newest first, same rows
    for row, s in zip(rows, direct, strict=True):
        assert (row["mean_S"], row["status"], row["size_bytes"]) == (s.mean_S, s.status,
                                                                      s.size_bytes)  # fmt: skip
    assert len(idx.query(Query(controller="vg"))) == 2
    assert {r["path_kind"] for r in idx.query(Query(path_kind="step"))} == {"step"}
    by_s = idx.query(Query(sort="mean_S", descending=False))
    assert [r["mean_S"] for r in by_s] == sorted(r["mean_S"] for r in rows)
    assert len(idx.query(Query(limit=2, offset=1))) == 2
    with pytest.raises(InvalidParameter, match="sort"):
        Query(sort="name; DROP TABLE recordings")


def test_new_changed_and_deleted_files_are_seen_at_the_next_listing(folder):
    idx = RecordingIndex(folder)
    first = idx.query()
    run_trial(Simulator(), Controller(paper_gains("line", "pid")), StepPath(), duration_s=0.1,
              recordings=folder)  # fmt: skip
    assert len(idx.query()) == len(first) + 1
    victim = folder / first[0]["name"]
    victim.unlink()
    assert first[0]["name"] not in _names(idx.query())
    damaged = folder / first[1]["name"]
    with open(damaged, "r+b") as f:
        f.truncate(damaged.stat().st_size // 2)
    row = next(r for r in idx.query() if r["name"] == first[1]["name"])
    assert row["status"] in ("incomplete", "unreadable")  # read again: its size changed
    assert idx.sync() == {"added": 0, "updated": 0, "removed": 0}  # nothing left to do


def test_notes_and_tags_survive_a_deleted_index_and_a_rebuild(folder):
    idx = RecordingIndex(folder)
    name = idx.query()[0]["name"]
    row = idx.annotate(name, notes="warm-up run, arm cold", tags=["warmup", "day 1"])
    assert (row["notes"], row["tags"]) == ("warm-up run, arm cold", ["warmup", "day 1"])
    idx.annotate(name, tags=["warmup"])  # notes left out: kept
    assert idx.query(Query(tag="warmup"))[0]["notes"] == "warm-up run, arm cold"
    assert idx.query(Query(text="ARM COLD"))[0]["name"] == name
    assert idx.all_tags() == [("warmup", 1)]
    idx.close()
    for suffix in ("", "-wal", "-shm"):
        if os.path.exists(str(folder / INDEX_NAME) + suffix):
            os.unlink(str(folder / INDEX_NAME) + suffix)
    again = RecordingIndex(folder)
    hit = again.query(Query(tag="warmup"))
    assert [r["name"] for r in hit] == [name] and hit[0]["notes"] == "warm-up run, arm cold"
    again.rebuild()
    assert again.query(Query(tag="warmup"))[0]["tags"] == ["warmup"]


def test_bad_notes_and_tags_are_refused_naming_what_is_allowed(folder):
    idx = RecordingIndex(folder)
    name = idx.query()[0]["name"]
    for tags in (["a" * 41], ["-leading"], ["semi;colon"], [3], ["t"] * 21):
        with pytest.raises(InvalidParameter, match="tags"):
            idx.annotate(name, tags=tags)
    with pytest.raises(InvalidParameter, match="notes"):
        idx.annotate(name, notes="x" * 10_001)
    with pytest.raises(UnknownRecording):
        idx.annotate("../escape.mcap", notes="no")
    assert idx.annotate(name, tags=["ok", "ok"])["tags"] == ["ok"]  # duplicates dropped


def test_a_damaged_foreign_or_linked_index_never_breaks_the_listing(folder, tmp_path):
    expected = _names(RecordingIndex(folder).query())
    for suffix in ("", "-wal", "-shm"):
        if os.path.exists(str(folder / INDEX_NAME) + suffix):
            os.unlink(str(folder / INDEX_NAME) + suffix)
    (folder / INDEX_NAME).write_bytes(b"this is not a database" * 100)
    idx = RecordingIndex(folder)
    assert _names(idx.query()) == expected and not idx.in_memory  # rebuilt on disk
    sqlite3.connect(folder / INDEX_NAME).execute("PRAGMA user_version").fetchone()
    idx.close()
    os.unlink(folder / INDEX_NAME)
    elsewhere = tmp_path / "elsewhere.sqlite"
    elsewhere.write_bytes(b"")
    os.symlink(elsewhere, folder / INDEX_NAME)
    linked = RecordingIndex(folder)
    assert linked.in_memory and _names(linked.query()) == expected
    assert elsewhere.read_bytes() == b""  # the link's target was never written
    # A damaged notes file is ignored, not fatal; a linked one is never followed.
    (folder / NOTES_FOLDER).mkdir(exist_ok=True)
    name = sorted(expected)[0]
    (folder / NOTES_FOLDER / f"{name}.json").write_text("{broken")
    secret = tmp_path / "secret.json"
    secret.write_text('{"notes": "secret", "tags": []}')
    other = sorted(expected)[1]
    os.symlink(secret, folder / NOTES_FOLDER / f"{other}.json")
    reread = RecordingIndex(folder)
    reread.rebuild()
    rows = {r["name"]: r for r in reread.query()}
    assert rows[name]["notes"] == "" and rows[other]["notes"] == ""


def test_a_folder_in_the_index_s_place_lists_from_memory(folder):
    for suffix in ("", "-wal", "-shm"):
        if os.path.exists(str(folder / INDEX_NAME) + suffix):
            os.unlink(str(folder / INDEX_NAME) + suffix)
    os.mkdir(folder / INDEX_NAME)
    idx = RecordingIndex(folder)
    assert idx.in_memory and len(idx.query()) == 4


def test_an_index_deleted_under_a_running_reader_is_rebuilt_on_disk(folder):
    idx = RecordingIndex(folder)
    name = idx.query()[0]["name"]
    idx.annotate(name, tags=["kept"])
    for suffix in ("", "-wal", "-shm"):
        if os.path.exists(str(folder / INDEX_NAME) + suffix):
            os.unlink(str(folder / INDEX_NAME) + suffix)
    rows = idx.query(Query(tag="kept"))
    assert [r["name"] for r in rows] == [name]
    assert (folder / INDEX_NAME).is_file() and not idx.in_memory
    assert len(RecordingIndex(folder).query(sync=False)) == 4  # the new file holds them all
