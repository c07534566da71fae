"""The telemetry hub on its own: decimation and the queue-full drop, without a network."""

from __future__ import annotations

import asyncio

import numpy as np

from server.telemetry import QUEUE_FRAMES, TelemetryHub
from vgc_core.backends.base import SampleBlock


def _block(first: int, n: int, dt: float = 1e-3) -> SampleBlock:
    block = SampleBlock.empty(first, n)
    block.t[:] = (first + np.arange(n)) * dt
    return block


def test_a_viewer_whose_queue_fills_is_dropped_and_the_others_keep_receiving():
    async def scenario() -> tuple[int, int, bool, bool, int]:
        hub = TelemetryHub()
        hub.bind(asyncio.get_running_loop())
        hub.set_rate(1000.0)
        stuck, live = hub.add(100.0), hub.add(100.0)
        received = 0
        for k in range(0, 2000, 10):  # 2 s of 1 kHz blocks, as the loop's thread hands them
            hub(_block(k, 10))
            await asyncio.sleep(0)  # the event loop runs the dispatch
            while not live.queue.empty():
                live.queue.get_nowait()
                received += 1
        return received, hub.dropped_total, stuck.dropped.is_set(), live.dropped.is_set(), \
            hub.viewer_count  # fmt: skip

    received, dropped, stuck_dropped, live_dropped, count = asyncio.run(scenario())
    assert stuck_dropped and not live_dropped
    assert dropped == 1 and count == 1
    # The live viewer got the status message and every 100 Hz sample: 200 over 2 s.
    assert received == 1 + 200
    assert QUEUE_FRAMES < 200  # the stuck one was dropped before the end, not at it
