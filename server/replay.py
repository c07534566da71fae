"""Replaying recordings in the 3-D scene: one trial, or two on one shared timeline.

A ``Replay`` holds, per recording, its signals decimated to ``REPLAY_RATE_HZ`` (enough
for a trail, plots and a 10 ms frame step, and small: a 30-minute trial is 180,000
rows) and keeps the file open to read the arm's configuration at the current time
through the MCAP index, so opening and scrubbing cost the same for any length of
recording. Time is time since each trial's start (never absolute time); the shorter
trial holds its last frame. The scene's render thread calls ``tick`` once per frame and
draws ``frame(i)`` for each track; requests change ``t``, ``playing`` and ``speed``.

Recordings are hostile input: what is drawn is held at the last finite value where a
signal is NaN or infinite (an aborted trial can record such values, a crafted file any),
and a recorded configuration that is not four finite angles keeps the last pose, so a
bad file can neither stop the render thread nor put NaN into the scene.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vgc_core import InvalidParameter
from vgc_core.recording import TOPIC_STATE, Recording, trial_series

__all__ = ["Replay", "ReplayTrack", "ReplayFrame", "REPLAY_RATE_HZ", "FRAME_S", "SPEED_RANGE"]

REPLAY_RATE_HZ = 100.0
FRAME_S = 1.0 / REPLAY_RATE_HZ
"""One frame of "step frame by frame"."""
SPEED_RANGE = (0.1, 10.0)


@dataclass(frozen=True)
class ReplayFrame:
    """What one recorded trial looked like at one time."""

    t: float
    config: np.ndarray
    target: np.ndarray
    tip: np.ndarray
    trail: np.ndarray
    """The tip's path from the start up to t (at most ``trail_points`` points)."""
    lambda_norm: float
    kp: float
    kd: float
    S: float
    error_m: float


