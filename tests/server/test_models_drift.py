"""The API's models say what the core produces: a field added to TrialResult or to a
recording's summary (or the index's row) without the API model fails here, before a
client sees an undocumented field or misses a documented one."""

from __future__ import annotations

import dataclasses
import json

from server.models import RecordingPublic, ResultPublic
from vgc_core.loop import TrialResult
from vgc_core.recording.index import _COLUMNS
from vgc_core.recording.reader import RecordingSummary


def test_the_result_model_has_every_field_of_a_trial_result():
    core = {f.name for f in dataclasses.fields(TrialResult)}
    assert set(ResultPublic.model_fields) == core


def test_the_recording_model_has_every_field_the_index_lists():
    listed = set(_COLUMNS) | {"notes", "tags"}  # what GET /api/recordings sends
    summary = {f.name for f in dataclasses.fields(RecordingSummary)} - {"path"}  # never sent
    assert summary <= listed, summary - listed
    assert set(RecordingPublic.model_fields) == listed


def test_a_listed_row_validates_against_the_model(tmp_path):
    from vgc_core import Controller, Simulator, StepPath, run_trial
    from vgc_core.defaults import paper_gains
    from vgc_core.recording.index import RecordingIndex

    run_trial(Simulator(), Controller(paper_gains("step", "pid")), StepPath(), duration_s=0.05,
              recordings=tmp_path)  # fmt: skip
    (row,) = json.loads(RecordingIndex(tmp_path).query_json())
    assert set(row) == set(RecordingPublic.model_fields)
    RecordingPublic.model_validate(row)
