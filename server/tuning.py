"""Tuning from the browser: `vgc tune` as a background job in a process of its own.

Why a process: a tune runs hundreds of simulated trials on both cores. In its own
process it can be ended at once (cancel is SIGKILL, nothing to clean up: it only
computes), and it never holds the web process's interpreter. It always tunes on the
simulated model (the server's simulated plant, or the default one on a real robot):
gains are searched for, never tried on the robot.

It never runs beside a trial: starting a tune while a trial or an experiment runs is
refused (409), and a trial that starts while a tune runs cancels the tune (the robot
process's control loop must not share the cores with it). Progress comes back on a
queue and is kept on the job (``GET /api/tune/{id}``, or streamed as Server-Sent Events
by ``GET /api/tune/{id}/events``); the result's gains are ready for a trial's ``gains``
or an experiment's gain preset.
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing as mp
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Literal

from pydantic import Field

from vgc_core.errors import VgcError

from .errors import TrialConflict, TuneConflict, UnknownTuneJob
from .models import Finite, _Strict

__all__ = ["TuneCreate", "TuneJobs", "TuneJob"]

JOBS_KEPT = 50


class TuneCreate(_Strict):
    """What to tune: the same options as `vgc tune`."""

    path: Literal["step", "line", "circle", "spiral"] = "circle"
    controller: Literal["pid", "vg", "both"] = "both"
    budget: int = Field(200, ge=16, le=5000, description="simulated trials per controller")
    duration_s: Finite | None = Field(None, gt=0, le=120, description="trial length, s")
    rate_hz: Finite = Field(1000.0, ge=100, le=5000)
    max_rms_error_m: Finite | None = Field(None, gt=0, description="only gains this accurate")
    span_decades: Finite = Field(1.5, ge=0.1, le=6)
    seed: int = Field(0, ge=0, lt=2**31)


@dataclass
class TuneJob:
    id: str
    request: TuneCreate
    status: str = "running"
    """running, completed, failed, cancelled."""
    message: str = ""
    progress: dict[str, dict[str, float]] = field(default_factory=dict)
    """Per controller: trials used, budget, best mean S so far."""
    results: dict[str, dict[str, Any]] = field(default_factory=dict)
    started: float = field(default_factory=time.time)
    version: int = 0
    """Counts changes (the event stream sends one event per change)."""

    @property
    def fraction(self) -> float:
        controllers = ("pid", "vg") if self.request.controller == "both" else (
            self.request.controller,)  # fmt: skip
        used = sum(self.progress.get(c, {}).get("used", 0) for c in controllers)
        return min(1.0, used / (self.request.budget * len(controllers)))

    def to_public(self) -> dict[str, object]:
        return {
            "id": self.id, "status": self.status, "message": self.message,
            "request": self.request.model_dump(), "progress": self.progress,
            "fraction": 1.0 if self.status == "completed" else self.fraction,
            "results": self.results, "elapsed_s": time.time() - self.started,
        }  # fmt: skip


def _tune_main(request: dict[str, Any], model: tuple[Any, Any], out: Any) -> None:
    """The tune process: run `vgc tune`'s search, report progress and results."""
    from vgc_core import Simulator
    from vgc_core.tuning import tune

    req = TuneCreate.model_validate(request)
    controllers = ("pid", "vg") if req.controller == "both" else (req.controller,)
    plant, dynamics = model
    sim = Simulator(plant=plant, dynamics=dynamics)
    try:
        for c in controllers:
            last = [0.0]

            def progress(used: int, budget: int, best: float, c: str = c, last=last) -> None:
                now = time.monotonic()
                if now - last[0] >= 0.2 or used >= budget:
                    last[0] = now
                    out.put(("progress", c, {"used": used, "budget": budget,
                                             "best_mean_S": best}))  # fmt: skip

            result = tune(req.path, c, req.budget, duration_s=req.duration_s,
                          rate_hz=req.rate_hz, max_rms_error_m=req.max_rms_error_m,
                          seed=req.seed, span_decades=req.span_decades, simulator=sim,
                          progress=progress)  # fmt: skip
            d = result.to_dict()
            d.pop("history", None)
            out.put(("result", c, d))
        out.put(("done", None, None))
    except VgcError as err:
        out.put(("failed", None, str(err)))
    except Exception as err:  # noqa: BLE001 - reported to the job, never lost
        out.put(("failed", None, f"{type(err).__name__}: {err}"))


