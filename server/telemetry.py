"""Live telemetry: control-loop samples decimated for any number of WebSocket viewers.

The hub is a loop subscriber. On the loop's thread it only picks the rows of a block
that fall on its 100 Hz grid and hands them to the event loop with one
``call_soon_threadsafe``; everything else happens on the event loop. Each viewer has
its own rate and a small queue; a viewer whose queue fills (a slow client) is dropped,
so no viewer can slow the control loop.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field

from vgc_core.backends.base import SampleBlock

__all__ = ["TelemetryHub", "Viewer", "FRAME_RATE_HZ"]

FRAME_RATE_HZ = 100.0
"""The hub's own grid: no viewer can ask for more."""
QUEUE_FRAMES = 64


def _frames(block: SampleBlock, stride: int) -> list[dict[str, object]]:
    out = []
    for i in range(len(block)):
        if (block.first + i) % stride:
            continue
        s, s_osc = float(block.S[i]), float(block.S_osc[i])
        err = block.x_actual[i] - block.x_desired[i]
        out.append({
            "type": "sample",
            "t": float(block.t[i]),
            "x_desired": block.x_desired[i].tolist(),
            "x_actual": block.x_actual[i].tolist(),
            "error_m": float(math.sqrt(float(err @ err))),
            "config": block.config[i].tolist(),
            "lambda_norm": float(block.lambda_norm[i]),
            "kp": float(block.kp[i]),
            "kd": float(block.kd[i]),
            "S": None if math.isnan(s) else s,
            "S_osc": None if math.isnan(s_osc) else s_osc,
        })  # fmt: skip
    return out


@dataclass(eq=False)
class Viewer:
    """One WebSocket client: its rate and its queue of messages to send."""

    rate_hz: float
    queue: asyncio.Queue = field(default_factory=lambda: asyncio.Queue(QUEUE_FRAMES))
    last_t: float = -math.inf
    dropped: asyncio.Event = field(default_factory=asyncio.Event)
    """Set when the hub gave up on this viewer (its queue was full)."""


class TelemetryHub:
    """Fans samples and status changes out to the registered viewers."""

    def __init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._viewers: set[Viewer] = set()
        self._stride = 10
        self.dropped_total = 0
        """Viewers dropped for being too slow since the server started."""
        self.status: dict[str, object] = {"type": "status", "trial": None}

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        """Attach to the server's event loop (done in the app's lifespan)."""
        self._loop = loop

    def set_rate(self, control_rate_hz: float) -> None:
        self._stride = max(1, int(round(control_rate_hz / FRAME_RATE_HZ)))

    # -- called on the control loop's thread ---------------------------------------
    def __call__(self, block: SampleBlock) -> None:
        if self._loop is None or not self._viewers:
            return
        frames = _frames(block, self._stride)
        if frames:
            self._loop.call_soon_threadsafe(self._dispatch, frames)

    def publish_status(self, trial: dict[str, object] | None) -> None:
        """A trial changed state (from any thread)."""
        self.status = {"type": "status", "trial": trial}
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._dispatch, [self.status])

    # -- on the event loop -----------------------------------------------------
    def add(self, rate_hz: float) -> Viewer:
        viewer = Viewer(rate_hz=min(rate_hz, FRAME_RATE_HZ))
        viewer.queue.put_nowait(self.status)
        self._viewers.add(viewer)
        return viewer

    def remove(self, viewer: Viewer) -> None:
        self._viewers.discard(viewer)

    @property
    def viewer_count(self) -> int:
        return len(self._viewers)

    def _dispatch(self, frames: list[dict[str, object]]) -> None:
        for viewer in list(self._viewers):
            for frame in frames:
                if frame["type"] == "sample":
                    t = frame["t"]
                    assert isinstance(t, float)  # _frames writes float(block.t[i])
                    if t < viewer.last_t:  # a new trial started
                        viewer.last_t = -math.inf
                    if t - viewer.last_t < 1.0 / viewer.rate_hz - 1e-9:
                        continue
                    viewer.last_t = t
                try:
                    viewer.queue.put_nowait(frame)
                except asyncio.QueueFull:
                    viewer.dropped.set()  # its sender closes the socket
                    self.dropped_total += 1
                    self._viewers.discard(viewer)
                    break
