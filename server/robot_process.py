"""The robot process: the one robot backend and its control loop, in a process of their own.

Why a process: the 1 kHz control loop is Python between compiled steps, and in the web
server's process it shares the interpreter lock with uvicorn, the telemetry fan-out and
the viser scene. With ten viewers that sharing alone pushed the loop's p99 lateness from
0.3 ms to 3 ms (docs/performance.md). Here the loop, the backend (the simulator or the
serial port) and the recorder live in a child process that does nothing else; the web
process only sends commands and receives the samples it shows.

Two pipes join them. Commands go down one, each with an id; the child answers each one
(``reply``) and, unasked, sends ``block`` (every block of samples of the running trial)
and ``finished`` (its result) up the other, in the order they happened. Blocks queue in
the child behind a bounded buffer: if the web process stops reading, blocks for the
viewers are dropped (counted), never the recording and never the loop's pace.

Faults: an emergency stop zeroes the outputs in the child at once, whatever it is doing
(planning included: the trial then never moves). If the web process dies, the child sees
its command pipe close, aborts the trial (the recording is finished) and exits. If the
child dies, the web process marks the trial aborted and starts a new child for the next
one. The child ignores Ctrl-C (the web process shuts it down in order) and treats
SIGTERM as "abort and exit".
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import gc
import itertools
import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from vgc_core import ControlLoop, plan_trial
from vgc_core.backends.base import Backend, SampleBlock
from vgc_core.backends.select import make_backend
from vgc_core.dynamics import ArmDynamics
from vgc_core.errors import VgcError
from vgc_core.geometry import Geometry
from vgc_core.loop import TrialResult
from vgc_core.plants import Plant
from vgc_core.recording import TrialRecorder
from vgc_core.spec import TrialSpec

from .errors import RobotProcessDied
from .realtime import Scheduling

__all__ = ["RobotConfig", "RobotProcess", "TrialStarted"]

PATH_POINTS = 4000
"""Desired-path points sent back for the scene (the whole plan stays in the child)."""
PENDING_BLOCKS = 200
"""Blocks (2 s at 100 blocks/s) the child holds for a web process that is not reading."""
READY_TIMEOUT_S = 60.0
DESCRIBE_MAX_AGE_S = 0.1
"""How stale /api/robot's backend state may be (the web process caches it)."""
REPLY_TIMEOUT_S = 120.0
"""Planning a 2-million-step trial takes seconds; a reply later than this is a fault."""


@dataclass(frozen=True)
class RobotConfig:
    """What the child needs to build the backend and record trials (picklable)."""

    backend: str = "sim"
    serial_port: str | None = None
    watchdog_ms: int = 50
    reply_timeout_ms: float = 20.0
    rod_speed_limit: float = 0.5
    recordings: Path = Path("recordings")
    plant: Plant | None = None
    dynamics: ArmDynamics | None = None


@dataclass(frozen=True)
class TrialStarted:
    """The child's answer to a trial that passed planning and started."""

    recording: str | None
    rate_hz: float
    steps: int
    desired_path: np.ndarray
    """At most PATH_POINTS desired tip positions (m), for the scene."""


