"""A bounded pool of worker processes for the CPU-heavy requests (``jobs.py``).

Why processes, not threads: the heavy work is compiled code (numba) that holds the
interpreter lock for its whole duration, so in a thread it would stop the event loop —
and with it the emergency stop — for as long as it runs (measured before this pool:
``POST /api/estop`` took 1.5-1.8 s behind three clients asking for workspace maps).

Bounded: at most ``workers`` jobs run at once and ``queue`` more wait; beyond that a
request is refused at once with 503 and a Retry-After, rather than piling up. The
workers start on the first heavy request (most servers never need them), with the
``spawn`` method (never fork a threaded server), at a low priority (nice 10), so even
when they run they take the CPU after the web process and the robot process. They die
with the web process, however it ends (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import os
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from . import jobs
from .errors import ServerBusy
from .realtime import die_with_parent, name_process

__all__ = ["WorkPool", "ServerBusy", "WORKER_NICE"]

WORKER_NICE = 10


def _init_worker() -> None:
    name_process("vgc-work")
    die_with_parent()
    with contextlib.suppress(OSError):  # absolute: the web process may run raised
        os.setpriority(os.PRIO_PROCESS, 0, WORKER_NICE)


class WorkPool:
    """Runs ``jobs`` functions in worker processes; see the module docstring."""

    def __init__(self, workers: int = 2, queue: int = 16) -> None:
        self.workers = workers
        self.queue = queue
        self._lock = threading.Lock()
        self._executor: ProcessPoolExecutor | None = None
        self._in_flight = 0

    @property
    def in_flight(self) -> int:
        return self._in_flight

    def _pool(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._executor is None:
                ctx = multiprocessing.get_context("spawn")
                self._executor = ProcessPoolExecutor(self.workers, mp_context=ctx,
                                                     initializer=_init_worker)  # fmt: skip
            return self._executor

    async def run(self, fn: Callable[..., bytes], *args: Any) -> bytes:
        """``fn(*args)`` in a worker; raises ServerBusy when the pool is full, and the
        job's own VgcError (a bad input) as it was raised."""
        with self._lock:
            if self._in_flight >= self.workers + self.queue:
                raise ServerBusy(
                    f"the server is busy with {self._in_flight} heavy requests (plans, maps, "
                    "comparisons); at most "
                    f"{self.workers + self.queue} at once: try again in a moment"
                )
            self._in_flight += 1
        try:
            return await self._submit(fn, args)
        finally:
            with self._lock:
                self._in_flight -= 1

    async def _submit(self, fn: Callable[..., bytes], args: tuple) -> bytes:
        try:
            return await asyncio.wrap_future(self._pool().submit(fn, *args))
        except BrokenProcessPool:
            # A worker died (killed, out of memory): start a new pool and try once more.
            self._discard()
            return await asyncio.wrap_future(self._pool().submit(fn, *args))

    def _discard(self) -> None:
        with self._lock:
            executor, self._executor = self._executor, None
        if executor is not None:
            executor.shutdown(wait=False, cancel_futures=True)

    def warm_up(self) -> None:
        """Start the workers and load their compiled code now (benchmarks, tests)."""
        pool = self._pool()
        for future in [pool.submit(jobs.warm_up) for _ in range(self.workers)]:
            future.result()

    def close(self) -> None:
        self._discard()
