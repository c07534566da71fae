"""The experiment queue: owns the robot while an experiment runs, one trial after another.

Experiments run in the order they were queued, each through ``TrialManager.start`` like
any trial (recorded as usual, with the experiment's id, condition and repeat in the
recording's ``labels``). While one runs, trials started by hand are refused with 409
(``ExperimentRunning``). Statuses::

    queued -> running -> completed
                 |  ^
          pause  v  | resume
               paused          cancel (any unfinished state) -> cancelled
    (server restart) -> interrupted --resume--> queued

* **pause** lets the current trial finish and then holds the queue; **cancel** stops the
  current trial (its recording is kept) and skips the rest;
* the **emergency stop** aborts the current trial as always; the queue sees that trial
  end "emergency stop" and pauses the experiment, so nothing moves again until a person
  resumes it. A run cut short that way (or by a restart, a robot-process death or a
  stop by hand) is run again on resume; its earlier attempt is kept in ``earlier``;
* **persistence**: each experiment is a JSON file in ``<recordings>/experiments/``,
  rewritten atomically (temporary file, fsync, rename) whenever a run changes. After a
  restart an experiment that was queued, running or paused is ``interrupted`` with its
  finished runs kept: a server that starts never moves the robot by itself.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import stat
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import cast

from vgc_core.errors import VgcError
from vgc_core.experiment import Experiment, RunRecord, scores_of, summarize

from .errors import ExperimentConflict, TrialConflict, UnknownExperiment
from .experiment_models import ExperimentCreate
from .models import NoiseIn
from .trials import TrialManager

__all__ = ["ExperimentQueue", "ExperimentState", "EXPERIMENT_STATUSES", "FOLDER", "new_state",
           "save_state", "read_state"]  # fmt: skip

log = logging.getLogger("vgc.experiments")

EXPERIMENT_STATUSES = ("queued", "running", "paused", "completed", "cancelled", "interrupted")
UNFINISHED = ("queued", "running", "paused", "interrupted")
FOLDER = "experiments"
"""Sub-folder of the recordings folder holding one JSON file per experiment."""
FILE_VERSION = 1
_RERUN_REASONS = ("emergency stop", "robot process", "shutting down", "server restart",
                  "stopped by hand")  # fmt: skip


def _now() -> str:
    return datetime.now(UTC).isoformat()


@dataclasses.dataclass
class ExperimentState:
    """One experiment: its definition, its runs, where it stands."""

    id: str
    definition: ExperimentCreate
    experiment: Experiment
    records: list[RunRecord]
    status: str = "queued"
    created_at: str = dataclasses.field(default_factory=_now)
    message: str | None = None
    """What the last event did (e.g. 'paused by the emergency stop')."""
    earlier: list[dict] = dataclasses.field(default_factory=list)
    """Attempts cut short (emergency stop, restart) and run again: index, trial, reason."""

    @property
    def done(self) -> int:
        return sum(r.done for r in self.records)

    @property
    def current(self) -> RunRecord | None:
        return next((r for r in self.records if r.status == "running"), None)

    def to_public(self, summary: bool = True) -> dict[str, object]:
        exp = self.experiment
        out: dict[str, object] = {
            "id": self.id, "name": exp.name, "status": self.status,
            "created_at": self.created_at, "message": self.message,
            "progress": self.done / exp.runs, "runs": exp.runs, "done": self.done,
            "repeats": exp.repeats, "order": exp.order, "seed": exp.seed,
            "noise": None if exp.noise is None else exp.noise.to_dict(),
            "duration_s": exp.duration_s,
            "conditions": [{"label": c.label, "group": c.comparison_key(),
                            "spec": c.spec.to_dict()} for c in exp.conditions],
            "current": None if self.current is None else self.current.to_dict(),
        }  # fmt: skip
        if summary:
            out["trials"] = [self._row(r) for r in self.records]
            out["earlier"] = list(self.earlier)
            out["summary"] = summarize(exp, self.records)
        return out

    def _row(self, r: RunRecord) -> dict[str, object]:
        return {**r.to_dict(), "label": self.experiment.conditions[r.run.condition].label}

    def to_file(self) -> dict[str, object]:
        return {
            "format": "vgc-lab experiment", "version": FILE_VERSION, "id": self.id,
            "created_at": self.created_at, "status": self.status, "message": self.message,
            "definition": self.definition.model_dump(mode="json"),
            "records": [r.to_dict() for r in self.records], "earlier": self.earlier,
        }  # fmt: skip


class ExperimentQueue:
    """Runs queued experiments on the manager's robot, one trial at a time."""

    def __init__(self, manager: TrialManager, folder: Path, simulated: bool) -> None:
        self.manager = manager
        self.folder = Path(folder) / FOLDER
        self.simulated = simulated
        self._experiments: dict[str, ExperimentState] = {}
        self._cv = threading.Condition()
        self._closed = False
        self._cancel_current = False
        self._thread: threading.Thread | None = None
        self.skipped: list[str] = []
        """Files of the experiments folder that could not be read back, with why."""
        self._load()

    # -- lifecycle ---------------------------------------------------------------
    def open(self) -> None:
        self._thread = threading.Thread(target=self._run, name="experiments", daemon=True)
        self._thread.start()

    def hold(self) -> None:
        """Start no further trial (the server is shutting down). Takes no lock, so a
        signal handler may call it whatever the queue is doing."""
        self._closed = True

    def close(self, timeout_s: float = 10.0) -> None:
        """Start no further trial and wait for the runner to record the current one's
        end (the caller aborts that trial: ``TrialManager.shutdown``)."""
        self._closed = True
        with self._cv:
            self._cv.notify_all()
        if self._thread is not None:
            self._thread.join(timeout_s)

    # -- queries -----------------------------------------------------------------
    def list(self) -> list[ExperimentState]:
        return sorted(self._experiments.values(), key=lambda e: e.created_at)

    def get(self, experiment_id: str) -> ExperimentState:
        try:
            return self._experiments[experiment_id]
        except KeyError:
            raise UnknownExperiment(f"no experiment with id {experiment_id!r}") from None

    # -- commands ----------------------------------------------------------------
    def submit(self, definition: ExperimentCreate) -> ExperimentState:
        """Queue an experiment (InvalidParameter before anything is queued)."""
        with self._cv:
            eid = f"e{len(self._experiments) + 1}-{int(time.time())}"
            while eid in self._experiments:
                eid += "x"
            state = new_state(eid, definition, self.simulated)
            self._experiments[eid] = state
            self._save(state)
            self._cv.notify_all()
        return state

    def pause(self, experiment_id: str) -> ExperimentState:
        with self._cv:
            state = self.get(experiment_id)
            if state.status not in ("queued", "running"):
                raise ExperimentConflict(
                    f"experiment {experiment_id} is {state.status}: only a queued or running "
                    "one can be paused"
                )
            state.status = "paused"
            state.message = (
                "paused: the current trial finishes, then nothing runs until it is resumed"
                if state.current is not None else "paused"
            )  # fmt: skip
            self._release(state)
            self._save(state)
            self._cv.notify_all()
        return state

    def resume(self, experiment_id: str) -> ExperimentState:
        with self._cv:
            state = self.get(experiment_id)
            if state.status not in ("paused", "interrupted"):
                raise ExperimentConflict(
                    f"experiment {experiment_id} is {state.status}: only a paused or "
                    "interrupted one can be resumed"
                )
            for rec in state.records:
                if rec.done and _to_rerun(rec):
                    state.earlier.append({"index": rec.run.index, "trial_id": rec.trial_id,
                                          "recording": rec.recording, "status": rec.status,
                                          "reason": rec.reason})  # fmt: skip
                    state.records[rec.run.index] = RunRecord(rec.run)
            state.status = "queued"
            state.message = f"resumed: {state.experiment.runs - state.done} runs to go"
            self._save(state)
            self._cv.notify_all()
        return state

    def cancel(self, experiment_id: str) -> ExperimentState:
        with self._cv:
            state = self.get(experiment_id)
            if state.status not in UNFINISHED:
                raise ExperimentConflict(
                    f"experiment {experiment_id} is already {state.status}: nothing to cancel"
                )
            current = state.current
            for rec in state.records:
                if rec.status == "pending":
                    rec.status = "skipped"
                    rec.reason = "the experiment was cancelled"
            state.status = "cancelled"
            state.message = "cancelled" + (": its current trial is stopped" if current else "")
            self._release(state)
            self._save(state)
            self._cv.notify_all()
        if current is not None and current.trial_id is not None:
            with contextlib.suppress(VgcError):
                self.manager.stop(current.trial_id)
        return state

    # -- the runner ----------------------------------------------------------------
    def _next(self) -> tuple[ExperimentState, RunRecord] | None:
        """The next pending run: of the running experiment if there is one (a resumed
        older one waits for it), else of the oldest queued one."""
        ordered = sorted(self.list(), key=lambda e: e.status != "running")  # stable
        for state in ordered:
            if state.status in ("queued", "running"):
                rec = next((r for r in state.records if r.status == "pending"), None)
                if rec is None:
                    state.status = "completed"
                    state.message = "completed"
                    self.manager.reserved_by = None
                    self._save(state)
                    continue
                return state, rec
        return None

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._closed and (job := self._next()) is None:
                    self.manager.reserved_by = None
                    self._cv.wait()
                if self._closed:
                    return
                assert job is not None  # the wait above ends with a job unless closed
                state, rec = job
                state.status = "running"
                self.manager.reserved_by = (state.id, state.experiment.name)
                rec.status = "running"
                self._save(state)
            try:
                self._run_one(state, rec)
            except Exception:  # noqa: BLE001 - a bug must not end the queue silently
                log.exception("experiment %s: run %d failed", state.id, rec.run.index)
                with self._cv:
                    rec.status, rec.reason = "aborted", "internal error while running it"
                    self._save(state)

    def _run_one(self, state: ExperimentState, rec: RunRecord) -> None:
        exp = state.experiment
        spec = exp.spec_for(rec.run)
        labels = exp.labels_for(rec.run, state.id)
        trial = None
        while trial is None:
            try:
                trial = self.manager.start(spec, state.definition.record, labels=labels,
                                           experiment=state.id)  # fmt: skip
            except TrialConflict:  # a trial started by hand before the queue took the robot
                if self._stopping(state):
                    with self._cv:
                        rec.status = "pending"
                        self._save(state)
                    return
                time.sleep(0.2)
            except VgcError as err:  # refused before it moved (unreachable, bad gains)
                with self._cv:
                    rec.status, rec.reason = "rejected", str(err)
                    self._save(state)
                return
        with self._cv:
            rec.trial_id, rec.recording = trial.id, trial.recording
            cancelled = state.status == "cancelled"  # while it was being started
            self._save(state)
        if cancelled:
            with contextlib.suppress(VgcError):
                self.manager.stop(trial.id)
        trial.done.wait()
        # The public result is the TrialResult's dict (its reason a str), or None.
        result = cast("dict[str, object] | None", trial.to_public()["result"]) or {}
        with self._cv:
            rec.status = trial.status
            rec.reason = cast("str | None", result.get("reason"))
            rec.scores = scores_of(result)
            if _to_rerun(rec) and state.status == "running":
                state.status = "paused"
                state.message = (
                    f"paused: run {rec.run.index + 1} ended {rec.status} ({rec.reason}); "
                    "resume runs it again, then the rest"
                )
            self._save(state)

    def _release(self, state: ExperimentState) -> None:
        """A paused or cancelled experiment no longer owns the robot: trials by hand may
        start as soon as its current trial ends (they get 409 trial_running until then),
        not only once the runner thread has woken up after it."""
        reserved = self.manager.reserved_by
        if reserved is not None and reserved[0] == state.id:
            self.manager.reserved_by = None

    def _stopping(self, state: ExperimentState) -> bool:
        return self._closed or state.status not in ("queued", "running")

    # -- persistence ----------------------------------------------------------------
    def _save(self, state: ExperimentState) -> None:
        save_state(self.folder, state)

    def _load(self) -> None:
        """Experiments from an earlier run of the server; unfinished ones interrupted."""
        try:
            files = sorted(self.folder.glob("*.json"))
        except OSError:
            return
        for file in files:
            try:
                state = read_state(file)
            except (OSError, ValueError, KeyError, TypeError, AttributeError, VgcError) as err:
                log.warning("experiment file %s skipped: %s", file.name, err)
                self.skipped.append(f"{file.name}: {err}")
                continue
            if state.status in ("queued", "running", "paused"):
                for rec in state.records:
                    if rec.status == "running":
                        rec.status, rec.reason = "aborted", "server restart"
                state.status = "interrupted"
                state.message = ("interrupted by a server restart: resume runs the rest "
                                 f"({state.experiment.runs - state.done} runs)")  # fmt: skip
                self._save(state)
            self._experiments[state.id] = state