# ======================================================================== web process side
class RobotProcess:
    """The web process's handle on the robot process.

    ``on_block(trial_id, block)`` and ``on_finished(trial_id, result)`` are called on
    this handle's reader thread, in order; keep them short.
    """

    def __init__(
        self,
        config: RobotConfig,
        on_block: Callable[[str, SampleBlock], None],
        on_finished: Callable[[str, TrialResult], None],
    ) -> None:
        self.config = config
        self._on_block = on_block
        self._on_finished = on_finished
        self._ctx = multiprocessing.get_context("spawn")  # never fork a threaded server
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._pending: dict[int, Future] = {}
        self._active: str | None = None
        """The trial the child runs (started and not finished), if any."""
        self._closing = False
        self._describe_lock = threading.Lock()
        self.restarts = 0
        self._spawn()

    # -- lifecycle -------------------------------------------------------------------
    def _spawn(self) -> None:
        self._described: tuple[float, dict[str, Any]] | None = None
        self._describing: Future | None = None
        cmd_child, cmd = self._ctx.Pipe(duplex=False)
        events, events_child = self._ctx.Pipe(duplex=False)
        self._ready: Future = Future()
        self._process = self._ctx.Process(
            target=_child_main, args=(self.config, cmd_child, events_child),
            name="vgc-robot", daemon=True,
        )  # fmt: skip
        self._process.start()
        cmd_child.close()  # our copies: EOF must reach each side when the other ends
        events_child.close()
        self._cmd, self._events = cmd, events
        self._reader = threading.Thread(target=self._read, args=(events,), name="robot-events",
                                        daemon=True)  # fmt: skip
        self._reader.start()

    def _ensure_running(self) -> None:
        if not self._process.is_alive():
            self.restarts += 1
            self._spawn()

    @property
    def geometry(self) -> Geometry:
        return self._ready_info()[0]

    @property
    def backend_name(self) -> str:
        return self._ready_info()[1]

    @property
    def pid(self) -> int | None:
        return self._process.pid

    @property
    def priority(self) -> str:
        """The scheduling the child obtained: 'SCHED_FIFO 10', 'nice -10' or 'normal'."""
        return self._ready_info()[2]

    def _ready_info(self) -> tuple[Geometry, str, str]:
        return self._ready.result(READY_TIMEOUT_S)

    def close(self, reason: str = "the server is shutting down") -> None:
        """Abort a running trial (its recording is finished), end the child, wait."""
        self._closing = True
        if self._process.is_alive():
            with contextlib.suppress(OSError):
                self._send(("quit", 0, reason))
            self._process.join(30)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(5)
        self._reader.join(5)

    # -- commands ----------------------------------------------------------------------
    def ensure_ready(self) -> None:
        """Start a new child if the last one died, and wait until it has its backend."""
        self._ensure_running()
        self._ready_info()

    def start_trial(self, trial_id: str, spec: TrialSpec, record: bool) -> Future:
        """Ask the child to plan and start ``spec``. The future holds ``TrialStarted``
        or the child's error (InvalidParameter, UnreachablePath, RecordingWriteError...).
        Call ``ensure_ready`` first: this only sends."""
        with self._lock:
            self._active = trial_id
        return self._request("start", trial_id, spec, record)

    def stop(self) -> None:
        """End the running trial at its next block."""
        self._send(("stop", 0))

    def emergency_stop(self, reason: str = "emergency stop") -> None:
        """Zero the outputs now and abort the running or planning trial."""
        with contextlib.suppress(OSError):  # no child: nothing is driven
            self._send(("estop", 0, reason))

    def describe(self, max_age_s: float = DESCRIBE_MAX_AGE_S) -> dict[str, Any]:
        """The backend's description and the arm's configuration (rad), at most
        ``max_age_s`` old: concurrent callers share one request to the child, so fifty
        clients polling /api/robot cost the robot process a few answers a second."""
        self._ensure_running()
        with self._describe_lock:
            cached = self._described
            if cached is not None and time.monotonic() - cached[0] <= max_age_s:
                return cached[1]
            future = self._describing
            if future is None or future.done():
                future = self._describing = self._request("describe")
        answer = future.result(REPLY_TIMEOUT_S)
        with self._describe_lock:
            self._described = (time.monotonic(), answer)
        return answer

    # -- plumbing --------------------------------------------------------------------
    def _request(self, kind: str, *args: object) -> Future:
        future: Future = Future()
        with self._lock:
            req = next(self._ids)
            self._pending[req] = future
            try:
                self._cmd.send((kind, req, *args))
            except OSError as err:
                self._pending.pop(req, None)
                raise RobotProcessDied(f"the robot process is not running ({err})") from None
        return future

    def _send(self, message: tuple) -> None:
        with self._lock:
            self._cmd.send(message)

    def _read(self, events: Connection) -> None:
        while True:
            try:
                message = events.recv()
            except (EOFError, OSError):
                break
            kind = message[0]
            if kind == "block":
                self._on_block(message[1], message[2])
            elif kind == "finished":
                with self._lock:
                    self._active = None
                self._on_finished(message[1], message[2])
            elif kind == "reply":
                _, req, ok, payload = message
                with self._lock:
                    future = self._pending.pop(req, None)
                if future is not None:
                    (future.set_result if ok else future.set_exception)(payload)
            elif kind == "ready":
                self._ready.set_result((message[1], message[2], message[3]))
        self._died()

    def _died(self) -> None:
        """The child's pipe closed: fail whatever waited on it, end its trial."""
        self._process.join(5)
        code = self._process.exitcode
        err = RobotProcessDied(f"the robot process exited (exit code {code})")
        if not self._ready.done():
            self._ready.set_exception(err)
        with self._lock:
            pending, self._pending = self._pending, {}
            active, self._active = self._active, None
        for future in pending.values():
            future.set_exception(err)
        if active is not None:
            self._on_finished(active, None if self._closing else err)


