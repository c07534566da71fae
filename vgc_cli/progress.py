"""A one-line progress bar on stderr, shown only when stderr is a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from vgc_core.backends.base import SampleBlock


class ProgressBar:
    """Subscriber that redraws ``[#####     ] 52%  t = 5.2 / 10.0 s`` at most 10 times a second."""

    def __init__(self, total_steps: int, dt: float, stream: TextIO | None = None) -> None:
        self.total = max(1, total_steps)
        self.dt = dt
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self._last = 0.0

    def __call__(self, block: SampleBlock) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        done = block.first + len(block)
        if now - self._last < 0.1 and done < self.total:
            return
        self._last = now
        frac = done / self.total
        bar = "#" * int(30 * frac)
        self.stream.write(
            f"\r[{bar:<30}] {frac * 100:5.1f}%  "
            f"t = {done * self.dt:.1f} / {self.total * self.dt:.1f} s"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
