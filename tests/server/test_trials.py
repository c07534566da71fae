"""The trial manager in-process: one at a time, finished trials keep no buffers."""

from __future__ import annotations

import pytest

from server.errors import TrialConflict, UnknownTrial
from server.settings import Settings
from server.telemetry import TelemetryHub
from server.trials import TrialManager
from vgc_core import InvalidParameter, UnreachablePath
from vgc_core.spec import TrialSpec


def test_manager_runs_one_trial_and_releases_its_plan(tmp_path):
    manager = TrialManager(Settings(recordings=tmp_path, scene=False), TelemetryHub())
    trial = manager.start(TrialSpec(path="step", duration_s=0.3))
    with pytest.raises(TrialConflict) as busy:
        manager.start(TrialSpec(path="step", duration_s=0.3))
    assert busy.value.trial_id == trial.id
    manager.wait(trial.id, 30)
    assert trial.status == "completed" and trial.progress == 1.0
    assert (tmp_path / trial.recording).is_file()
    again = manager.start(TrialSpec(path="step", duration_s=0.2), record=False)
    manager.wait(again.id, 30)
    assert again.recording is None and [t.id for t in manager.list()] == [trial.id, again.id]


def test_bad_trials_are_refused_before_anything_moves(tmp_path):
    manager = TrialManager(Settings(recordings=tmp_path, scene=False), TelemetryHub())
    before = manager.describe()["config"]
    with pytest.raises(UnreachablePath):
        manager.start(TrialSpec(path="waypoints", points_m=((0.05, 0, 0.86), (0.05, 0, 1.5))))
    with pytest.raises(InvalidParameter):
        manager.start(TrialSpec(path="circle", radius_m=-1))
    assert manager.current is None and manager.list() == []
    assert manager.describe()["config"] == before
    assert list(tmp_path.glob("*.mcap")) == []
    with pytest.raises(UnknownTrial):
        manager.get("nope")


def test_emergency_stop_during_planning_keeps_the_robot_still(tmp_path):
    import threading

    manager = TrialManager(Settings(recordings=tmp_path, scene=False), TelemetryHub())
    spec = TrialSpec(path="circle", duration_s=120.0, rate_hz=5000.0)  # seconds to plan
    started: list = []
    worker = threading.Thread(target=lambda: started.append(manager.start(spec)))
    worker.start()
    while manager.current is None:
        pass
    assert manager.current.status == "planning"
    receipt = manager.emergency_stop()
    assert receipt.trial is manager.current and receipt.sent
    worker.join(120)
    trial = manager.wait(started[0].id, 60)
    assert trial.status == "aborted" and trial.result.reason == "emergency stop"
    assert trial.result.steps == 0
