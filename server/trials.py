"""The trial manager: owns the one robot and runs at most one trial at a time.

The robot itself, its control loop and the recorder live in the robot process
(``server/robot/``): a trial is planned and run there, paced to the wall clock, and
recorded; this side only starts, stops and looks, and feeds each block of samples to
the telemetry hub and the 3-D scene. Starting a trial while one runs raises
``TrialConflict`` (HTTP 409 with the running trial's id). ``stop`` ends a trial at the
next 10 ms block, or before it moves if it is still planning; ``emergency_stop`` zeroes
the outputs at once through a channel of its own and aborts the trial; both keep the
recording.

The emergency stop never waits: it takes only ``_estop_lock``, which guards two
assignments and is never held across I/O, so it can be called from the event loop, a
signal handler or any thread, whatever else is happening.
"""

from __future__ import annotations

import asyncio
import dataclasses
import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Protocol

import numpy as np

from vgc_core.backends.base import SampleBlock
from vgc_core.controllers import Controller
from vgc_core.geometry import Geometry
from vgc_core.loop import TrialResult
from vgc_core.spec import TrialSpec
from vgc_core.trial import controller_without_plan

from .errors import ExperimentRunning, RobotProcessDied, TrialConflict, UnknownTrial
from .robot import EstopAck, RobotProcess, TrialStarted
from .robot.handle import DESCRIBE_TIMEOUT_S
from .settings import Settings
from .telemetry import TelemetryHub

__all__ = ["Trial", "TrialManager", "TrialView", "EstopReceipt"]


class TrialView(Protocol):
    """A view fed by the manager with every trial's path, blocks and end (the 3-D
    scene, ``server/scene.py``); called on the robot process's reader thread."""

    def start_trial(self, desired_path: np.ndarray, label: str) -> None: ...
    def __call__(self, block: SampleBlock) -> None: ...
    def end_trial(self, status: str, reason: str) -> None: ...
    def close(self) -> None: ...


ACTIVE = ("planning", "running", "stopping")
START_TIMEOUT_S = 120.0
"""Longest wait for the robot process to plan and start a trial (the largest allowed
plans take seconds); past it the robot process is killed, so that no trial the server
gave up on can start later."""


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
    message: str | None = None
    """What the last command did to it (e.g. a stop during planning), for the response."""
    labels: dict[str, str] | None = None
    """An experiment's trial: its experiment id, condition and repeat (also recorded)."""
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
            "message": self.message,
            "labels": self.labels,
        }


@dataclass(frozen=True)
class EstopReceipt:
    """An emergency stop as sent: its number, the trial it applies to, and whether the
    channel took it (False: the robot process was killed instead)."""

    seq: int
    trial: Trial | None
    sent: bool
    requested_ns: int
    robot_ready: bool = True
    """False: no robot process had its backend yet, so nothing was driven (the stop
    waits in its channel and aborts whatever trial it was about to run)."""


def _named_controller(spec: TrialSpec) -> Controller:
    """The controller to name in a result the robot process could not give (matched VG
    gains need the plan, which died with it: named by their rule)."""
    controller = controller_without_plan(spec)
    if spec.gain_rule == "matched":
        return dataclasses.replace(controller, gains_from={"rule": "matched (plan lost)"})
    return controller


def _result_dict(result: TrialResult | None) -> dict[str, object] | None:
    if result is None:
        return None
    d = result.to_dict()
    for key in ("mean_S", "mean_S_osc", "rms_error_m", "max_error_m"):
        value = d[key]
        if isinstance(value, float) and not np.isfinite(value):
            d[key] = None
    return d