@dataclass(eq=False)
class ReplayTrack:
    """One recording, ready to be drawn at any time."""

    name: str
    controller: str
    path_kind: str
    status: str
    duration_s: float
    rate_hz: float
    signals: dict[str, np.ndarray]
    """t, x_desired, x_actual, error, lambda_norm, kp, kd at REPLAY_RATE_HZ; t_S, S."""
    recording: Recording = field(repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _cached: tuple[int, np.ndarray] | None = field(default=None, repr=False)

    @classmethod
    def load(cls, source: Path | Recording) -> ReplayTrack:
        """A track of ``source``: a Recording (kept open, closed with the track) or the
        path of a file to open."""
        rec = source if isinstance(source, Recording) else Recording.open(source)
        try:
            stats, series = trial_series(rec)
        except Exception:
            rec.close()
            raise
        stride = max(1, int(round(rec.rate_hz / REPLAY_RATE_HZ)))
        keys = ("t", "x_desired", "x_actual", "error", "lambda_norm", "kp", "kd")
        rows = np.arange(0, len(series["t"]), stride)
        if rows.size and rows[-1] != len(series["t"]) - 1:
            rows = np.append(rows, len(series["t"]) - 1)  # the last step, where the trial ended
        signals = {k: _held_finite(series[k][rows]) for k in keys}
        signals["t_S"], signals["S"] = series["t_S"], series["S"]
        return cls(name=rec.name, controller=stats.controller, path_kind=stats.path_kind,
                   status=stats.status, duration_s=stats.duration_s, rate_hz=rec.rate_hz,
                   signals=signals, recording=rec)  # fmt: skip

    def index(self, t: float) -> int:
        """The last decimated row at or before t (the first row before the start)."""
        i = int(np.searchsorted(self.signals["t"], t + 1e-9, side="right")) - 1
        return min(max(i, 0), len(self.signals["t"]) - 1)

    def config_at(self, i: int) -> np.ndarray:
        """The arm's configuration at row i, read through the recording's index."""
        with self._lock:
            if self._cached is not None and self._cached[0] == i:
                return self._cached[1]
            t = float(self.signals["t"][i])
            half = 0.5 / self.rate_hz
            config = None
            for _t, msg in self.recording.messages(TOPIC_STATE, t - half, t + half):
                config = _pose(msg.get("config"))
                break
            if config is None:  # a gap in a damaged file: keep the last known pose
                config = self._cached[1] if self._cached is not None else np.zeros(4)
            self._cached = (i, config)
            return config

    def frame(self, t: float, trail_points: int) -> ReplayFrame:
        s = self.signals
        i = self.index(t)
        stride = max(1, int(math.ceil(len(s["t"]) / trail_points)))
        trail = np.vstack([s["x_actual"][: i + 1 : stride], s["x_actual"][i : i + 1]])
        j = int(np.searchsorted(s["t_S"], s["t"][i] + 1e-9, side="right")) - 1
        S = float(s["S"][j]) if j >= 0 else math.nan
        return ReplayFrame(
            t=float(s["t"][i]), config=self.config_at(i), target=s["x_desired"][i],
            tip=s["x_actual"][i], trail=trail, lambda_norm=float(s["lambda_norm"][i]),
            kp=float(s["kp"][i]), kd=float(s["kd"][i]), S=S, error_m=float(s["error"][i]),
        )  # fmt: skip

    def history(self, t: float, window_s: float, points: int) -> np.ndarray:
        """Rows (t, |Λ|, kp, kd) of the last window_s seconds up to t, at most ``points``."""
        s = self.signals
        i = self.index(t)
        j = int(np.searchsorted(s["t"], s["t"][i] - window_s, side="left"))
        stride = max(1, int(math.ceil((i + 1 - j) / points)))
        rows = slice(j, i + 1, stride)
        return np.column_stack([s["t"][rows], s["lambda_norm"][rows], s["kp"][rows],
                                s["kd"][rows]])  # fmt: skip

    def describe(self) -> dict[str, object]:
        return {"name": self.name, "controller": self.controller, "path_kind": self.path_kind,
                "status": self.status, "duration_s": self.duration_s}  # fmt: skip

    def close(self) -> None:
        self.recording.close()


def _held_finite(values: np.ndarray) -> np.ndarray:
    """``values`` (rows) with each row that holds a NaN or infinity replaced by the last
    finite row before it (by zeros before the first)."""
    v = np.array(values, dtype=float)
    bad = ~np.isfinite(v) if v.ndim == 1 else ~np.isfinite(v).all(axis=1)
    if not bad.any():
        return np.ascontiguousarray(v)
    good_rows = np.where(~bad, np.arange(len(v)), -1)
    last_good = np.maximum.accumulate(good_rows)
    held = np.where((last_good >= 0).reshape(-1, *([1] * (v.ndim - 1))), v[last_good], 0.0)
    return np.ascontiguousarray(held)


def _pose(config: object) -> np.ndarray | None:
    """Four finite angles, or None (then the last pose is kept)."""
    try:
        pose = np.asarray(config, dtype=float)
    except (TypeError, ValueError):
        return None
    return pose if pose.shape == (4,) and np.isfinite(pose).all() else None


class Replay:
    """One or two tracks on one timeline, with play/pause, speed and scrubbing."""

    def __init__(self, sources: Sequence[Path | Recording]) -> None:
        """Tracks of one or two recordings (open Recordings or paths). On an error every
        recording given or opened is closed."""
        self.tracks: list[ReplayTrack] = []
        try:
            if not 1 <= len(sources) <= 2:
                raise InvalidParameter("recordings", len(sources), "one or two recording names")
            for source in sources:
                self.tracks.append(ReplayTrack.load(source))
        except Exception:
            self.close()
            for source in sources:
                if isinstance(source, Recording):
                    source.close()
            raise
        self.duration_s = max(track.duration_s for track in self.tracks)
        self._lock = threading.Lock()
        self._t = 0.0
        self.playing = False
        self.speed = 1.0
        self.version = 0
        """Bumped on every change, so the scene redraws only when something moved."""

    @property
    def t(self) -> float:
        return self._t

    def update(self, t: float | None = None, playing: bool | None = None,
               speed: float | None = None) -> None:  # fmt: skip
        """Scrub to t, play or pause, change speed (values checked here, not by the caller)."""
        if t is not None and not (math.isfinite(t) and 0.0 <= t <= self.duration_s):
            raise InvalidParameter("t", t, f"a time from 0 to {self.duration_s:g} s")
        lo, hi = SPEED_RANGE
        if speed is not None and not (math.isfinite(speed) and lo <= speed <= hi):
            raise InvalidParameter("speed", speed, f"a speed from {lo:g}x to {hi:g}x")
        with self._lock:
            if t is not None:
                self._t = float(t)
            if speed is not None:
                self.speed = float(speed)
            if playing is not None:
                if playing and self._t >= self.duration_s:
                    self._t = 0.0  # play at the end starts again from the beginning
                self.playing = bool(playing)
            self.version += 1

    def tick(self, wall_s: float) -> None:
        """Advance the timeline by wall_s seconds of wall clock (when playing)."""
        with self._lock:
            if not self.playing:
                return
            self._t = min(self._t + wall_s * self.speed, self.duration_s)
            if self._t >= self.duration_s:
                self.playing = False
            self.version += 1

    def state(self) -> dict[str, object]:
        return {"active": True, "t": self._t, "duration_s": self.duration_s,
                "playing": self.playing, "speed": self.speed, "frame_s": FRAME_S,
                "tracks": [track.describe() for track in self.tracks]}  # fmt: skip

    def close(self) -> None:
        for track in self.tracks:
            track.close()
