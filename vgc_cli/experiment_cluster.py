"""``vgc experiment run FILE --scheduler ADDRESS``: a simulated experiment's trials on a
Dask cluster.

An experiment does not batch: each run is a whole recorded trial (``run_spec``) on a
fresh simulator, with its repeat's noise seed. Runs are independent of each other, so
on a cluster each run is one task (``vgc_core.cluster.run_spec_remotely``); the worker
records it into a temporary folder and sends the file back, and it is stored here in
``--recordings`` under its own name (``-2``, ``-3`` added if the name is taken). The
scores are the ones a run here gives; the state file is the same one, saved after every
run that comes back. Runs come back in the order they finish, not in the experiment's
order (which on a simulator only decides the noise seeds, and those are the runs' own).
"""

from __future__ import annotations

import sys
import time
from contextlib import closing
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # vgc_core and server are imported when the command runs
    from server.experiment_models import ExperimentCreate
    from server.experiments import ExperimentState
    from vgc_core import ArmDynamics
    from vgc_core.cluster import RemoteTrial
    from vgc_core.experiment import RunRecord
    from vgc_core.plants import Plant

__all__ = ["run_on_cluster", "store_recording"]


def run_on_cluster(definition: ExperimentCreate, recordings: Path, scheduler: str,
                   plant: Plant | None = None,
                   dynamics: ArmDynamics | None = None) -> ExperimentState:  # fmt: skip
    """Every run of ``definition`` as a task on the cluster at ``scheduler``, saving the
    state after each. An interruption (Ctrl-C, a lost cluster) leaves the runs not yet
    back 'pending' and the experiment 'interrupted', so `vgc serve` can resume it."""
    from server.experiments import FOLDER, new_state, save_state
    from vgc_core.cluster import connect, run_spec_remotely

    state = new_state(f"e-local-{int(time.time())}", definition, simulated=True)
    folder = recordings / FOLDER
    exp = state.experiment
    with connect(scheduler) as cluster:
        assert cluster is not None  # an address was given
        tasks = [(plant, dynamics, exp.spec_for(r.run), exp.labels_for(r.run, state.id),
                  definition.record, cluster.digest) for r in state.records]  # fmt: skip
        state.status = "running"
        save_state(folder, state)
        try:
            with closing(cluster.as_completed(run_spec_remotely, tasks)) as finished:
                for done, (i, remote) in enumerate(finished, start=1):
                    rec = state.records[i]
                    _keep(rec, remote, recordings)
                    save_state(folder, state)
                    sys.stderr.write(f"run {done}/{exp.runs} back: "
                                     f"{exp.conditions[rec.run.condition].label} (repeat "
                                     f"{rec.run.repeat + 1}) {rec.status}\n")  # fmt: skip
        except BaseException as err:
            why = "Ctrl-C" if isinstance(err, KeyboardInterrupt) else str(err)
            state.status = "interrupted"
            state.message = (f"interrupted ({why}): the runs not done are pending; "
                             "`vgc serve` on this folder can resume it")  # fmt: skip
            save_state(folder, state)
            raise
    state.status, state.message = "completed", "completed"
    save_state(folder, state)
    sys.stderr.write(f"saved {folder / (state.id + '.json')}\n")
    return state


def _keep(rec: RunRecord, remote: RemoteTrial, recordings: Path) -> None:
    """Put a run that came back into its record (and its recording into the folder)."""
    from vgc_core.experiment import scores_of

    result = remote.result
    rec.status, rec.reason, rec.scores = result.status, result.reason, scores_of(result.to_dict())
    rec.recording = None
    if remote.recording_name is not None and remote.recording is not None:
        rec.recording = store_recording(recordings, remote.recording_name, remote.recording).name


def store_recording(folder: Path, name: str, data: bytes) -> Path:
    """Write a recording made on a worker into ``folder`` under ``name``, or ``name``
    with ``-2``, ``-3``, ... when taken (created exclusively: nothing is overwritten).
    RecordingWriteError with a sentence when the folder cannot take it."""
    from vgc_core.errors import RecordingWriteError
    from vgc_core.recording.names import NAME_PATTERN

    if not NAME_PATTERN.match(name):  # a worker's name stays inside the folder
        raise RecordingWriteError(f"a worker sent a recording named {name!r}, not a "
                                  "recording file name")  # fmt: skip
    stem = name.removesuffix(".mcap")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for n in range(1, 1000):
            path = folder / (name if n == 1 else f"{stem}-{n}.mcap")
            try:
                f = open(path, "xb")  # noqa: SIM115 - closed below, removed if incomplete
            except FileExistsError:
                continue
            try:
                with f:
                    f.write(data)
            except OSError:
                path.unlink(missing_ok=True)
                raise
            return path
    except OSError as err:
        raise RecordingWriteError(f"cannot store a recording in the recordings folder: "
                                  f"{err.strerror or type(err).__name__}") from err  # fmt: skip
    raise RecordingWriteError(f"too many recordings named {stem}* in the recordings folder")
