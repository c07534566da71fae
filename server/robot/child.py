"""The robot process itself: the backend, the trial's loop and its recorder.

``robot_main`` runs in the child. Its threads:

* ``robot-estop`` (the loop's priority): waits on the emergency-stop channel and, the
  moment a stop arrives, zeroes the outputs and aborts the trial (``estop.py``); it
  also aborts a trial when the web process's heartbeats stop (a stalled event loop);
* the main thread (the loop's priority): receives commands and answers them;
* ``trial-<id>``: plans (ordinary priority), then runs the control loop (raised);
* ``robot-outbox`` and the recorder's writer (background priority): send events to the
  web process and write the MCAP file.

Faults: the end of either pipe (the web process died) aborts the trial and ends the
process; SIGTERM does the same; Ctrl-C is ignored (the web process shuts this one down
in order).
"""

from __future__ import annotations

import collections
import dataclasses
import gc
import os
import signal
import tempfile
import threading
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from vgc_core import ControlLoop
from vgc_core.backends.base import Backend
from vgc_core.backends.select import make_backend
from vgc_core.errors import VgcError
from vgc_core.paths import DRAWN_PATH_POINTS, decimate_points
from vgc_core.spec import TrialSpec
from vgc_core.trial import TrialRun, prepare_spec

from ..realtime import Scheduling, name_process
from ..settings import Settings
from .estop import EstopListener
from .messages import (
    BlockEvent,
    Describe,
    Event,
    Finished,
    Quit,
    Ready,
    Reply,
    StartTrial,
    StopTrial,
    TrialStarted,
)

__all__ = ["robot_main", "PENDING_BLOCKS"]

PENDING_BLOCKS = 200
"""Blocks (2 s at 100 blocks/s) held for a web process that is not reading."""


class _Outbox:
    """Everything the robot process tells the web process, in order, from one thread.

    Blocks beyond PENDING_BLOCKS are dropped (the viewers miss them; the recording,
    written in this process, does not); replies and results are never dropped."""

    def __init__(self, conn: Connection, scheduling: Scheduling) -> None:
        self._conn = conn
        self._scheduling = scheduling
        self._queue: collections.deque[Event] = collections.deque()
        self._blocks = 0
        self._cv = threading.Condition()
        self._closed = False
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name="robot-outbox", daemon=True)
        self._thread.start()

    def put(self, event: Event) -> None:
        with self._cv:
            if isinstance(event, BlockEvent):
                if self._blocks >= PENDING_BLOCKS:
                    self.dropped += 1
                    return
                self._blocks += 1
            self._queue.append(event)
            self._cv.notify()

    def reply(self, req: int, ok: bool, payload: object) -> None:
        self.put(Reply(req, ok, payload))

    def close(self) -> None:
        """Send what is queued, then stop."""
        with self._cv:
            self._closed = True
            self._cv.notify()
        self._thread.join(10)

    def _run(self) -> None:
        self._scheduling.background()
        while True:
            with self._cv:
                while not self._queue and not self._closed:
                    self._cv.wait()
                if not self._queue:
                    return
                event = self._queue.popleft()
                if isinstance(event, BlockEvent):
                    self._blocks -= 1
            try:
                self._conn.send(event)
            except (OSError, ValueError):
                return  # the web process is gone; the command pipe tells the main thread


