"""The web process's handle on the robot process, and the one owner of its life.

``RobotProcess`` spawns the robot process (multiprocessing *spawn*: never fork a
threaded server), respawns it after a crash and shuts it down; those three are
serialised by one lock, and a new process is started only after the old one has
exited, so two processes can never hold the robot's serial port at once. Each process
is one ``_Child``: its pipes, its emergency-stop channel, its pending requests and the
reader thread that turns its events into callbacks. A child's death is seen once, by
its reader, which fails what waited on it and reports its trial aborted exactly once.

The emergency stop needs no lock here and never blocks (``estop.py``); if the robot
process does not confirm it in time, ``kill`` ends the process, which closes the
serial port, and the board's watchdog zeroes the motors (docs/safety.md).
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import multiprocessing
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from vgc_core.backends.base import SampleBlock
from vgc_core.geometry import Geometry
from vgc_core.loop import TrialResult
from vgc_core.spec import TrialSpec

from ..errors import RobotProcessDied
from ..settings import Settings
from .child import robot_main
from .estop import EstopAck, EstopLine
from .messages import (
    BlockEvent,
    Command,
    Describe,
    Finished,
    Quit,
    Ready,
    Reply,
    StartTrial,
    StopTrial,
)

__all__ = ["RobotProcess"]

log = logging.getLogger("vgc.robot")

READY_TIMEOUT_S = 180.0
"""Building the backend and warming up. With an empty compile cache that is ~20 s on a
quiet 2-core machine, but over 60 s while other work shares the cores (a freshly
installed wheel did not start under a benchmark's load); a process that dies is seen at
once, so the long wait only ever applies to one that hangs."""
DESCRIBE_TIMEOUT_S = 5.0
DESCRIBE_MAX_AGE_S = 0.1
"""How stale /api/robot's backend state may be (the web process caches it)."""
REPLY_TIMEOUT_S = 120.0
"""Planning a 2-million-step trial takes seconds; a reply later than this is a fault."""
EXIT_WAIT_S = 30.0
"""How long a quitting robot process may take to finish its recording."""

OnBlock = Callable[[str, SampleBlock], None]
OnFinished = Callable[[str, TrialResult | RobotProcessDied | None], None]


class _Child:
    """One robot process: its pipes, its requests in flight and its reader thread."""

    def __init__(self, ctx: Any, settings: Settings, on_block: OnBlock,
                 on_finished: OnFinished) -> None:  # fmt: skip
        self._on_block = on_block
        self._on_finished = on_finished
        self.estop = EstopLine(ctx)
        cmd_child, self._cmd = ctx.Pipe(duplex=False)
        events, events_child = ctx.Pipe(duplex=False)
        self.ready: Future = Future()
        self._pending: dict[int, Future] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        """Guards the command pipe, the pending requests and ``active``."""
        self.active: str | None = None
        """The trial this process runs (started and not finished), if any."""
        self.closing = False
        self.dead = threading.Event()
        self.process = ctx.Process(
            target=robot_main, args=(settings, cmd_child, events_child, self.estop.robot_end()),
            name="vgc-robot", daemon=True,
        )  # fmt: skip
        self.process.start()
        # Our copies of the child's ends: end-of-file must reach each side when the
        # other one ends.
        cmd_child.close()
        events_child.close()
        self.estop.after_spawn()
        self._reader = threading.Thread(target=self._read, args=(events,), name="robot-events",
                                        daemon=True)  # fmt: skip
        self._reader.start()

    @property
    def alive(self) -> bool:
        return not self.dead.is_set() and self.process.is_alive()

    # -- commands ---------------------------------------------------------------------
    def send(self, command: Command, active: str | None = None) -> None:
        with self._lock:
            try:
                self._cmd.send(command)
            except (OSError, ValueError) as err:
                raise RobotProcessDied(f"the robot process is not running ({err})") from None
            if active is not None:
                self.active = active

    def request(self, make: Callable[[int], Command], active: str | None = None) -> Future:
        """Send ``make(req)`` and return the future of its Reply."""
        future: Future = Future()
        with self._lock:
            req = next(self._ids)
            self._pending[req] = future
            try:
                self._cmd.send(make(req))
            except (OSError, ValueError) as err:
                self._pending.pop(req, None)
                raise RobotProcessDied(f"the robot process is not running ({err})") from None
            if active is not None:
                self.active = active
        return future

    def quit(self, reason: str) -> None:
        """Ask the process to abort its trial and exit; wait, then force it."""
        self.closing = True
        with contextlib.suppress(RobotProcessDied):
            self.send(Quit(reason))
        self.process.join(EXIT_WAIT_S)
        self.reap()
        self._reader.join(5)
        self.estop.close()

    def reap(self) -> None:
        """Make sure the process has exited (terminate, then kill)."""
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(5)

    def kill(self) -> None:
        with contextlib.suppress(Exception):
            self.process.kill()

    # -- events -----------------------------------------------------------------------
    def _read(self, events: Any) -> None:
        while True:
            try:
                event = events.recv()
            except (EOFError, OSError):
                break
            try:
                self._dispatch(event)
            except Exception:  # a bug in a callback must not end the reader
                log.exception("robot event %s failed", type(event).__name__)
        self._died()

    def _dispatch(self, event: object) -> None:
        if isinstance(event, BlockEvent):
            self._on_block(event.trial_id, event.block)
        elif isinstance(event, Finished):
            with self._lock:
                if self.active == event.trial_id:
                    self.active = None
            self._on_finished(event.trial_id, event.result)
        elif isinstance(event, Reply):
            with self._lock:
                future = self._pending.pop(event.req, None)
            if future is not None and not future.done():
                if event.ok:
                    future.set_result(event.payload)
                else:
                    future.set_exception(event.payload)
        elif isinstance(event, Ready) and not self.ready.done():
            self.ready.set_result(event)

    def _died(self) -> None:
        """The events pipe closed: fail whatever waited, end the trial once."""
        self.process.join(5)
        err = RobotProcessDied(f"the robot process exited (exit code {self.process.exitcode})")
        with self._lock:
            self.dead.set()
            pending, self._pending = self._pending, {}
            active, self.active = self.active, None
        if not self.ready.done():
            self.ready.set_exception(err)
        for future in pending.values():
            if not future.done():
                future.set_exception(err)
        if active is not None:
            self._on_finished(active, None if self.closing else err)


class RobotProcess:
    """Start, command, watch and end the robot process (see the module docstring).

    ``on_block(trial_id, block)`` and ``on_finished(trial_id, result)`` are called on a
    reader thread, in order; keep them short. ``result`` is a ``TrialResult``, or a
    ``RobotProcessDied`` when the process died under the trial, or None when it was shut
    down with the server.
    """

    def __init__(self, settings: Settings, on_block: OnBlock, on_finished: OnFinished) -> None:
        self.settings = settings
        self._on_block = on_block
        self._on_finished = on_finished
        self._ctx = multiprocessing.get_context("spawn")
        self._life = threading.Lock()
        """Serialises spawning, respawning and closing."""
        self._child: _Child | None = None
        self._geometry: Geometry | None = None
        """Known once the first process was ready: fixed for the server's life."""
        self._info: Ready | None = None
        """The newest process's Ready (backend name, scheduling), once known."""
        self._closing = False
        self.restarts = 0
        self._describe_lock = threading.Lock()
        self._described: tuple[float, dict[str, Any]] | None = None
        self._describing: Future | None = None

    # -- lifecycle ----------------------------------------------------------------------
    def start(self) -> None:
        """Spawn the robot process (the server's lifespan calls this once)."""
        self._running()

    def _running(self) -> _Child:
        """The live child, spawning one if there is none or the last one died."""
        with self._life:
            if self._closing:
                raise RobotProcessDied("the server is shutting down: no new trials")
            child = self._child
            if child is not None and child.alive:
                return child
            if child is not None:
                child.reap()  # never two processes holding the robot's port
                self.restarts += 1
            with self._describe_lock:
                self._described = self._describing = None
            child = self._child = _Child(self._ctx, self.settings, self._on_block,
                                         self._on_finished)  # fmt: skip
            return child

    def _ready(self) -> Ready:
        child = self._running()
        try:
            ready = child.ready.result(READY_TIMEOUT_S)
        except FutureTimeout:
            raise RobotProcessDied(
                f"the robot process did not get ready within {READY_TIMEOUT_S:.0f} s"
            ) from None
        self._geometry = ready.geometry
        self._info = ready
        return ready

    def ensure_ready(self) -> None:
        """Start a new robot process if the last one died; wait until it is ready."""
        self._ready()

    def close(self, reason: str = "the server is shutting down") -> None:
        """Abort a running trial (its recording is finished), end the process, wait."""
        with self._life:
            self._closing = True
            child = self._child
        if child is not None:
            child.quit(reason)

    # -- what it is ---------------------------------------------------------------------
    @property
    def geometry(self) -> Geometry:
        """The robot's geometry; waits for the robot process only the first time (the
        lifespan does that), so an async handler may read it without blocking."""
        if self._geometry is not None:
            return self._geometry
        return self._ready().geometry

    @property
    def backend_name(self) -> str:
        info = self._info
        return info.backend if info is not None else self._ready().backend

    @property
    def priority(self) -> str:
        """The scheduling the robot process obtained: 'SCHED_FIFO 10', 'nice -10', 'normal'."""
        return self._ready().priority

    @property
    def pid(self) -> int | None:
        child = self._child
        return None if child is None else child.process.pid

    def describe(self, max_age_s: float = DESCRIBE_MAX_AGE_S) -> dict[str, Any]:
        """The backend's description and the arm's configuration (rad), at most
        ``max_age_s`` old: concurrent callers share one request, so fifty clients
        polling /api/robot cost the robot process a few answers a second."""
        self._running()
        try:
            return self.describe_future(max_age_s).result(DESCRIBE_TIMEOUT_S)
        except FutureTimeout:
            raise RobotProcessDied(
                f"the robot process did not answer within {DESCRIBE_TIMEOUT_S:.0f} s"
            ) from None

    def describe_future(self, max_age_s: float = DESCRIBE_MAX_AGE_S) -> Future:
        """``describe`` as a future, already done when the cached answer is fresh
        enough, so an async handler awaits it without a worker thread. It never spawns
        a robot process nor waits for a lock held across I/O: with none alive it fails
        with RobotProcessDied (``describe`` respawns)."""
        with self._describe_lock:
            cached = self._described
            if cached is not None and time.monotonic() - cached[0] <= max_age_s:
                done: Future = Future()
                done.set_result(cached[1])
                return done
            future = self._describing
            asked = future is None or future.done()
            if asked:
                child = self._child
                if child is None or not child.alive:
                    raise RobotProcessDied("the robot process is not running")
                future = self._describing = child.request(Describe)
        assert future is not None  # a new request, or the one in flight (not asked)
        if asked:
            # Outside the lock: an answer that is already there runs the callback here,
            # at once, and the callback takes the lock (issue 12: inside it, this
            # deadlocked the event loop, and with it every request and the e-stop).
            future.add_done_callback(self._remember)
        return future

    @property
    def alive(self) -> bool:
        """A robot process is running (it may still be getting ready)."""
        child = self._child
        return child is not None and child.alive

    @property
    def ready(self) -> bool:
        """A robot process is running and has its backend (it may drive the robot).
        Before that nothing is driven: it has not opened the robot's port yet."""
        child = self._child
        return child is not None and child.alive and child.ready.done() and (
            child.ready.exception() is None
        )  # fmt: skip

    def _remember(self, future: Future) -> None:
        if not future.cancelled() and future.exception() is None:
            with self._describe_lock:
                self._described = (time.monotonic(), future.result())

    # -- commands -----------------------------------------------------------------------
    def start_trial(self, trial_id: str, spec: TrialSpec, record: bool, estop_seq: int,
                    labels: dict[str, str] | None = None) -> Future:  # fmt: skip
        """Ask the robot process to plan and start ``spec``. The future holds
        ``TrialStarted`` or the planning error (InvalidParameter, UnreachablePath,
        RecordingWriteError, ...). Call ``ensure_ready`` first."""
        child = self._running()
        return child.request(
            lambda req: StartTrial(req, trial_id, spec, record, estop_seq, labels),
            active=trial_id,
        )

    def stop(self, trial_id: str) -> None:
        """End the trial at its next block, or before it moves if it is planning."""
        child = self._child
        if child is not None and child.alive:
            with contextlib.suppress(RobotProcessDied):
                child.send(StopTrial(trial_id))

    def emergency_stop(self, seq: int, reason: str = "emergency stop") -> bool:
        """Zero the outputs now and abort the trial (planning included). Never blocks.
        False if the channel could not take it (the caller then kills the process)."""
        child = self._child
        if child is None:
            return True  # nothing was ever started: nothing is driven
        return child.estop.trigger(seq, reason)

    def heartbeat(self) -> None:
        """Tell the robot process the caller (the server's event loop) is alive. Never
        blocks; once beats have begun, a trial running through a silence longer than
        ``Settings.heartbeat_timeout_s`` is aborted by the robot process itself."""
        child = self._child
        if child is not None:
            child.estop.beat()

    def estop_ack(self, seq: int) -> EstopAck | None:
        """The robot process's acknowledgement of emergency stop ``seq``, if any yet."""
        child = self._child
        return None if child is None else child.estop.acked(seq)

    def kill(self) -> None:
        """End the robot process at once (SIGKILL): its port closes, and the board's
        watchdog zeroes the motors. The last resort of an unconfirmed emergency stop."""
        child = self._child
        if child is not None:
            child.kill()