# ============================================================================ child side
class _Outbox:
    """Everything the child tells the web process, in order, from one sender thread.

    Blocks beyond PENDING_BLOCKS are dropped (the viewers miss them; the recording,
    written in this process, does not); replies and results are never dropped."""

    def __init__(self, conn: Connection, scheduling: Scheduling) -> None:
        self._conn = conn
        self._scheduling = scheduling
        self._queue: collections.deque = collections.deque()
        self._blocks = 0
        self._cv = threading.Condition()
        self._closed = False
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name="robot-outbox", daemon=True)
        self._thread.start()

    def put(self, message: tuple) -> None:
        with self._cv:
            if message[0] == "block":
                if self._blocks >= PENDING_BLOCKS:
                    self.dropped += 1
                    return
                self._blocks += 1
            self._queue.append(message)
            self._cv.notify()

    def reply(self, req: int, ok: bool, payload: object) -> None:
        self.put(("reply", req, ok, payload))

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
                message = self._queue.popleft()
                if message[0] == "block":
                    self._blocks -= 1
            try:
                self._conn.send(message)
            except (OSError, ValueError):
                return  # the web process is gone; the command pipe tells the main thread


class _TrialRun:
    """One trial in the child: plans, then runs the loop, on its own thread."""

    def __init__(
        self, backend: Backend, config: RobotConfig, outbox: _Outbox, scheduling: Scheduling,
        req: int, trial_id: str, spec: TrialSpec, record: bool,
    ) -> None:  # fmt: skip
        self.scheduling = scheduling
        self.backend = backend
        self.config = config
        self.outbox = outbox
        self.req = req
        self.trial_id = trial_id
        self.spec = spec
        self.record = record
        self._lock = threading.Lock()
        self._abort_reason: str | None = None
        self._stop = False
        self.loop: ControlLoop | None = None
        self.thread = threading.Thread(target=self._run, name=f"trial-{trial_id}", daemon=True)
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

    def _run(self) -> None:
        self.scheduling.normal()  # planning and the recorder's thread: ordinary work
        spec = self.spec
        recorder = None
        try:
            path = spec.build_path()
            controller = spec.build_controller()
            plan = plan_trial(self.backend.geometry, path, spec.rate_hz, spec.duration)
            loop = ControlLoop(self.backend, controller, plan, realtime=True)
            if self.record:
                self.scheduling.background()  # the recorder's writer thread inherits it
                recorder = TrialRecorder(self.config.recordings, plan, controller, self.backend,
                                         realtime=True)  # fmt: skip
                recorder.open()
                recorder.on_fault = loop.abort
                loop.subscribe(recorder)
        except VgcError as err:
            self.outbox.reply(self.req, False, err)
            return
        except Exception as err:  # noqa: BLE001 - reported to the caller, never lost
            self.outbox.reply(self.req, False, RuntimeError(f"{type(err).__name__}: {err}"))
            return
        outbox, trial_id = self.outbox, self.trial_id
        loop.subscribe(lambda block: outbox.put(("block", trial_id, block)))
        with self._lock:
            self.loop = loop
            if self._abort_reason is not None:  # an emergency stop came while planning
                loop.abort(self._abort_reason)
            elif self._stop:
                loop.stop()
        stride = max(1, int(math.ceil(plan.steps / PATH_POINTS)))
        desired = np.vstack([plan.x_desired[::stride], plan.x_desired[-1:]])
        name = recorder.path.name if recorder is not None and recorder.path else None
        self.outbox.reply(self.req, True, TrialStarted(name, plan.rate_hz, plan.steps, desired))
        self.scheduling.raised()  # the loop alone preempts the rest
        result = loop.run()
        self.scheduling.normal()
        if recorder is not None:
            recorder.finish(result)
            if recorder.error is not None and result.status == "completed":
                result = dataclasses.replace(result, status="aborted", reason=recorder.error)
            result = dataclasses.replace(result, recording=name)
        self.loop = None
        self.outbox.put(("finished", trial_id, result))