class _TrialRun:
    """One trial: plans, then runs the loop, on its own thread.

    A stop or an abort may arrive at any moment, planning included: it is remembered
    and applied to the loop as soon as the loop exists, and a loop stopped before it
    starts never moves the robot (``ControlLoop.run`` checks first)."""

    def __init__(self, backend: Backend, settings: Settings, outbox: _Outbox,
                 scheduling: Scheduling, command: StartTrial) -> None:  # fmt: skip
        self.scheduling = scheduling
        self.backend = backend
        self.settings = settings
        self.outbox = outbox
        self.command = command
        self._lock = threading.Lock()
        self._abort_reason: str | None = None
        self._stop = False
        self.loop: ControlLoop | None = None
        self.thread = threading.Thread(target=self._run, name=f"trial-{command.trial_id}",
                                       daemon=True)  # fmt: skip

    @property
    def trial_id(self) -> str:
        return self.command.trial_id

    @property
    def active(self) -> bool:
        return self.thread.is_alive()

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        with self._lock:
            self._stop = True
            if self.loop is not None:
                self.loop.stop()

    def abort(self, reason: str) -> None:
        with self._lock:
            if self._abort_reason is None:
                self._abort_reason = reason
            if self.loop is not None:
                self.loop.abort(reason)

    def _prepare(self) -> TrialRun:
        recordings = self.settings.recordings if self.command.record else None
        return prepare_spec(
            self.backend, self.command.spec, realtime=True, recordings=recordings,
            labels=self.command.labels,
            # planned at ordinary priority; the recorder's writer thread inherits this
            before_wiring=self.scheduling.background if recordings is not None else None,
        )  # fmt: skip

    def _run(self) -> None:
        self.scheduling.normal()  # planning and the recorder's thread: ordinary work
        req = self.command.req
        try:
            trial = self._prepare()
        except VgcError as err:
            self.outbox.reply(req, False, err)
            return
        except Exception as err:  # noqa: BLE001 - reported to the caller, never lost
            self.outbox.reply(req, False, RuntimeError(f"{type(err).__name__}: {err}"))
            return
        outbox, trial_id, loop = self.outbox, self.trial_id, trial.loop
        loop.subscribe(lambda block: outbox.put(BlockEvent(trial_id, block)))
        with self._lock:
            self.loop = loop
            if self._abort_reason is not None:  # an emergency stop came while planning
                loop.abort(self._abort_reason)
            elif self._stop:
                loop.stop()
        plan = trial.plan
        name = trial.recording.name if trial.recording is not None else None
        desired = decimate_points(plan.x_desired, DRAWN_PATH_POINTS)  # what the scene draws
        self.outbox.reply(req, True, TrialStarted(name, plan.rate_hz, plan.steps, desired))
        self.scheduling.raised()  # the loop alone preempts the rest
        result = trial.run()  # the loop, then the recording's end (vgc_core.trial)
        self.scheduling.normal()
        result = dataclasses.replace(result, recording=name)  # the name, not the folder
        self.loop = None
        self.outbox.put(Finished(trial_id, result))


class _Robot:
    """The robot process's state, shared by its command and emergency-stop threads."""

    def __init__(self, settings: Settings, outbox: _Outbox, scheduling: Scheduling) -> None:
        self.settings = settings
        self.outbox = outbox
        self.scheduling = scheduling
        self.backend: Backend | None = None
        self.run: _TrialRun | None = None
        self.estop_seen = 0
        """The highest emergency-stop number received."""
        self.lock = threading.Lock()

    def emergency_stop(self, seq: int | None, reason: str) -> bool:
        """Zero the outputs at once; abort the trial it applies to. ``seq`` None: the
        web process is gone (applies to whatever runs)."""
        with self.lock:
            if seq is not None:
                self.estop_seen = max(self.estop_seen, seq)
            run = self.run
            applies = run is not None and run.active and (
                seq is None or seq > run.command.estop_seq
            )  # fmt: skip
            stale = run is not None and run.active and not applies
            backend = self.backend
        if applies and run is not None:
            run.abort(reason)  # the loop's stop flag first, then its zeroing: no block after
        if backend is not None and not stale:
            backend.zero_outputs()  # also when no loop exists yet (planning, a handshake)
        return applies

    def supervision_lost(self, reason: str) -> None:
        """The web process stopped sending heartbeats: abort the running trial (planning
        included) and zero the outputs; nothing when no trial runs (an idle robot is
        not driven, and a serial session must not be ended for nothing)."""
        with self.lock:
            run = self.run
            applies = run is not None and run.active
            backend = self.backend
        if applies and run is not None:
            run.abort(reason)
            if backend is not None:
                backend.zero_outputs()

    def start(self, command: StartTrial) -> None:
        with self.lock:
            if self.run is not None and self.run.active:
                self.outbox.reply(command.req, False, RuntimeError("a trial is already running"))
                return
            assert self.backend is not None  # built before any command is served (robot_main)
            run = _TrialRun(self.backend, self.settings, self.outbox, self.scheduling, command)
            self.run = run
            # An emergency stop that overtook this command on its own channel.
            if self.estop_seen > command.estop_seq:
                run.abort("emergency stop")
            run.start()

    def stop(self, command: StopTrial) -> None:
        run = self.run
        if run is not None and run.trial_id == command.trial_id:
            run.stop()

    def describe(self, command: Describe) -> None:
        backend = self.backend
        assert backend is not None  # built before any command is served (robot_main)
        process = {"pid": os.getpid(), "priority": self.scheduling.description,
                   "viewer_blocks_dropped": self.outbox.dropped}  # fmt: skip
        answer = {"description": backend.describe(), "config": _config(backend),
                  "process": process}  # fmt: skip
        self.outbox.reply(command.req, True, answer)

    def end(self, reason: str) -> None:
        """Zero, abort the trial and wait for its recording to close."""
        backend, run = self.backend, self.run
        if backend is not None:
            backend.zero_outputs()
        if run is not None and run.active:
            run.abort(reason)
            run.thread.join(30)
        if backend is not None:
            backend.zero_outputs()
            shutdown = getattr(backend, "shutdown", None)  # the serial port, a host tracker
            if shutdown is not None:
                shutdown()