class TuneJobs:
    """The server's tune jobs: at most one runs at a time."""

    def __init__(self, manager: Any, plant: Any = None, dynamics: Any = None) -> None:
        self.manager = manager
        self.model = (plant, dynamics)
        """The simulated model tuned on: the server's simulated plant and arm dynamics
        (None: the defaults, also on a real robot)."""
        self._jobs: dict[str, TuneJob] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._process: mp.process.BaseProcess | None = None
        self._running: TuneJob | None = None
        manager.before_trial.append(self._trial_starting)

    def start(self, request: TuneCreate) -> TuneJob:
        with self._lock:
            if self._running is not None:
                raise TuneConflict(f"tune job {self._running.id} is running: one at a time")
            current = self.manager.current
            if current is not None:
                raise TrialConflict(current.id)
            reserved = self.manager.reserved_by
            if reserved is not None:
                raise TuneConflict(
                    f"experiment {reserved[0]} is running on the robot: tune when it is paused "
                    "or done (tuning would share the cores with the control loop)"
                )
            job = TuneJob(f"tune{next(self._ids)}-{int(time.time())}", request)
            self._jobs[job.id] = job
            while len(self._jobs) > JOBS_KEPT:
                self._jobs.pop(next(iter(self._jobs)))
            ctx = mp.get_context("spawn")
            out = ctx.Queue()
            self._process = ctx.Process(target=_tune_main, name="vgc-tune", daemon=True,
                                        args=(request.model_dump(), self.model, out))  # fmt: skip
            self._process.start()
            self._running = job
        threading.Thread(target=self._follow, args=(job, self._process, out), daemon=True,
                         name=f"follow-{job.id}").start()  # fmt: skip
        return job

    def get(self, job_id: str) -> TuneJob:
        try:
            return self._jobs[job_id]
        except KeyError:
            raise UnknownTuneJob(f"no tune job with id {job_id!r}") from None

    def list(self) -> list[TuneJob]:
        return list(self._jobs.values())

    def cancel(self, job_id: str, why: str = "cancelled") -> TuneJob:
        job = self.get(job_id)
        with self._lock:
            if job is self._running and self._process is not None:
                self._process.kill()
                self._finish(job, "cancelled", why)
        return job

    def _trial_starting(self) -> None:
        running = self._running
        if running is not None:
            self.cancel(running.id, "cancelled: a trial started on the robot (a tune never "
                                    "shares the cores with the control loop)")  # fmt: skip

    def _finish(self, job: TuneJob, status: str, message: str) -> None:
        """With the lock held."""
        if job.status == "running":
            job.status, job.message = status, message
            job.version += 1
        if self._running is job:
            self._running = None

    def _follow(self, job: TuneJob, process, out) -> None:
        while True:
            try:
                kind, controller, payload = out.get(timeout=0.5)
            except queue.Empty:
                if not process.is_alive():
                    with self._lock:
                        self._finish(job, "failed", f"the tune process ended (exit code "
                                                    f"{process.exitcode})")  # fmt: skip
                    return
                continue
            except (EOFError, OSError):
                return
            with self._lock:
                if job.status != "running":
                    return
                if kind == "progress":
                    job.progress[controller] = payload
                elif kind == "result":
                    job.results[controller] = payload
                    job.progress[controller] = {**job.progress.get(controller, {}),
                                                "used": payload["evaluations"]}  # fmt: skip
                elif kind == "done":
                    self._finish(job, "completed", "completed")
                elif kind == "failed":
                    self._finish(job, "failed", str(payload))
                job.version += 1
                if job.status != "running":
                    break
        with contextlib.suppress(Exception):
            process.join(5)