class _Terminated(BaseException):
    """SIGTERM arrived: abort the trial and exit."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise _Terminated


def _child_main(config: RobotConfig, commands: Connection, events: Connection) -> None:
    """The robot process: build the backend, then serve commands until told to quit
    or the web process goes away."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)
    scheduling = Scheduling()
    outbox = _Outbox(events, scheduling)
    backend = make_backend(config.backend, config.serial_port, watchdog_ms=config.watchdog_ms,
                           reply_timeout_ms=config.reply_timeout_ms,
                           rod_speed_limit=config.rod_speed_limit, plant=config.plant,
                           dynamics=config.dynamics)  # fmt: skip
    _warm_up(backend)
    # Everything loaded so far lives as long as the process: keep the collector from
    # walking it again in every full collection (those still take ~10 ms now and then,
    # logged with gc.callbacks; docs/performance.md).
    gc.collect()
    gc.freeze()
    scheduling.raised()  # this thread receives the emergency stop
    priority = scheduling.description
    outbox.put(("ready", backend.geometry, backend.name, priority))
    run: _TrialRun | None = None
    why_end = "the server process ended"
    try:
        while True:
            try:
                message = commands.recv()
            except (EOFError, OSError):
                break
            kind, req = message[0], message[1]
            if kind == "start":
                if run is not None and run.thread.is_alive():
                    outbox.reply(req, False, RuntimeError("a trial is already running"))
                    continue
                run = _TrialRun(backend, config, outbox, scheduling, req, *message[2:])
            elif kind == "stop":
                if run is not None:
                    run.stop()
            elif kind == "estop":
                backend.zero_outputs()
                if run is not None and run.thread.is_alive():
                    run.abort(message[2])
            elif kind == "describe":
                process = {"pid": os.getpid(), "priority": priority, "viewer_blocks_dropped":
                           outbox.dropped}  # fmt: skip
                outbox.reply(req, True, {"description": backend.describe(), "config":
                                         _config(backend), "process": process})  # fmt: skip
            elif kind == "quit":
                why_end = message[2]
                break
    except _Terminated:
        why_end = "the robot process was terminated"
    finally:
        backend.zero_outputs()
        if run is not None and run.thread.is_alive():
            run.abort(why_end)
            run.thread.join(30)
        backend.zero_outputs()
        outbox.close()


def _warm_up(backend: Backend) -> None:
    """Run a 50 ms trial on a throwaway simulator, recorded to a temporary folder, so
    that the first real trial does not pay for loading compiled code and the recorder
    (about 10 ms of lateness at its start otherwise)."""
    import tempfile

    from vgc_core.backends.simulator import Simulator

    sim = Simulator(
        geometry=backend.geometry,
        dynamics=getattr(backend, "dynamics", None),
        plant=getattr(backend, "plant", None),
    )  # the same compiled paths
    for kind in ("pid", "vg"):
        spec = TrialSpec(path="step", controller=kind, duration_s=0.05)
        controller = spec.build_controller()
        plan = plan_trial(sim.geometry, spec.build_path(), spec.rate_hz, spec.duration)
        loop = ControlLoop(sim, controller, plan, block_s=0.01)
        with tempfile.TemporaryDirectory() as tmp:
            recorder = TrialRecorder(Path(tmp), plan, controller, sim)
            recorder.open()
            loop.subscribe(recorder)
            recorder.finish(loop.run())


def _config(backend: Backend) -> list[float]:
    state = getattr(backend, "state", None)
    return [0.0] * 4 if state is None else [float(v) for v in np.asarray(state)[:4]]
