"""S_osc in recordings: written beside S, read back, and recomputed for files written
before it existed (format version 1 without S_osc and mean_S_osc, written by the
format-1 writer of tests/recording/v1.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import orjson
import pytest
from mcap.reader import make_reader

from tests.recording.conftest import concat
from tests.recording.v1 import write_v1
from vgc_core.fluctuation import FluctuationMeter, oscillation_index, sample_stride
from vgc_core.recording import TOPIC_STATE, Recording, compare_recordings, trial_series
from vgc_core.recording.legacy import osc_at_steps


@pytest.fixture(scope="module")
def old_file(recorded, tmp_path_factory) -> Path:
    result, blocks = recorded
    out = tmp_path_factory.mktemp("old") / "old.mcap"
    return write_v1(result.recording, blocks, out, with_osc=False)


def _state_messages(path: str) -> list[dict]:
    with open(path, "rb") as f:
        return [orjson.loads(m.data) for _s, _c, m in make_reader(f).iter_messages([TOPIC_STATE])]


def test_state_messages_carry_S_osc_beside_S(recorded):
    result, blocks = recorded
    msgs = _state_messages(result.recording)
    # both are defined from the fifth sample (step 40 at 1 kHz and 10 ms) on
    assert [("S" in m, "S_osc" in m) for m in msgs] == [(k >= 40, k >= 40) for k in range(3000)]
    np.testing.assert_array_equal([m["S_osc"] for m in msgs[40:]], concat(blocks, "S_osc")[40:])


def test_S_osc_and_its_mean_read_back_equal_the_trial_result(recorded):
    result, blocks = recorded
    with Recording.open(result.recording) as rec:
        state = rec.state()
        np.testing.assert_array_equal(state.S_osc, concat(blocks, "S_osc"))
        assert float(rec.end["mean_S_osc"]) == result.mean_S_osc
        summary = rec.summary()
        assert summary.mean_S_osc == result.mean_S_osc and summary.mean_S == result.mean_S
        assert summary.to_dict()["mean_S_osc"] == result.mean_S_osc
        meter = FluctuationMeter(sample_stride(1 / rec.rate_hz, rec.sample_period_s))
        np.testing.assert_allclose(meter.update_both(state.tracking_error)[1], state.S_osc,
                                   rtol=1e-12, equal_nan=True)  # fmt: skip
        stats, series = trial_series(rec)
    assert stats.mean_S_osc == pytest.approx(result.mean_S_osc, rel=1e-12)
    assert series["S_osc"].shape == series["S"].shape == series["t_S"].shape
    np.testing.assert_allclose(series["S_osc"], state.S_osc[::10], rtol=1e-12, equal_nan=True)


def test_a_file_written_before_S_osc_opens_and_has_it_recomputed(recorded, old_file):
    result, blocks = recorded
    assert not any("S_osc" in m for m in _state_messages(str(old_file)))
    with Recording.open(old_file, verify=True) as rec:
        assert rec.status == "completed" and rec.problems == []
        assert "mean_S_osc" not in rec.end
        summary = rec.summary()
        assert summary.mean_S == result.mean_S and summary.mean_S_osc is None
        state = rec.state()
        np.testing.assert_array_equal(state.S, concat(blocks, "S"))
        np.testing.assert_allclose(state.S_osc, concat(blocks, "S_osc"), rtol=1e-12,
                                   equal_nan=True)  # fmt: skip
        # a range read that starts late reads the window's earlier samples too
        part = rec.state(1.0, 1.5)
        np.testing.assert_allclose(part.S_osc, concat(blocks, "S_osc")[1000:1500], rtol=1e-12)
        early = rec.state(0.0, 0.05)  # the first window fills at step 40
        assert np.isnan(early.S_osc[:40]).all() and np.isfinite(early.S_osc[40:]).all()
        stats, _series = trial_series(rec)
    assert stats.mean_S_osc == pytest.approx(result.mean_S_osc, rel=1e-12)


def test_comparing_old_and_new_files_gives_both_reductions(recorded, old_file):
    result, _ = recorded
    comparison = compare_recordings(result.recording, old_file)
    d = comparison.to_dict()
    assert d["a"]["mean_S_osc"] == pytest.approx(d["b"]["mean_S_osc"], rel=1e-12)
    assert d["mean_S_reduction_percent"] == 0.0
    assert d["mean_S_osc_reduction_percent"] == pytest.approx(0.0, abs=1e-9)


def test_recomputation_leaves_windows_over_missing_samples_undefined(rng):
    """A damaged file may have lost a chunk: no window may span the gap, and no step
    may hold a sample older than one sampling period."""
    stride, window = 10, 5
    steps = np.arange(400)
    errors = rng.normal(scale=1e-3, size=(400, 3))
    full = osc_at_steps(steps, errors, stride, window)
    np.testing.assert_allclose(full[::stride], oscillation_index(errors[::stride]), rtol=1e-12,
                               equal_nan=True)  # fmt: skip
    keep = (steps < 105) | (steps >= 163)  # steps 105..162 lost: samples 110..160
    got = osc_at_steps(steps[keep], errors[keep], stride, window)
    k = steps[keep]
    np.testing.assert_array_equal(got[k < 105], full[:105])
    # the first window after the gap without it starts at sample 170: full from 210 on
    assert np.isnan(got[(k >= 163) & (k < 210)]).all()
    np.testing.assert_array_equal(got[k >= 210], full[210:])
