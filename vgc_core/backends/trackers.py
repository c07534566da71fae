"""Where the serial backend's tip position comes from: the tip tracker as a source of
its own, beside the encoders.

The paper's robot carries an electromagnetic tracker on its tip. Where that tracker is
plugged in differs between labs: into the motor-controller board (the board then sends
the tip in every Telemetry frame and announces CAP_TRACKER), into the lab PC (an NDI
Aurora on USB: the host reads it itself), or nowhere at all (encoder-error trials need
no tip; the tip is then estimated from the encoders). So ``SerialRobot`` asks a
``TipTracker`` for the latest tip sample and does not care which kind it holds:

* ``board``: the tip from the board's Telemetry (``BoardTracker``, fed by the backend).
* ``none``: no tracker (``NoTracker``): every sample is invalid and the servo step uses
  the model's tip at the estimated configuration (forward kinematics); nothing is
  monitored, so nothing aborts for a tracker that is not there.
* ``sim``: a tracker simulated on the host (``SimTracker``), for tests: forward
  kinematics of the estimated configuration plus seeded Gaussian noise, at its own rate
  and with its own sample times.
* ``ndi``: an NDI tracker on the host through scikit-surgerynditracker
  (``NdiTracker``), polled on a thread of its own; the library is imported only when
  this kind starts.

Every sample is ``TipSample(t, tip, valid)``: ``t`` on the host's ``time.perf_counter``
clock (when the sample was taken, or for the board when the frame carrying it arrived),
``tip`` in the robot's base frame in metres, ``valid`` whether it may be used.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..errors import BackendFault, InvalidParameter
from ..geometry import Geometry
from ..kinematics import tip_position

__all__ = [
    "TRACKER_KINDS",
    "TIP_SOURCES",
    "TipSample",
    "TipTracker",
    "BoardTracker",
    "NoTracker",
    "SimTracker",
    "NdiTracker",
    "make_tracker",
    "load_tracker_config",
    "NDI_INSTALL",
]

TRACKER_KINDS = ("board", "none", "sim", "ndi")
"""The ``--tracker`` choices (vgc_cli/choices.py mirrors them)."""

TIP_SOURCES = {"board": "board", "none": "estimated", "sim": "sim", "ndi": "ndi"}
"""What the recording's backend description says the tip is (``tip_source``): measured
by the board's tracker, estimated from the encoders, simulated on the host, or measured
by an NDI tracker on the host."""

NDI_INSTALL = "pip install scikit-surgerynditracker"

_CONFIG_KEYS = {
    "sim": ("rate_hz", "noise_m", "seed"),
    "ndi": ("settings", "tool", "base_from_tracker", "tip_offset_m", "poll_s"),
}
"""What a --tracker-config file may hold, per tracker kind."""

Clock = Callable[[], float]


class TipSample(NamedTuple):
    """One tip sample: host time (s, ``time.perf_counter``), tip (m, base frame), valid."""

    t: float
    tip: np.ndarray
    valid: bool


_INVALID = TipSample(math.nan, np.zeros(3), False)


class TipTracker:
    """What ``SerialRobot`` needs of a tip tracker. ``start()`` before the first
    ``latest()`` (it may take seconds: it runs before the board's session opens, so the
    board's watchdog never waits for it; calling it again is harmless); ``close()``
    when the robot is done with it."""

    kind = ""
    """One of TRACKER_KINDS."""
    monitored = True
    """Whether invalid samples for longer than ``SerialLimits.tracker_invalid_s`` stop
    a trial. False only for ``none``: the host must never abort for a tracker that is
    not there."""

    @property
    def tip_source(self) -> str:
        return TIP_SOURCES[self.kind]

    def start(self) -> None:
        """Get ready to give samples."""

    def latest(self) -> TipSample:
        """The newest sample (raises BackendFault if the tracker itself failed)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the device; ``start()`` may be called again afterwards."""

    def describe(self) -> dict[str, object]:
        """For the recording's backend description and the API's robot view."""
        return {"kind": self.kind, "tip_source": self.tip_source}


class BoardTracker(TipTracker):
    """The tracker on the board: its sample rides in every Telemetry frame, which the
    backend hands over with ``update`` as it arrives."""

    kind = "board"

    def __init__(self) -> None:
        self._sample = _INVALID

    def update(self, tip_m: Sequence[float], valid: bool, received_t: float) -> None:
        """The tip of one Telemetry frame (``valid``: its ST_TRACKER_VALID bit)."""
        if valid:
            self._sample = TipSample(received_t, np.array(tip_m, dtype=float), True)
        else:
            self._sample = TipSample(received_t, self._sample.tip, False)

    def latest(self) -> TipSample:
        return self._sample


class NoTracker(TipTracker):
    """No tracker: every sample is invalid, so the servo step uses the tip of the model
    at the estimated configuration, and nothing is monitored."""

    kind = "none"
    monitored = False

    def latest(self) -> TipSample:
        return _INVALID


class SimTracker(TipTracker):
    """A tracker simulated on the host, for tests of the host-tracker path without
    hardware: forward kinematics of ``config()`` (the backend's latest configuration
    estimate) plus Gaussian noise of ``noise_m`` per axis, sampled at ``rate_hz`` on the
    host's clock. Sampling happens lazily in ``latest()``, on the caller's thread: no
    thread of its own, so a trial's samples depend on the seed and the clock only.

    The noise generator is seeded once, at construction: consecutive trials of one
    backend (a server's) get different noise, and the sequence is reproducible from
    the process's start."""

    kind = "sim"

    def __init__(self, geometry: Geometry, config: Callable[[], np.ndarray], *,
                 rate_hz: float = 100.0, noise_m: float = 1e-4, seed: int = 0,
                 clock: Clock = time.perf_counter) -> None:  # fmt: skip
        if not isinstance(rate_hz, int | float) or not 1.0 <= rate_hz <= 10_000.0:
            raise InvalidParameter("rate_hz", rate_hz, "a tracker rate from 1 to 10000 Hz")
        if not isinstance(noise_m, int | float) or not 0.0 <= noise_m <= 0.01:
            raise InvalidParameter("noise_m", noise_m, "a noise sigma from 0 to 0.01 m")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise InvalidParameter("seed", seed, "an integer")
        self.geometry = geometry
        self.rate_hz = float(rate_hz)
        self.noise_m = float(noise_m)
        self.seed = seed
        self._config = config
        self._clock = clock
        self._rng = np.random.default_rng(seed)
        self._next = -math.inf
        self._sample = _INVALID

    def start(self) -> None:
        self._next = -math.inf  # the first call of a trial samples at once

    def latest(self) -> TipSample:
        now = self._clock()
        if now >= self._next:
            tip = tip_position(self.geometry, self._config())
            noisy = tip + self._rng.normal(0.0, self.noise_m, 3)
            self._sample = TipSample(now, noisy, True)
            period = 1.0 / self.rate_hz
            # On the rate's grid; after a stall the grid restarts rather than catch up.
            self._next = self._next + period if now - self._next < period else now + period
        return self._sample

    def describe(self) -> dict[str, object]:
        return {**super().describe(), "rate_hz": self.rate_hz, "noise_m": self.noise_m,
                "seed": self.seed}  # fmt: skip


def _ndi_tracker_class() -> Callable[[dict[str, Any]], Any]:
    """scikit-surgerynditracker's ``NDITracker``, imported only when asked for."""
    try:
        module = importlib.import_module("sksurgerynditracker.nditracker")
    except ImportError as err:
        raise BackendFault(
            f"--tracker ndi needs scikit-surgerynditracker, which is not installed "
            f"({err}): {NDI_INSTALL}"
        ) from None
    return module.NDITracker


class NdiTracker(TipTracker):
    """An NDI tracker (Aurora, Polaris, Vega) on the host, through scikit-surgerynditracker.

    ``NDITracker(settings)`` connects (probing serial ports can take seconds);
    ``start_tracking()``; then a thread of its own calls ``get_frame()``, waiting
    ``poll_s`` between calls (each is a round trip to the device; 5 ms keeps a sample's
    age within a frame period plus a few ms without flooding its link), and keeps the newest sample of tool number ``tool`` (its position in the
    frame's lists). A frame is ``(port_handles, timestamps, frame_numbers, tracking,
    quality)``, ``tracking`` holding one 4x4 tool-to-tracker matrix per tool in
    millimetres, all NaN (and quality NaN) when the tool is not seen. The tip is the
    matrix's origin plus ``tip_offset_m`` (in the tool's frame), converted to metres and
    mapped into the robot's base frame by ``base_from_tracker`` (a 4x4 rigid transform
    in metres: the registration of the tracker to the robot, identity by default).

    A sample's time is the host's clock when its frame number was first seen: polling
    faster than the tracker measures (40 Hz for an Aurora) returns the same frame again,
    which is not a new sample. ``factory`` replaces ``NDITracker`` (tests give a fake:
    there is no tracker hardware here).
    """

    kind = "ndi"

    def __init__(self, settings: Mapping[str, Any] | None = None, *, tool: int = 0,
                 base_from_tracker: Sequence[Sequence[float]] | None = None,
                 tip_offset_m: Sequence[float] = (0.0, 0.0, 0.0), poll_s: float = 0.005,
                 factory: Callable[[dict[str, Any]], Any] | None = None,
                 clock: Clock = time.perf_counter) -> None:  # fmt: skip
        if settings is not None and not isinstance(settings, Mapping):
            raise InvalidParameter("settings", settings, "scikit-surgerynditracker's settings "
                                   'as a JSON object, e.g. {"tracker type": "aurora"}')  # fmt: skip
        settings = dict(settings) if settings is not None else {"tracker type": "aurora"}
        if settings.get("use quaternions"):
            raise InvalidParameter("settings", {"use quaternions": True},
                                   "4x4 matrices (leave 'use quaternions' unset)")  # fmt: skip
        if isinstance(tool, bool) or not isinstance(tool, int) or tool < 0:
            raise InvalidParameter("tool", tool, "the tool's index in the frame, 0 or more")
        transform = np.eye(4) if base_from_tracker is None else np.array(base_from_tracker, float)
        if transform.shape != (4, 4) or not np.all(np.isfinite(transform)):
            raise InvalidParameter("base_from_tracker", base_from_tracker, "a 4x4 matrix in m")
        offset = np.array(tip_offset_m, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise InvalidParameter("tip_offset_m", tip_offset_m, "[x, y, z] in m")
        if not isinstance(poll_s, int | float) or not 0.0 < poll_s <= 0.1:
            raise InvalidParameter("poll_s", poll_s, "a polling period above 0 and at most 0.1 s")
        self.settings = settings
        self.tool = tool
        self.base_from_tracker = transform
        self.tip_offset_m = offset
        self.poll_s = float(poll_s)
        self._factory = factory
        self._clock = clock
        self._device: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._sample = _INVALID
        self._frame: object = None
        self._error: str | None = None
        self.frames = 0
        """New frames seen since start (for the description and tests)."""

    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        factory = self._factory or _ndi_tracker_class()
        try:
            device = factory(dict(self.settings))
            device.start_tracking()
        except Exception as err:  # the library raises IOError, KeyError, ValueError, ...
            raise BackendFault(f"the NDI tracker did not start ({type(err).__name__}: {err}): "
                               "is it connected and switched on, and are its settings "
                               "right (--tracker-config)?") from None  # fmt: skip
        self._device = device
        self._error = None
        self._frame = None
        self._sample = _INVALID
        self._stop.clear()
        self._thread = threading.Thread(target=self._poll, name="vgc-ndi-tracker", daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        device = self._device
        while not self._stop.is_set():
            try:
                frame = device.get_frame()
                self._take(frame)
            except Exception as err:  # noqa: BLE001 - reported by latest(), never lost
                self._error = f"{type(err).__name__}: {err}"
                return
            self._stop.wait(self.poll_s)

    def _take(self, frame: Sequence[Sequence[Any]]) -> None:
        """Keep tool ``tool`` of one get_frame() answer, if it is a new frame."""
        _handles, _stamps, numbers, tracking, quality = frame
        now = self._clock()
        if self.tool >= len(tracking):
            with self._lock:
                self._sample = TipSample(now, self._sample.tip, False)
            return
        number = numbers[self.tool]
        if number == self._frame and self._sample.valid:
            return  # the same measurement again: not a new sample
        self._frame = number
        self.frames += 1
        matrix = np.asarray(tracking[self.tool], dtype=float)
        q = quality[self.tool]
        if (matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)) or q is None
                or not math.isfinite(float(q))):  # fmt: skip
            with self._lock:
                self._sample = TipSample(now, self._sample.tip, False)
            return
        tip_tracker_m = matrix[:3, 3] / 1000.0 + matrix[:3, :3] @ self.tip_offset_m
        tip = self.base_from_tracker[:3, :3] @ tip_tracker_m + self.base_from_tracker[:3, 3]
        with self._lock:
            self._sample = TipSample(now, tip, True)

    def latest(self) -> TipSample:
        if self._error is not None:
            raise BackendFault(f"the NDI tracker failed: {self._error}")
        with self._lock:
            return self._sample

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self._thread = None
        device, self._device = self._device, None
        if device is not None:
            with contextlib.suppress(Exception):
                device.stop_tracking()
            with contextlib.suppress(Exception):
                device.close()

    def describe(self) -> dict[str, object]:
        return {**super().describe(), "settings": self.settings, "tool": self.tool,
                "base_from_tracker": self.base_from_tracker.tolist(),
                "tip_offset_m": self.tip_offset_m.tolist(), "frames": self.frames}  # fmt: skip


def load_tracker_config(path: str | Path | None, kind: str) -> dict[str, Any]:
    """The options of a ``--tracker-config`` JSON file for tracker ``kind`` ({} for no
    file); InvalidParameter naming the file and what is allowed otherwise."""
    if kind not in TRACKER_KINDS:
        raise InvalidParameter("tracker", kind, " or ".join(TRACKER_KINDS))
    if path is None:
        return {}
    allowed = _CONFIG_KEYS.get(kind)
    if allowed is None:
        raise InvalidParameter("tracker_config", str(path),
                               "a file only with --tracker sim or ndi")  # fmt: skip
    try:
        options = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise InvalidParameter("tracker_config", str(path),
                               f"a readable file ({err.strerror or err})") from None  # fmt: skip
    except ValueError as err:
        raise InvalidParameter("tracker_config", str(path), f"a JSON object ({err})") from None
    if not isinstance(options, dict):
        raise InvalidParameter("tracker_config", str(path), "a JSON object")
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise InvalidParameter("tracker_config", unknown,
                               f"for --tracker {kind} only the keys {', '.join(allowed)}")  # fmt: skip
    return options


def make_tracker(kind: str, geometry: Geometry, config: Callable[[], np.ndarray],
                 options: Mapping[str, Any] | None = None) -> TipTracker:  # fmt: skip
    """The tracker ``kind`` (TRACKER_KINDS) with ``options`` (from load_tracker_config);
    ``config`` gives the backend's latest configuration estimate (the sim tracker's
    truth). Nothing is opened here: ``start()`` does that."""
    options = dict(options or {})
    if kind not in TRACKER_KINDS:
        raise InvalidParameter("tracker", kind, " or ".join(TRACKER_KINDS))
    if kind in ("board", "none") and options:
        raise InvalidParameter("tracker_config", sorted(options),
                               "no options with --tracker board or none")  # fmt: skip
    if kind == "board":
        return BoardTracker()
    if kind == "none":
        return NoTracker()
    try:
        if kind == "sim":
            return SimTracker(geometry, config, **options)
        return NdiTracker(**options)
    except TypeError as err:  # a value of the wrong kind for a keyword
        raise InvalidParameter("tracker_config", options, f"valid options ({err})") from None
