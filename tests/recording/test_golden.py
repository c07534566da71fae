"""Golden recordings: files written by each format version (v1-*, v2-*), kept in
tests/data/golden with what they must read back as. Every later version of the reader
must still read them the same (the mcap project keeps conformance files beside their
expected JSON in the same spirit). To add one for a new format version, write it with
that version and its expected JSON beside it; never regenerate an old one."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vgc_core.recording import Recording, list_recordings

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden"
FILES = sorted(GOLDEN.glob("*.mcap"))


def test_there_are_golden_files_for_the_current_version():
    from vgc_core.recording import format as fmt

    assert any(f.name.startswith(f"v{fmt.FORMAT_VERSION}-") for f in FILES)
    assert all(f.with_suffix(".json").is_file() for f in FILES)


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_a_golden_recording_reads_back_as_recorded(path):
    expected = json.loads(path.with_suffix(".json").read_text())
    with Recording.open(path) as rec:
        summary = rec.summary().to_dict()
        summary.pop("path")
        st = rec.state()
        assert set(summary) == set(expected["summary"])
        for key, value in expected["summary"].items():
            if isinstance(value, float):
                assert summary[key] == pytest.approx(value, rel=1e-12), key
            else:
                assert summary[key] == value, key
        assert rec.labels == expected["labels"]
        assert sorted(rec.metadata) == expected["metadata_keys"]
        assert rec.end == expected["end"]
        assert len(st) == expected["samples"]
        assert float(st.t[-1]) == pytest.approx(expected["t_last"], rel=1e-12)
        assert float(st.x_actual.sum()) == pytest.approx(expected["x_actual_sum"], rel=1e-12)
        assert float(st.kp.sum()) == pytest.approx(expected["kp_sum"], rel=1e-12)
        for key in ("rods_desired", "lambda_vec", "ki"):  # format 2: rebuilt from plan.npz, gains
            if f"{key}_sum" in expected:
                total = float(getattr(st, key).sum())
                assert total == pytest.approx(expected[f"{key}_sum"], rel=1e-12), key


def test_the_golden_folder_lists_cleanly():
    rows = {r.name: r for r in list_recordings(GOLDEN)}
    assert set(rows) == {f.name for f in FILES}
    assert all(r.status == "completed" for r in rows.values())