class TrialManager:
    """Starts, stops and remembers trials on the server's robot."""

    def __init__(self, settings: Settings, hub: TelemetryHub,
                 make_view: Callable[[Geometry], TrialView] | None = None) -> None:  # fmt: skip
        """``make_view(geometry)`` builds the view (the 3-D scene) once the robot process
        has said what the robot's geometry is, in ``open``; the manager owns it then."""
        self.settings = settings
        self.hub = hub
        self._make_view = make_view
        self.robot = RobotProcess(settings, self._on_block, self._on_finished)
        self._lock = threading.Lock()
        """Guards starting (one trial at a time) and the trial table."""
        self._estop_lock = threading.Lock()
        """Guards ``_current`` against the emergency stop's count; never held across I/O."""
        self._estop_count = 0
        self._trials: dict[str, Trial] = {}
        self._ids = itertools.count(1)
        self._current: Trial | None = None
        self._newest_config: np.ndarray | None = None
        self.version = 0
        """Counts state changes of trials (a cache of answers is keyed by it)."""
        self.scene: TrialView | None = None
        """The view built by ``make_view`` in ``open`` (None without one)."""
        self.before_trial: list = []
        """Called (no arguments) just before a trial starts: a tune job steps aside."""
        self.reserved_by: tuple[str, str] | None = None
        """(id, name) of the experiment that owns the robot: other trials are refused."""

    # -- lifecycle -----------------------------------------------------------------
    def open(self) -> None:
        """Start the robot process and, with a ``make_view``, build the view for its
        geometry (the app's lifespan calls this, in a thread: it waits for the robot)."""
        self.robot.start()
        if self._make_view is not None:
            self.scene = self._make_view(self.robot.geometry)

    def shutdown(self) -> None:
        """Abort a running trial (its recording is finished), wait, end the robot process,
        then close the view."""
        self.robot.close()
        if self.scene is not None:
            self.scene.close()

    # -- queries -------------------------------------------------------------------
    @property
    def geometry(self) -> Geometry:
        """The robot's geometry (what the robot process's backend uses)."""
        return self.robot.geometry

    def describe(self) -> dict[str, object]:
        """The backend's name, description and the arm's configuration (rad): during a
        trial the configuration of its newest block."""
        return self._described(self.robot.describe())

    async def describe_async(self) -> dict[str, object]:
        """``describe`` for an async handler: from the cache or one shared request, no
        worker thread (fifty pollers of /api/robot must not crowd the emergency stop)."""
        try:
            future = asyncio.wrap_future(self.robot.describe_future())
        except RobotProcessDied:
            return await asyncio.to_thread(self.describe)  # it may have to respawn
        try:  # shielded: the request is shared with other callers
            answer = await asyncio.wait_for(asyncio.shield(future), DESCRIBE_TIMEOUT_S)
        except TimeoutError:
            raise RobotProcessDied(
                f"the robot process did not answer within {DESCRIBE_TIMEOUT_S:.0f} s"
            ) from None
        return self._described(answer)

    def _described(self, answer: dict[str, object]) -> dict[str, object]:
        robot = {"backend": self.robot.backend_name, **answer}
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
    def start(self, spec: TrialSpec, record: bool = True, *, labels: dict[str, str] | None = None,
              experiment: str | None = None) -> Trial:  # fmt: skip
        """Plan, open the recording and start the trial; raises before anything moves
        on bad input (InvalidParameter, UnreachablePath, RecordingWriteError), while
        another trial runs (TrialConflict) or while an experiment other than
        ``experiment`` owns the robot (ExperimentRunning)."""
        self.robot.ensure_ready()
        with self._lock:
            reserved = self.reserved_by
            if reserved is not None and reserved[0] != experiment:
                raise ExperimentRunning(*reserved)
            if self.current is not None:
                raise TrialConflict(self.current.id)
            for hook in self.before_trial:
                hook()
            trial = Trial(id=f"t{next(self._ids)}-{int(time.time())}", spec=spec,
                          created_at=datetime.now(UTC).isoformat(), labels=labels)  # fmt: skip
            self._trials[trial.id] = trial
            with self._estop_lock:  # from here on an emergency stop applies to it
                self._current = trial
                estop_seq = self._estop_count
            self.version += 1
            try:
                reply = self.robot.start_trial(trial.id, spec, record, estop_seq, labels)
            except Exception:
                self._forget(trial)
                raise
        try:
            started: TrialStarted = reply.result(timeout=START_TIMEOUT_S)
        except TimeoutError:
            # Never a trial the server has forgotten but the robot process might run.
            self.robot.kill()
            self._forget(trial)
            raise RobotProcessDied(
                f"the robot process did not start the trial within {START_TIMEOUT_S:.0f} s and "
                "was ended (the next trial starts a new one)"
            ) from None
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
        self._changed(trial)
        return trial

    def _changed(self, trial: Trial) -> None:
        """A trial changed state: tell the viewers, and invalidate cached answers."""
        self.version += 1
        self.hub.publish_status(trial.to_public())

    def _forget(self, trial: Trial) -> None:
        with self._lock:
            self._trials.pop(trial.id, None)
            with self._estop_lock:
                if self._current is trial:
                    self._current = None
            self.version += 1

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
        if trial is None or trial.done.is_set():
            return  # reported once
        if not isinstance(result, TrialResult):  # the robot process died under it
            why = str(result) if result is not None else "the server is shutting down"
            result = TrialResult.rejected(why, _named_controller(trial.spec), {})
            result = dataclasses.replace(result, status="aborted", recording=trial.recording)
        trial.result = result
        trial.status = result.status
        trial.done.set()
        if self.scene is not None:
            self.scene.end_trial(result.status, result.reason)
        self._changed(trial)

    def stop(self, trial_id: str) -> Trial:
        """End the trial at its next block, or before it moves if it is still planning
        (status 'stopping', then 'stopped'); the trial's ``message`` says which."""
        trial = self.get(trial_id)
        with self._lock:
            status = trial.status
            if status in ("planning", "running"):
                trial.status = "stopping"
        if status == "planning":
            trial.message = "stop requested while planning: the trial ends before it moves"
        elif status == "running":
            trial.message = "stop requested: the trial ends at its next 10 ms block"
        elif status == "stopping":
            trial.message = "already stopping"
        else:
            trial.message = f"the trial had already ended ({status}): nothing to stop"
        if status in ("planning", "running"):
            self.robot.stop(trial.id)
            self._changed(trial)
        return trial

    def emergency_stop(self, reason: str = "emergency stop") -> EstopReceipt:
        """Zero the motor outputs now and abort the trial (planning included). Never
        blocks; ``estop_ack`` tells when the robot process has done it."""
        requested = time.monotonic_ns()
        with self._estop_lock:
            self._estop_count += 1
            seq = self._estop_count
            trial = self.current
        ready = self.robot.ready
        sent = self.robot.emergency_stop(seq, reason)
        if not sent and ready:
            self.robot.kill()  # stuck or gone: its port closes, the board's watchdog stops
        return EstopReceipt(seq, trial, sent, requested, ready)

    def estop_ack(self, seq: int) -> EstopAck | None:
        """The robot process's acknowledgement of emergency stop ``seq``, if it came."""
        return self.robot.estop_ack(seq)

    def estop_unconfirmed(self) -> None:
        """The robot process did not confirm an emergency stop in time: kill it."""
        self.robot.kill()

    def wait(self, trial_id: str, timeout: float | None = None) -> Trial:
        trial = self.get(trial_id)
        trial.done.wait(timeout)
        return trial