def new_state(eid: str, definition: ExperimentCreate, simulated: bool) -> ExperimentState:
    """A new experiment with every run pending (InvalidParameter on a bad definition).
    Its noise is stored resolved, so that a restart rebuilds the same runs whatever
    backend it has."""
    experiment = definition.to_experiment(simulated)
    noise = "none" if experiment.noise is None else _noise_in(experiment.noise)
    definition = definition.model_copy(update={"noise": noise})
    return ExperimentState(eid, definition, experiment,
                           [RunRecord(run) for run in experiment.schedule()])  # fmt: skip


def save_state(folder: Path, state: ExperimentState) -> None:
    """Write ``folder/<id>.json`` atomically (temporary file, fsync, rename: a crash
    leaves the old file or the new one). A failure is logged and put in the
    experiment's message, never raised: the runs go on."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        target = folder / f"{state.id}.json"
        tmp = target.with_suffix(".json.tmp")
        with open(tmp, "wb") as f:
            f.write(json.dumps(state.to_file(), indent=1).encode())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except OSError as err:
        log.error("experiment %s could not be saved: %s", state.id, err)
        state.message = f"not saved to disk ({err.strerror}): it will not survive a restart"


def _to_rerun(rec: RunRecord) -> bool:
    """A run cut short by something other than its own condition: run it again."""
    if rec.status == "stopped":
        return True
    return rec.status == "aborted" and any(w in (rec.reason or "") for w in _RERUN_REASONS)


def _noise_in(noise) -> NoiseIn:
    return NoiseIn(**noise.to_dict())


STATE_FILE_BYTES = 50_000_000
"""Largest experiment file read back (2,000 runs with waypoint paths stay far below)."""


def _read_own_file(file: Path) -> bytes:
    """The file's bytes: a regular file of the folder itself, never through a link (the
    recordings folder is hostile input), and bounded."""
    fd = os.open(file, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ValueError("not a regular file")
        data = f.read(STATE_FILE_BYTES + 1)
    if len(data) > STATE_FILE_BYTES:
        raise ValueError(f"larger than {STATE_FILE_BYTES // 1_000_000} MB")
    return data


def read_state(file: Path) -> ExperimentState:
    """An experiment file as written by ``save_state`` (ValueError and friends if not)."""
    raw = json.loads(_read_own_file(file))
    if not isinstance(raw, dict):
        raise ValueError("not a JSON object")
    if raw.get("format") != "vgc-lab experiment" or raw.get("version") != FILE_VERSION:
        raise ValueError("not a vgc-lab experiment file of this version")
    definition = ExperimentCreate.model_validate(raw["definition"])
    experiment = definition.to_experiment(simulated=True)  # its noise was checked when queued
    records = [RunRecord.from_dict(d) for d in raw["records"]]
    if [r.run for r in records] != experiment.schedule():
        raise ValueError("its runs do not match its definition's schedule")
    return ExperimentState(
        raw["id"],
        definition,
        experiment,
        records,
        raw["status"],
        raw["created_at"],
        raw.get("message"),
        list(raw.get("earlier", [])),
    )
