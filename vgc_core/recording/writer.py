"""Writing a trial to MCAP while it runs, off the control loop's thread.

``TrialRecorder`` is a loop subscriber. The loop hands it each block of samples; the
recorder puts the block on a bounded queue and returns at once. A writer thread
encodes the messages (format 2: every number at its resolution, ``format``) and writes
them with ``mcapwriter``: zstd chunks of about 256 KiB compressed by zstd's optimal
parser, and a flush at least every half second, so a crash loses well under a second.

Before anything moves, ``open()`` checks the folder and the free space, creates the
file exclusively, and writes and flushes the header, schemas, channels, the ``trial``
metadata record and the path, geometry and plan attachments. A write error during the
trial calls ``on_fault`` (the loop's abort), and the file keeps everything written
before it.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import queue
import shutil
import threading
import time
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ..backends.base import Backend, SampleBlock
from ..controllers import Controller
from ..errors import RecordingWriteError
from ..fluctuation import SAMPLE_PERIOD_S, WINDOW, sample_stride
from ..planning import TrialPlan
from . import format as fmt
from .mcapwriter import ChunkedWriter
from .names import create_recording_file
from .schemas import (
    LOG_SCHEMA,
    LOG_SCHEMA_NAME,
    SCENE_UPDATE_SCHEMA,
    SCENE_UPDATE_SCHEMA_NAME,
    STATE_SCHEMA,
    STATE_SCHEMA_NAME,
)
from .ticks import encode_column

__all__ = ["TrialRecorder", "CHUNK_BYTES", "FLUSH_EVERY_S", "BYTES_PER_STEP_ESTIMATE"]

CHUNK_BYTES = 256 * 1024
FLUSH_EVERY_S = 0.5
BYTES_PER_STEP_ESTIMATE = 250
"""Upper estimate of file bytes per control step (the free-space check uses it; format 2
measures about 100 at 1 kHz with the arm view, docs/performance.md)."""
SPARE_BYTES = 16 * 1024 * 1024

_END = object()


def _version() -> str:
    from .. import __version__

    return __version__


class TrialRecorder:
    """Records one trial into ``folder`` (or into ``stream``, for tests and tools)."""

    def __init__(
        self,
        folder: Path | str,
        plan: TrialPlan,
        controller: Controller,
        backend: Backend,
        *,
        realtime: bool = False,
        queue_blocks: int = 512,
        stream: BinaryIO | None = None,
        labels: Mapping[str, str] | None = None,
    ) -> None:
        self.folder = Path(folder)
        self.labels = dict(labels or {})
        """Written as the ``labels`` metadata record (an experiment's id and condition)."""
        self.plan = plan
        self.controller = controller
        self.backend = backend
        self.realtime = realtime
        self.path: Path | None = None
        self.on_fault: Callable[[str], None] | None = None
        self.error: str | None = None
        self.max_enqueue_s = 0.0
        """Longest time a loop thread spent handing a block over (for benchmarks)."""
        self._stream = stream
        self._queue: queue.Queue = queue.Queue(maxsize=queue_blocks)
        self._thread: threading.Thread | None = None
        self._writer: ChunkedWriter | None = None
        self._file: BinaryIO | None = None
        self._t0_ns = 0
        self._channels: dict[str, int] = {}
        self._arm_stride = max(1, int(round(plan.rate_hz / fmt.ARM_RATE_HZ)))
        self._sample_stride = sample_stride(plan.dt, SAMPLE_PERIOD_S)
        """The fluctuation index's sampling: x is written exact at these steps."""
        self._exact_gains = controller.kind == "pid"
        """A PID's kp and kd are its constant gains: written exactly (they cost nothing)."""
        self._next_path_t = 0.0
        self._drawn_path = fmt.drawn_path(plan.x_desired)
        """What /viz/path draws, computed once (the path does not change)."""
        self._last_flush = 0.0
        self._columns: dict[str, list] = {k: [] for k in fmt.COLUMNS}

    # -- lifecycle ---------------------------------------------------------------
    def open(self) -> Path | None:
        """Create the file and write everything that precedes the first sample."""
        if self._stream is None:
            self._check_free_space()
            self.path, self._file = create_recording_file(
                self.folder, self.plan.path.kind, self.controller.kind
            )
        else:
            self._file = self._stream
        try:
            self._t0_ns = time.time_ns()
            # Data CRCs cover every byte of the data section: readers can tell a damaged
            # file from an intact one without decompressing it (integrity.py).
            w = ChunkedWriter(self._file, chunk_size=CHUNK_BYTES)
            w.start(profile="", library=f"vgc-lab {_version()}")
            for topic, name, schema in (
                (fmt.TOPIC_STATE, STATE_SCHEMA_NAME, STATE_SCHEMA),
                (fmt.TOPIC_ARM, SCENE_UPDATE_SCHEMA_NAME, SCENE_UPDATE_SCHEMA),
                (fmt.TOPIC_PATH, SCENE_UPDATE_SCHEMA_NAME, SCENE_UPDATE_SCHEMA),
                (fmt.TOPIC_LOG, LOG_SCHEMA_NAME, LOG_SCHEMA),
            ):
                sid = w.register_schema(name, "jsonschema", json.dumps(schema).encode())
                self._channels[topic] = w.register_channel(topic, "json", sid)
            w.add_metadata("trial", self._trial_metadata())
            if self.labels:
                w.add_metadata("labels", {str(k): str(v) for k, v in self.labels.items()})
            w.add_attachment(self._t0_ns, self._t0_ns, "path.json", "application/json",
                             json.dumps(self._path_attachment()).encode())  # fmt: skip
            w.add_attachment(self._t0_ns, self._t0_ns, "geometry.json", "application/json",
                             json.dumps(self.backend.geometry.to_dict()).encode())  # fmt: skip
            w.add_attachment(self._t0_ns, self._t0_ns, fmt.PLAN_ATTACHMENT, "application/x-npz",
                             self._plan_npz())  # fmt: skip
            self._writer = w
            self._log(0.0, fmt.LOG_INFO, f"trial started: {self._headline()}")
            w.flush()
            if self.path is not None:
                os.fsync(self._file.fileno())
        except OSError as err:
            self._discard()
            name = self.path.name if self.path is not None else "stream"
            raise RecordingWriteError(
                f"cannot write the recording {name}: {err.strerror or type(err).__name__}"
            ) from err
        self._last_flush = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="vgc-recorder", daemon=True)
        self._thread.start()
        return self.path

    def __call__(self, block: SampleBlock) -> None:
        """Loop subscriber: hand the block to the writer thread."""
        t0 = time.perf_counter()
        if self.realtime:
            try:
                self._queue.put_nowait(block)
            except queue.Full:
                self._fault("the recording fell behind the control loop (disk too slow)")
        else:
            self._queue.put(block)  # offline: wait for the disk rather than lose data
        self.max_enqueue_s = max(self.max_enqueue_s, time.perf_counter() - t0)

    def note(self, t: float, level: int, text: str) -> None:
        """Queue a /log message at trial time t (faults, stop requests)."""
        self._queue.put(("log", t, level, text))

    def finish(self, result) -> None:
        """Write the end of the trial and the summary; wait for the writer thread."""
        self._queue.put(("end", result))
        if self._thread is not None:
            self._thread.join()

    # -- writer thread -----------------------------------------------------------
    def _run(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if isinstance(item, SampleBlock):
                    if self.error is None:
                        self._write_block(item)
                elif item[0] == "log":
                    if self.error is None:
                        self._log(item[1], item[2], item[3])
                elif item[0] == "end":
                    self._write_end(item[1])
                    return
                if self.error is None and time.monotonic() - self._last_flush >= FLUSH_EVERY_S:
                    self._mcap().flush()
                    self._last_flush = time.monotonic()
            except (OSError, ValueError) as err:
                if item is not None and isinstance(item, tuple) and item[0] == "end":
                    self._close_file()
                    return
                self._fault(
                    f"writing the recording failed: {getattr(err, 'strerror', None) or err}"
                )

    def _mcap(self) -> ChunkedWriter:
        w = self._writer
        assert w is not None  # open() sets it before anything is written
        return w

    def _ns(self, t: float) -> int:
        return self._t0_ns + int(round(t * 1e9))

    def _write_block(self, block: SampleBlock) -> None:
        for key, attr in fmt.COLUMNS.items():
            self._columns[key].append(getattr(block, attr))
        w = self._mcap()
        payloads = fmt.state_payloads(block, self._sample_stride, self._exact_gains)
        times = [self._ns(t) for t in block.t.tolist()]
        w.add_messages(self._channels[fmt.TOPIC_STATE], times, payloads, block.first)
        first = block.first
        for i in range(len(block)):
            step = first + i
            t = float(block.t[i])
            if step % self._arm_stride == 0:
                ns = self._ns(t)
                w.add_message(self._channels[fmt.TOPIC_ARM], ns,
                              fmt.arm_scene(self.backend.geometry, block.config[i], ns), ns)  # fmt: skip
            if t >= self._next_path_t:
                ns = self._ns(t)
                w.add_message(self._channels[fmt.TOPIC_PATH], ns,
                              fmt.path_scene(self._drawn_path, ns, drawn=True), ns)  # fmt: skip
                self._next_path_t += fmt.PATH_REPEAT_S

    def _log(self, t: float, level: int, text: str) -> None:
        ns = self._ns(t)
        self._mcap().add_message(
            self._channels[fmt.TOPIC_LOG], ns, fmt.log_message(ns, level, text), ns
        )

    def _write_end(self, result) -> None:
        if self.error is None and self._writer is not None:
            end_t = result.steps * self.plan.dt
            level = fmt.LOG_INFO if result.status == "completed" else fmt.LOG_WARNING
            self._log(end_t, level, f"trial {result.status}: {result.reason}")
            self._writer.add_metadata("trial_end", _end_metadata(result))
            self._writer.add_attachment(self._t0_ns, self._ns(end_t), fmt.COLUMNS_ATTACHMENT,
                                        "application/x-npz", self._columns_npz())  # fmt: skip
            times = self._sample_times(result.steps)
            if times is not None:
                self._writer.add_attachment(self._t0_ns, self._ns(end_t),
                                            fmt.SAMPLE_TIMES_ATTACHMENT, "application/x-npz",
                                            times)  # fmt: skip
            self._writer.finish()
        self._close_file()

    def _sample_times(self, steps: int) -> bytes | None:
        """sample_times.npz from a backend that timestamps its samples (its
        ``sample_times()``: arrays per control step), cut to the trial's steps; None
        for one that does not (the simulator)."""
        source = getattr(self.backend, "sample_times", None)
        if source is None:
            return None
        arrays = {k: np.asarray(v, dtype=float)[:steps] for k, v in source().items()}
        return _npz(arrays)

    def _columns_npz(self) -> bytes:
        """columns.npz (format 2): the columns as the messages carry them, as ticks."""
        cols = {k: np.concatenate(v) if v else np.zeros((0, 3) if k.startswith("x_") else 0)
                for k, v in self._columns.items()}  # fmt: skip
        n = cols["t"].size
        sampled = np.arange(n) % self._sample_stride == 0
        arrays: dict[str, np.ndarray] = {}
        for key, values in cols.items():
            exact = sampled if key.startswith("x_") else None
            if self._exact_gains and key in ("kp", "kd"):
                exact = np.ones(n, dtype=bool)
            arrays.update(encode_column(key, values, fmt.COLUMN_DECIMALS[key], exact))
        return _npz(arrays)

    def _plan_npz(self) -> bytes:
        """plan.npz: what the messages leave out of the plan, for every planned step."""
        arrays: dict[str, np.ndarray] = {}
        for key, values in (("rods_desired", self.plan.rods_desired),
                            ("direction", self.plan.direction)):  # fmt: skip
            arrays.update(encode_column(key, values, fmt.PLAN_DECIMALS[key]))
        return _npz(arrays)

    def _close_file(self) -> None:
        if self._file is not None and self._stream is None:
            with contextlib.suppress(OSError):
                self._file.close()

    def _fault(self, message: str) -> None:
        if self.error is None:
            self.error = message
            if self.on_fault is not None:
                self.on_fault(message)

    # -- helpers -----------------------------------------------------------------
    def _discard(self) -> None:
        self._close_file()
        if self.path is not None:
            with contextlib.suppress(OSError):
                self.path.unlink()

    def _check_free_space(self) -> None:
        probe = self.folder
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        try:
            free = shutil.disk_usage(probe).free
        except OSError as err:
            raise RecordingWriteError(
                f"cannot use the recordings folder: {err.strerror or type(err).__name__}"
            ) from err
        need = self.plan.steps * BYTES_PER_STEP_ESTIMATE + SPARE_BYTES
        if free < need:
            raise RecordingWriteError(
                "not enough free space for the recording in the recordings folder: "
                f"{free / 1e6:.1f} MB free, this trial needs about {need / 1e6:.1f} MB"
            )

    def _headline(self) -> str:
        gains = ", ".join(f"{k}={v:g}" for k, v in self.controller.gains.to_dict().items())
        return (
            f"{self.controller.kind.upper()} ({gains}) on the {self.plan.path.kind}, "
            f"{self.plan.duration_s:g} s at {self.plan.rate_hz:g} Hz, backend {self.backend.name}"
        )

    def _path_attachment(self) -> dict[str, object]:
        return {
            "path": self.plan.path.to_dict(),
            "start_config": self.plan.start_config.tolist(),
            "rate_hz": self.plan.rate_hz,
            "duration_s": self.plan.duration_s,
        }

    def _trial_metadata(self) -> dict[str, str]:
        describe = self.backend.describe()
        return {
            "format": fmt.FORMAT_NAME,
            "format_version": str(fmt.FORMAT_VERSION),
            "software_version": _version(),
            "start_time": datetime.fromtimestamp(self._t0_ns / 1e9, UTC).isoformat(),
            "start_time_ns": str(self._t0_ns),
            "backend": self.backend.name,
            "controller": self.controller.kind,
            "gains": json.dumps(self.controller.gains.to_dict()),
            "gains_from": json.dumps(self.controller.gains_from or {}),
            "servo": json.dumps(self.controller.settings.to_dict()),
            "path_kind": self.plan.path.kind,
            "path": json.dumps(self.plan.path.to_dict()),
            "start_config": json.dumps(self.plan.start_config.tolist()),
            "geometry": json.dumps(self.backend.geometry.to_dict()),
            "plant": json.dumps({k: v for k, v in describe.items() if k != "geometry"}),
            "rate_hz": repr(self.plan.rate_hz),
            "duration_s": repr(self.plan.duration_s),
            "steps": str(self.plan.steps),
            "sample_period_s": repr(SAMPLE_PERIOD_S),
            "window": str(WINDOW),
        }


def _npz(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # numpy's stub matches **arrays against allow_pickle: bool
    return buf.getvalue()


def _end_metadata(result) -> dict[str, str]:
    def num(v: float | None) -> str:
        return "" if v is None or (isinstance(v, float) and math.isnan(v)) else repr(float(v))

    return {
        "status": result.status,
        "reason": result.reason,
        "steps": str(result.steps),
        "duration_s": num(result.duration_s),
        "mean_S": num(result.mean_S),
        "mean_S_osc": num(result.mean_S_osc),
        "rms_error_m": num(result.rms_error_m),
        "max_error_m": num(result.max_error_m),
    }
