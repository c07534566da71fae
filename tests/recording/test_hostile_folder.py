"""The recordings folder is hostile input: whatever it holds, reading it never crashes.

The listing, ``Recording.open``/``open_in``, ``trial_series`` and ``compare_recordings``
are run over a folder planted with every kind of damage (tests/recording/hostile.py)
and over random damage from a seeded generator. Only NotARecording (a sentence about
that file) or UnknownRecording (it is gone) may come out; a bad file is listed once,
flagged, with a problem sentence that names no folder; links are never followed.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.recording import hostile
from tests.recording.conftest import record
from vgc_core import NotARecording, UnknownRecording
from vgc_core.recording import (
    Recording,
    compare_recordings,
    list_recordings,
    resolve_recording,
    trial_series,
)

ALLOWED = (NotARecording, UnknownRecording)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    """A real 1 s recording (the seed) and a different one outside any hostile folder."""
    made = tmp_path_factory.mktemp("seeds")
    seed = Path(record(made / "a", "vg", 1.0).recording)
    outside = Path(record(made / "b", "pid", 0.5).recording)
    return seed, outside


@pytest.fixture(scope="module")
def hostile_folder(tmp_path_factory, seeds):
    seed, outside = seeds
    folder = tmp_path_factory.mktemp("hostile") / "recordings"
    planted = hostile.plant(folder, seed, outside)
    yield folder, planted
    hostile.restore_permissions(folder)


def _json_safe(value) -> None:
    """What the server does with the value: strict JSON (no NaN, no infinity)."""
    json.dumps(value, allow_nan=False).encode("utf-8")


def _check_sentence(message: str, name: str, folder: Path) -> None:
    assert message and name in message, message
    for secret in (str(folder), str(folder.resolve()), str(folder.parent)):
        assert secret not in message, message


def test_the_listing_flags_every_bad_entry_once_and_follows_no_link(hostile_folder, seeds):
    folder, planted = hostile_folder
    rows = list_recordings(folder)
    names = [r.name for r in rows]
    assert len(names) == len(set(names)), "an entry was listed twice"
    expected = {p.name: p for p in planted if p.expect != "absent"}
    assert set(names) == set(expected)
    outside = seeds[1]
    outside_summary = Recording.open(outside).summary()
    for row in rows:
        p = expected[row.name]
        d = row.to_dict()
        d.pop("path")
        _json_safe(d)
        if p.expect == "ok":
            assert row.status in ("completed", "stopped", "aborted"), (p, row)
            assert row.problem is None, (p, row)
            continue
        wanted = hostile.BAD_STATES if p.expect == "flagged" else (p.expect,)
        assert row.status in wanted, (p, row)
        assert row.problem and len(row.problem) > 10, (p, row)
        for secret in (str(folder), str(folder.parent), str(outside.parent)):
            assert secret not in row.problem, (p, row)
    links = [r for r in rows if r.name.startswith("link_")]
    assert len(links) == 4
    for row in links:
        assert "link" in row.problem
        assert row.size_bytes == 0 and row.start_time == "" and row.duration_s is None
        assert row.start_time != outside_summary.start_time
        assert row.size_bytes != outside_summary.size_bytes


def _read_all(folder: Path, name: str, good: Path) -> str:
    """Open, summarise, plot and compare one entry; the outcome for failure messages."""
    try:
        rec = Recording.open_in(folder, name)
    except ALLOWED as err:
        _check_sentence(str(err), name, folder)
        return type(err).__name__
    with rec:
        summary = rec.summary().to_dict()
        summary.pop("path")
        _json_safe(summary)
        _json_safe({"metadata": rec.metadata, "end": rec.end})
        try:
            stats, series = trial_series(rec)
        except NotARecording as err:
            _check_sentence(str(err), name, folder)
            return "no series"
        _json_safe(stats.to_dict())
        assert np.isfinite(series["t"]).all()
        try:
            _json_safe(compare_recordings(rec, good).to_dict())
        except NotARecording as err:
            _check_sentence(str(err), name, folder)
            return "no comparison"
    return "read"


def test_every_entry_opens_plots_and_compares_or_says_why(hostile_folder):
    folder, planted = hostile_folder
    good = Recording.open_in(folder, "good.mcap")
    outcomes = {}
    for p in planted:
        if p.expect == "absent" or "\\" in p.name:
            continue
        outcomes[p.name] = _read_all(folder, p.name, good)
        if p.expect == "unreadable":
            assert outcomes[p.name] in ("NotARecording", "UnknownRecording"), p
    assert outcomes["good.mcap"] == "read"
    for name in ("cols_not_npz.mcap", "cols_nan.mcap", "cols_huge.mcap", "end_mean_nan.mcap"):
        assert outcomes[name] == "read", name  # from /control/state, or NaN as data


def test_a_damaged_columns_attachment_is_ignored_for_the_state_messages(hostile_folder):
    folder, _ = hostile_folder
    with Recording.open_in(folder, "good.mcap") as good:
        expected = good.columns()
    for name in ("cols_not_npz", "cols_missing_key", "cols_short_t", "cols_shape", "cols_2d_t",
                 "cols_text", "cols_object", "cols_unsorted", "cols_fewer_than_steps"):  # fmt: skip
        with Recording.open_in(folder, f"{name}.mcap") as rec:
            cols = rec.columns()
            assert rec.status == "incomplete" and "columns.npz" in "; ".join(rec.problems), name
        for key, values in expected.items():
            np.testing.assert_array_equal(cols[key], values, err_msg=f"{name}: {key}")


def test_links_are_never_followed_by_name(hostile_folder):
    folder, _ = hostile_folder
    for name in ("link_dangling.mcap", "link_outside.mcap", "link_inside.mcap", "link_loop.mcap"):
        with pytest.raises(UnknownRecording, match="link") as err:
            resolve_recording(folder, name)
        _check_sentence(str(err.value), name, folder)
        with pytest.raises(ALLOWED, match="link"):
            Recording.open_in(folder, name)


def test_things_that_are_not_files_are_refused_without_blocking(hostile_folder):
    folder, _ = hostile_folder
    for name, word in (("a_folder.mcap", "folder"), ("fifo.mcap", "not a regular file")):
        started = time.monotonic()
        with pytest.raises(NotARecording, match=word) as err:
            Recording.open_in(folder, name)
        assert time.monotonic() - started < 5
        _check_sentence(str(err.value), name, folder)


def test_crafted_metadata_is_refused_with_the_key_named(hostile_folder):
    folder, _ = hostile_folder
    for stem, key in (("meta_version_word", "format_version"), ("meta_no_start", "start_time_ns"),
                      ("meta_start_huge", "start_time_ns"), ("meta_no_rate", "rate_hz"),
                      ("meta_rate_nan", "rate_hz"), ("meta_rate_huge", "rate_hz"),
                      ("meta_period_zero", "sample_period_s")):  # fmt: skip
        with pytest.raises(NotARecording, match=key) as err:
            Recording.open_in(folder, f"{stem}.mcap")
        _check_sentence(str(err.value), f"{stem}.mcap", folder)
    with pytest.raises(NotARecording, match="upgrade"):
        Recording.open_in(folder, "meta_version_huge.mcap")
    ends = (("end_mean_nan", "mean_S"), ("end_steps_huge", "steps"),
            ("end_duration_inf", "duration_s"), ("end_status_odd", "status"))  # fmt: skip
    for stem, key in ends:
        with Recording.open_in(folder, f"{stem}.mcap") as rec:
            s = rec.summary()
            assert s.status == "incomplete" and key in s.problem, (stem, s)
            assert s.mean_S is None or np.isfinite(s.mean_S)


def test_unreadable_files_are_refused_with_a_sentence(tmp_path, seeds, monkeypatch):
    shutil.copyfile(seeds[0], tmp_path / "locked.mcap")
    real_open = os.open

    def refusing_open(path, flags, *args, **kw):
        if os.fspath(path).endswith("locked.mcap"):
            raise PermissionError(13, "Permission denied", os.fspath(path))
        return real_open(path, flags, *args, **kw)

    monkeypatch.setattr(os, "open", refusing_open)
    with pytest.raises(NotARecording, match="Permission denied") as err:
        Recording.open_in(tmp_path, "locked.mcap")
    _check_sentence(str(err.value), "locked.mcap", tmp_path)
    [row] = list_recordings(tmp_path)
    assert row.status == "unreadable" and "Permission denied" in row.problem
    assert str(tmp_path) not in row.problem


def test_a_file_deleted_or_swapped_between_listing_and_opening(tmp_path, seeds, monkeypatch):
    for name in ("stays.mcap", "vanishes.mcap", "swapped.mcap"):
        shutil.copyfile(seeds[0], tmp_path / name)
    outside = seeds[1]
    real = Recording.open_in.__func__

    def meddling(cls, folder, name, **kw):
        if name == "vanishes.mcap":
            (Path(folder) / name).unlink()
        elif name == "swapped.mcap":
            (Path(folder) / name).unlink()
            (Path(folder) / name).symlink_to(outside)
        return real(cls, folder, name, **kw)

    monkeypatch.setattr(Recording, "open_in", classmethod(meddling))
    rows = {r.name: r for r in list_recordings(tmp_path)}
    assert set(rows) == {"stays.mcap", "swapped.mcap"}  # a deleted file is simply gone
    assert rows["stays.mcap"].status == "completed"
    swapped = rows["swapped.mcap"]
    assert swapped.status == "unreadable" and "link" in swapped.problem
    assert swapped.size_bytes != Recording.open(outside).summary().size_bytes
    monkeypatch.undo()
    (tmp_path / "stays.mcap").unlink()
    with pytest.raises(UnknownRecording, match="stays.mcap"):
        Recording.open_in(tmp_path, "stays.mcap")


def _churn(folder: Path, seed_bytes: bytes, stop: threading.Event) -> None:
    """Write, grow, replace and delete files in ``folder`` until ``stop`` is set."""
    rng = np.random.default_rng(99)
    garbage = rng.integers(0, 256, 50_000, dtype=np.uint8).tobytes()
    i = 0
    while not stop.is_set():
        i += 1
        growing = folder / "growing.mcap"
        with open(growing, "wb") as f:
            for start in range(0, len(seed_bytes), 64 * 1024):
                f.write(seed_bytes[start : start + 64 * 1024])
                f.flush()
        tmp = folder / f"next-{i}.tmp"
        tmp.write_bytes(seed_bytes if i % 2 else garbage)
        os.replace(tmp, folder / "replaced.mcap")
        with open(folder / "blinking.mcap", "wb") as f:
            f.write(seed_bytes[: int(rng.integers(0, len(seed_bytes)))])
        (folder / "blinking.mcap").unlink()


def test_files_changing_and_vanishing_while_read(tmp_path, seeds):
    seed_bytes = seeds[0].read_bytes()
    (tmp_path / "steady.mcap").write_bytes(seed_bytes)
    stop = threading.Event()
    churn = threading.Thread(target=_churn, args=(tmp_path, seed_bytes, stop), daemon=True)
    churn.start()
    try:
        deadline = time.monotonic() + 3.0
        rounds = 0
        while time.monotonic() < deadline:
            rounds += 1
            rows = list_recordings(tmp_path)
            names = [r.name for r in rows]
            assert len(names) == len(set(names)) and "steady.mcap" in names
            for name in names:
                try:
                    with Recording.open_in(tmp_path, name) as rec:
                        trial_series(rec)
                except ALLOWED as err:
                    _check_sentence(str(err), name, tmp_path)
    finally:
        stop.set()
        churn.join(timeout=30)
    assert rounds > 3


DAMAGE = ("flip", "flips", "cut", "zero_span", "garbage_span", "drop_span", "repeat_span",
          "insert_garbage")  # fmt: skip


def _damage(data: bytes, kind: str, rng: np.random.Generator) -> bytes:
    """One random damage of ``kind``; never returns ``data`` unchanged."""
    size = len(data)
    at = int(rng.integers(0, size))
    span = int(rng.integers(1, 4096))
    noise = rng.integers(0, 256, span, dtype=np.uint8).tobytes()
    if kind == "flip":
        out = hostile.flip(data, at, int(rng.integers(0, 8)))
    elif kind == "flips":
        out = data
        for _ in range(int(rng.integers(2, 40))):
            out = hostile.flip(out, int(rng.integers(0, size)), int(rng.integers(0, 8)))
    elif kind == "cut":
        out = data[:at]
    elif kind == "zero_span":
        out = data[:at] + bytes(span) + data[at + span :]
    elif kind == "garbage_span":
        out = data[:at] + noise + data[at + span :]
    elif kind == "drop_span":
        out = data[:at] + data[at + span :]
    elif kind == "repeat_span":
        out = data[: at + span] + data[at : at + span] + data[at + span :]
    else:
        out = data[:at] + noise + data[at:]
    return out if out != data else data[:-1]


def test_random_damage_property(tmp_path, seeds):
    """Seeded and derandomised: the same 120 damaged files on every run."""
    seed_bytes = seeds[0].read_bytes()
    rng = np.random.default_rng(20260101)
    shutil.copyfile(seeds[0], tmp_path / "good.mcap")
    kinds = {}
    for i in range(120):
        kind = DAMAGE[i % len(DAMAGE)]
        name = f"d{i:03d}_{kind}.mcap"
        (tmp_path / name).write_bytes(_damage(seed_bytes, kind, rng))
        kinds[name] = kind
    rows = list_recordings(tmp_path)
    names = [r.name for r in rows]
    assert sorted(names) == sorted([*kinds, "good.mcap"])  # each file exactly once
    good = Recording.open_in(tmp_path, "good.mcap")
    for row in rows:
        if row.name == "good.mcap":
            assert row.status == "completed" and row.problem is None
            continue
        # every copy differs from the seed, and the CRCs cover every byte of it
        assert row.status in hostile.BAD_STATES, row
        assert row.problem and str(tmp_path) not in row.problem, row
        _read_all(tmp_path, row.name, good)


def test_a_large_file_is_not_read_whole_by_the_listing(tmp_path, seeds, monkeypatch):
    """Above the size limit the listing trusts the chunks' own CRCs, checked on reading."""
    data = bytearray(seeds[0].read_bytes())
    chunks = [(n, pos) for pos, opcode, n in hostile.records(bytes(data)) if opcode == 0x06]
    data[max(chunks)[1] + 200] ^= 0xFF  # inside the largest chunk's compressed records
    (tmp_path / "big.mcap").write_bytes(bytes(data))
    monkeypatch.setattr("vgc_core.recording.reader.CRC_CHECK_MAX_BYTES", 1000)
    [row] = list_recordings(tmp_path)
    assert row.status == "completed" and row.problem is None
    with Recording.open_in(tmp_path, "big.mcap") as rec:
        assert len(rec.state()) < 1000 and rec.status == "incomplete"
        assert any("damaged" in p for p in rec.problems)
    monkeypatch.undo()
    [row] = list_recordings(tmp_path)
    assert row.status == "incomplete" and "CRC" in row.problem
