"""The trial manager: owns the one robot and runs at most one trial at a time.

A trial runs the core control loop on its own thread, paced to the wall clock, and is
recorded; requests only start, stop or look. Starting a trial while one runs raises
``TrialConflict`` (HTTP 409 with the running trial's id). ``stop`` ends a trial at the
next 10 ms block; ``emergency_stop`` zeroes the outputs at once and aborts it; both
keep the recording.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np

from vgc_core import ControlLoop, plan_trial
from vgc_core.backends.select import make_backend
from vgc_core.loop import TrialResult
from vgc_core.recording import TrialRecorder
from vgc_core.spec import TrialSpec

from .errors import TrialConflict, UnknownTrial
from .settings import Settings
from .telemetry import TelemetryHub

__all__ = ["Trial", "TrialManager"]

ACTIVE = ("planning", "running", "stopping")


@dataclass
class Trial:
    """One trial the server ran or runs."""

    id: str
    spec: TrialSpec
    created_at: str
    status: str = "planning"
    loop: ControlLoop | None = None
    result: TrialResult | None = None
    recording: str | None = None
    thread: threading.Thread | None = field(default=None, repr=False)
    final_progress: float = 0.0
    estop_requested: bool = False
    """An emergency stop arrived while the trial was still being planned."""

    @property
    def progress(self) -> float:
        return self.loop.progress if self.loop is not None else self.final_progress

    def to_public(self) -> dict[str, object]:
        return {
            "id": self.id,
            "status": self.status,
            "progress": self.progress,
            "created_at": self.created_at,
            "spec": self.spec.to_dict(),
            "recording": self.recording,
            "result": _result_dict(self.result),
        }


def _result_dict(result: TrialResult | None) -> dict[str, object] | None:
    if result is None:
        return None
    d = result.to_dict()
    for key in ("mean_S", "rms_error_m", "max_error_m"):
        value = d[key]
        if isinstance(value, float) and not np.isfinite(value):
            d[key] = None
    return d


class TrialManager:
    """Starts, stops and remembers trials on the server's backend."""

    def __init__(self, settings: Settings, hub: TelemetryHub) -> None:
        self.settings = settings
        self.hub = hub
        self.backend = make_backend(
            settings.backend,
            settings.serial_port,
            watchdog_ms=settings.watchdog_ms,
            reply_timeout_ms=settings.reply_timeout_ms,
            rod_speed_limit=settings.rod_speed_limit,
        )
        self._lock = threading.Lock()
        self._trials: dict[str, Trial] = {}
        self._ids = itertools.count(1)
        self._current: Trial | None = None
        self.scene = None
        """The 3-D scene (ArmScene), set by the app when it runs one."""

    # -- queries -------------------------------------------------------------------
    def list(self) -> list[Trial]:
        return list(self._trials.values())

    def get(self, trial_id: str) -> Trial:
        try:
            return self._trials[trial_id]
        except KeyError:
            raise UnknownTrial(f"no trial with id {trial_id!r}") from None

    @property
    def current(self) -> Trial | None:
        """The trial that is planning, running or stopping, if any."""
        trial = self._current
        return trial if trial is not None and trial.status in ACTIVE else None

    # -- commands ------------------------------------------------------------------
    def start(self, spec: TrialSpec, record: bool = True) -> Trial:
        """Plan, open the recording and start the trial; raises before anything moves
        on bad input (InvalidParameter, UnreachablePath, RecordingWriteError)."""
        with self._lock:
            if self.current is not None:
                raise TrialConflict(self.current.id)
            trial = Trial(id=f"t{next(self._ids)}-{int(time.time())}", spec=spec,
                          created_at=datetime.now(UTC).isoformat())  # fmt: skip
            self._current = trial
        try:
            path = spec.build_path()
            controller = spec.build_controller()
            plan = plan_trial(self.backend.geometry, path, spec.rate_hz, spec.duration)
            loop = ControlLoop(self.backend, controller, plan, realtime=True)
            recorder = None
            if record:
                recorder = TrialRecorder(self.settings.recordings, plan, controller, self.backend,
                                         realtime=True)  # fmt: skip
                recorder.open()
                recorder.on_fault = loop.abort
                loop.subscribe(recorder)
                trial.recording = recorder.path.name if recorder.path else None
        except Exception:
            with self._lock:
                self._trials.pop(trial.id, None)
                self._current = None
            raise
        with self._lock:
            trial.loop = loop
            if trial.estop_requested:  # pressed while we were planning: never move
                loop.abort("emergency stop")
        self.hub.set_rate(plan.rate_hz)
        loop.subscribe(self.hub)
        if self.scene is not None:
            self.scene.start_trial(plan.x_desired, f"{controller.kind.upper()} on the {path.kind}")
            loop.subscribe(self.scene)
        trial.status = "running"
        self._trials[trial.id] = trial
        trial.thread = threading.Thread(target=self._run, args=(trial, recorder),
                                        name=f"trial-{trial.id}", daemon=True)  # fmt: skip
        trial.thread.start()
        self.hub.publish_status(trial.to_public())
        return trial

    def _run(self, trial: Trial, recorder: TrialRecorder | None) -> None:
        result = trial.loop.run()
        if recorder is not None:
            recorder.finish(result)
            if recorder.error is not None and result.status == "completed":
                result = _replace(result, status="aborted", reason=recorder.error)
            result = _replace(result, recording=trial.recording)
        trial.result = result
        trial.final_progress = trial.loop.progress
        trial.loop = None  # the plan and buffers go: memory stays flat over many trials
        trial.status = result.status
        if self.scene is not None:
            self.scene.end_trial(result.status, result.reason)
        self.hub.publish_status(trial.to_public())

    def stop(self, trial_id: str) -> Trial:
        """End the trial at the next block (status 'stopped')."""
        trial = self.get(trial_id)
        if trial.status in ("running",) and trial.loop is not None:
            trial.status = "stopping"
            trial.loop.stop()
            self.hub.publish_status(trial.to_public())
        return trial

    def emergency_stop(self) -> Trial | None:
        """Zero the motor outputs now and abort the running trial, if any."""
        self.backend.zero_outputs()
        with self._lock:
            trial = self.current
            if trial is not None:
                if trial.loop is not None:
                    trial.loop.abort("emergency stop")
                else:
                    trial.estop_requested = True
        return trial

    def wait(self, trial_id: str, timeout: float | None = None) -> Trial:
        trial = self.get(trial_id)
        if trial.thread is not None:
            trial.thread.join(timeout)
        return trial

    def shutdown(self) -> None:
        """Abort a running trial (its recording is finished) and wait for it."""
        trial = self.current
        if trial is not None and trial.loop is not None:
            trial.loop.abort("the server is shutting down")
            if trial.thread is not None:
                trial.thread.join(30)


def _replace(result: TrialResult, **changes: object) -> TrialResult:
    return dataclasses.replace(result, **changes)