class _Terminated(BaseException):
    """SIGTERM arrived: abort the trial and exit."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise _Terminated


def robot_main(settings: Settings, commands: Connection, events: Connection,
               estop: tuple[Connection, Any]) -> None:  # fmt: skip
    """The robot process: listen for emergency stops, build the backend, then serve
    commands until told to quit or the web process goes away."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)
    name_process("vgc-robot")
    scheduling = Scheduling()
    outbox = _Outbox(events, scheduling)
    robot = _Robot(settings, outbox, scheduling)
    EstopListener(*estop, handle=robot.emergency_stop, on_start=scheduling.raised,
                  on_silence=robot.supervision_lost,
                  silence_s=settings.heartbeat_timeout_s)  # fmt: skip
    why_end = "the server process ended"
    try:
        robot.backend = make_backend(
            settings.backend, settings.serial_port, watchdog_ms=settings.watchdog_ms,
            reply_timeout_ms=settings.reply_timeout_ms, rod_speed_limit=settings.rod_speed_limit,
            tracker=settings.tracker, tracker_config=settings.tracker_config,
            plant=settings.plant, dynamics=settings.dynamics,
        )  # fmt: skip
        _warm_up(robot.backend)
        # Everything loaded so far lives as long as the process: keep the collector from
        # walking it again in every full collection (docs/performance.md).
        gc.collect()
        gc.freeze()
        scheduling.raised()  # this thread answers commands promptly
        backend = robot.backend
        outbox.put(Ready(backend.geometry, backend.name, scheduling.description))
        why_end = _serve(robot, commands)
    except _Terminated:
        why_end = "the robot process was terminated"
    finally:
        robot.end(why_end)
        outbox.close()


def _serve(robot: _Robot, commands: Connection) -> str:
    """Answer commands; return why the process ends."""
    while True:
        try:
            command = commands.recv()
        except (EOFError, OSError):
            return "the server process ended"
        if isinstance(command, StartTrial):
            robot.start(command)
        elif isinstance(command, StopTrial):
            robot.stop(command)
        elif isinstance(command, Describe):
            robot.describe(command)
        elif isinstance(command, Quit):
            return command.reason


def _warm_up(backend: Backend) -> None:
    """Run a 50 ms trial on a throwaway simulator, recorded to a temporary folder, so
    that the first real trial does not pay for loading compiled code and the recorder
    (about 10 ms of lateness at its start otherwise)."""
    from vgc_core.backends.simulator import Simulator

    sim = Simulator(
        geometry=backend.geometry,
        dynamics=getattr(backend, "dynamics", None),
        plant=getattr(backend, "plant", None),
    )  # the same compiled paths
    for kind, rule in (("pid", None), ("vg", "matched")):
        spec = TrialSpec(path="step", controller=kind, duration_s=0.05, vg_gains=rule)
        with tempfile.TemporaryDirectory() as tmp:
            prepare_spec(sim, spec, recordings=Path(tmp)).run()


def _config(backend: Backend) -> list[float]:
    state = getattr(backend, "state", None)
    return [0.0] * 4 if state is None else [float(v) for v in np.asarray(state)[:4]]
