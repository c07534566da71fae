"""The trial manager: owns the one robot and runs at most one trial at a time.

The robot itself, its control loop and the recorder live in the robot process
(``robot_process.py``): a trial is planned and run there, paced to the wall clock, and
recorded; this side only starts, stops and looks, and feeds each block of samples to
the telemetry hub and the 3-D scene. Starting a trial while one runs raises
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

from vgc_core.backends.base import SampleBlock
from vgc_core.geometry import Geometry
from vgc_core.loop import TrialResult
from vgc_core.spec import TrialSpec

from .errors import RobotProcessDied, TrialConflict, UnknownTrial
from .robot_process import RobotConfig, RobotProcess, TrialStarted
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
    result: TrialResult | None = None
    recording: str | None = None
    steps_total: int = 0
    steps_done: int = 0
    done: threading.Event = field(default_factory=threading.Event, repr=False)

    @property
    def progress(self) -> float:
        return self.steps_done / self.steps_total if self.steps_total else 0.0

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
    """Starts, stops and remembers trials on the server's robot."""

    def __init__(self, settings: Settings, hub: TelemetryHub) -> None:
        self.settings = settings
        self.hub = hub
        config = RobotConfig(
            backend=settings.backend, serial_port=settings.serial_port,
            watchdog_ms=settings.watchdog_ms, reply_timeout_ms=settings.reply_timeout_ms,
            rod_speed_limit=settings.rod_speed_limit, recordings=settings.recordings,
            plant=settings.plant, dynamics=settings.dynamics,
        )  # fmt: skip
        self.robot = RobotProcess(config, self._on_block, self._on_finished)
        self._lock = threading.Lock()
        self._trials: dict[str, Trial] = {}
        self._ids = itertools.count(1)
        self._current: Trial | None = None
        self._newest_config: np.ndarray | None = None
        self.scene = None
        """The 3-D scene (ArmScene), set by the app when it runs one."""

    # -- queries -------------------------------------------------------------------
    @property
    def geometry(self) -> Geometry:
        """The robot's geometry (what the robot process's backend uses)."""
        return self.robot.geometry

    def describe(self) -> dict[str, object]:
        """The backend's name, description and the arm's configuration (rad): during a
        trial the configuration of its newest block."""
        robot = {"backend": self.robot.backend_name, **self.robot.describe()}
        newest = self._newest_config
        if self.current is not None and newest is not None:
            robot["config"] = [float(v) for v in newest]
        return robot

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
        self.robot.ensure_ready()
        with self._lock:
            if self.current is not None:
                raise TrialConflict(self.current.id)
            trial = Trial(id=f"t{next(self._ids)}-{int(time.time())}", spec=spec,
                          created_at=datetime.now(UTC).isoformat())  # fmt: skip
            self._current = trial
            self._trials[trial.id] = trial
            try:  # an emergency stop from now on reaches the child after this
                reply = self.robot.start_trial(trial.id, spec, record)
            except Exception:
                self._forget(trial)
                raise
        try:
            started: TrialStarted = reply.result()
        except Exception:
            self._forget(trial)
            raise
        trial.recording = started.recording
        trial.steps_total = started.steps
        self.hub.set_rate(started.rate_hz)
        if self.scene is not None:
            label = f"{spec.controller.upper()} on the {spec.path}"
            self.scene.start_trial(started.desired_path, label)
        with self._lock:
            if trial.status == "planning":
                trial.status = "running"
        self.hub.publish_status(trial.to_public())
        return trial

    def _forget(self, trial: Trial) -> None:
        with self._lock:
            self._trials.pop(trial.id, None)
            if self._current is trial:
                self._current = None

    def _on_block(self, trial_id: str, block: SampleBlock) -> None:
        trial = self._trials.get(trial_id)
        if trial is not None:
            trial.steps_done = block.first + len(block)
        if len(block):
            self._newest_config = block.config[-1]
        self.hub(block)
        if self.scene is not None:
            self.scene(block)

    def _on_finished(self, trial_id: str, result: TrialResult | RobotProcessDied | None) -> None:
        trial = self._trials.get(trial_id)
        if trial is None:
            return
        if not isinstance(result, TrialResult):  # the robot process died under it
            why = str(result) if result is not None else "the server is shutting down"
            result = TrialResult.rejected(why, trial.spec.build_controller(), {})
            result = dataclasses.replace(result, status="aborted", recording=trial.recording)
        trial.result = result
        trial.status = result.status
        trial.done.set()
        if self.scene is not None:
            self.scene.end_trial(result.status, result.reason)
        self.hub.publish_status(trial.to_public())

    def stop(self, trial_id: str) -> Trial:
        """End the trial at the next block (status 'stopped')."""
        trial = self.get(trial_id)
        if trial.status == "running":
            trial.status = "stopping"
            self.robot.stop()
            self.hub.publish_status(trial.to_public())
        return trial

    def emergency_stop(self) -> Trial | None:
        """Zero the motor outputs now and abort the running trial, if any."""
        with self._lock:
            trial = self.current
            self.robot.emergency_stop()  # planning included: the trial then never moves
        return trial

    def wait(self, trial_id: str, timeout: float | None = None) -> Trial:
        trial = self.get(trial_id)
        trial.done.wait(timeout)
        return trial

    def shutdown(self) -> None:
        """Abort a running trial (its recording is finished), wait, end the robot process."""
        self.robot.close()
