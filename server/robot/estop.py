"""The emergency-stop channel: a pipe of its own from the web process to the robot process.

Why its own: the command pipe carries trial specs (a waypoint list can be hundreds of
kB) under a lock, and the robot process answers commands one after another. An
emergency stop must not wait behind any of that. Here the web side writes one small
frame with a non-blocking ``write`` (atomic below PIPE_BUF: no lock, no thread, safe in a
signal handler), and a thread in the robot process that does nothing else, at the
loop's priority, zeroes the outputs and aborts the trial the moment it arrives. It then
writes an acknowledgement into shared memory, which the web side reads without any
round trip: ``POST /api/estop`` answers with the time the outputs were zeroed.

The robot side also treats the end of the pipe (the web process died) as an emergency
stop, and so it treats silence: the web process's event loop sends a heartbeat down the
same pipe every ``HEARTBEAT_PERIOD_S``, and a trial that runs while none has arrived for
the supervision timeout is aborted and the outputs zeroed. That covers a web process
that is alive but cannot act (a deadlocked event loop, a stopped process): neither the
board's watchdog (the robot process keeps talking to the board) nor the end of the pipe
would fire then. Supervision is armed by the first heartbeat, so a robot process driven
without an event loop (a script, a test of the process alone) is not aborted.

Timestamps are ``time.monotonic_ns()``: CLOCK_MONOTONIC is one clock for every process
on the machine, so a benchmark can subtract its own send time from them.
"""

from __future__ import annotations

import contextlib
import os
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

__all__ = ["EstopAck", "EstopLine", "EstopListener", "HEARTBEAT_PERIOD_S", "REASON_MAX"]

REASON_MAX = 200
"""Bytes of the reason sent along (the frame stays far below PIPE_BUF)."""
HEARTBEAT_PERIOD_S = 0.25
"""How often the web process's event loop says it is alive."""
_SEQ = struct.Struct("<q")
_HEARTBEAT = _SEQ.pack(-1)
"""A frame with sequence number -1: a heartbeat (emergency stops count from 1)."""
_ACK_SEQ, _ACK_RECEIVED, _ACK_ZEROED, _ACK_ABORTED = range(4)


@dataclass(frozen=True)
class EstopAck:
    """The robot process's acknowledgement of an emergency stop (or of a later one)."""

    seq: int
    received_ns: int
    """When the robot process read it (time.monotonic_ns)."""
    zeroed_ns: int
    """When it had commanded zero to every motor (time.monotonic_ns)."""
    aborted_trial: bool
    """Whether a trial (planning or running) was aborted by it."""


class EstopLine:
    """One channel: the web side keeps this object, the robot side gets ``robot_end()``."""

    def __init__(self, ctx: Any) -> None:
        self._receiver, self._sender = ctx.Pipe(duplex=False)
        os.set_blocking(self._sender.fileno(), False)  # never wait, whatever the other side
        self._acks = ctx.RawArray("q", 4)

    def robot_end(self) -> tuple[Connection, Any]:
        """What the robot process needs (passed as its arguments when it is spawned)."""
        return self._receiver, self._acks

    def after_spawn(self) -> None:
        """Close the web side's copy of the robot's end, so that the robot process sees
        end-of-file when the web process dies (and only then)."""
        self._receiver.close()

    def trigger(self, seq: int, reason: str) -> bool:
        """Send emergency stop ``seq``; False if the channel is broken or full (the
        robot process is gone or stuck: the caller falls back to killing it)."""
        frame = _SEQ.pack(seq) + reason.encode("utf-8", "replace")[:REASON_MAX]
        try:
            self._sender.send_bytes(frame)
        except (OSError, ValueError):  # BlockingIOError, BrokenPipeError, closed
            return False
        return True

    def beat(self) -> bool:
        """Say the web process's event loop is alive; False if the pipe could not take
        it (a full pipe means the listener is stuck: skipping a beat is then harmless,
        and the next emergency stop falls back to the kill anyway)."""
        try:
            self._sender.send_bytes(_HEARTBEAT)
        except (OSError, ValueError):
            return False
        return True

    def acked(self, seq: int) -> EstopAck | None:
        """The acknowledgement of ``seq`` (or of a later stop), if it arrived."""
        acks = self._acks
        done = acks[_ACK_SEQ]
        if done < seq:
            return None
        return EstopAck(done, acks[_ACK_RECEIVED], acks[_ACK_ZEROED], bool(acks[_ACK_ABORTED]))

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sender.close()


class EstopListener:
    """The robot side: a thread that waits for emergency stops and heartbeats.

    ``handle(seq, reason)`` zeroes the outputs and aborts what must be aborted, and
    returns whether a trial was aborted; ``seq`` is None when the web process is gone.
    ``on_silence(reason)`` aborts a running trial (and zeroes the outputs) when no
    heartbeat came for ``silence_s`` (None: no supervision); it is called again at every
    check while the silence lasts (a trial started meanwhile is aborted too) and must do
    nothing when no trial runs.
    """

    def __init__(
        self, receiver: Connection, acks: Any, handle: Callable[[int | None, str], bool],
        on_start: Callable[[], None], on_silence: Callable[[str], None] | None = None,
        silence_s: float | None = None,
    ) -> None:  # fmt: skip
        self._receiver = receiver
        self._acks = acks
        self._handle = handle
        self._on_start = on_start
        self._on_silence = on_silence
        self._silence_s = silence_s
        self.last_beat: float | None = None
        """time.monotonic() of the newest heartbeat; None until the first (unarmed)."""
        self.thread = threading.Thread(target=self._run, name="robot-estop", daemon=True)
        self.thread.start()

    def _wait(self) -> None:
        """Wait for the next frame (or the end of the pipe), checking for silence."""
        silence_s = self._silence_s
        if silence_s is None or self._on_silence is None:
            return  # recv_bytes blocks
        # Check four times per timeout: a silence is acted on at most 25 % late.
        while not self._receiver.poll(silence_s / 4):
            last = self.last_beat
            silent = 0.0 if last is None else time.monotonic() - last
            if silent > silence_s:
                self._on_silence(
                    f"the server stopped answering: no heartbeat from its event loop for "
                    f"{silent:.1f} s (limit {silence_s:g} s)"
                )

    def _run(self) -> None:
        self._on_start()  # the loop's priority: an emergency stop preempts everything
        while True:
            try:
                self._wait()
                frame = self._receiver.recv_bytes()
            except (EOFError, OSError):
                self._handle(None, "the server process ended")
                return
            if frame == _HEARTBEAT:
                self.last_beat = time.monotonic()
                continue
            received = time.monotonic_ns()
            (seq,) = _SEQ.unpack_from(frame)
            reason = frame[_SEQ.size :].decode("utf-8", "replace") or "emergency stop"
            aborted = self._handle(seq, reason)
            acks = self._acks
            acks[_ACK_RECEIVED] = received
            acks[_ACK_ZEROED] = time.monotonic_ns()
            acks[_ACK_ABORTED] = int(aborted)
            acks[_ACK_SEQ] = seq  # last: a reader that sees seq sees the rest
