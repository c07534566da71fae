"""A `vgc rig` in its own process (as on the bench: the board is not in the host's
process), on a pseudo-terminal or a loopback TCP port."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager

# Timing limits for the tests: this 2-core machine runs the suite, the rig and the host
# at once, so the defaults (50 ms watchdog, 20 ms silence) are relaxed where a test is
# not about them (a late step on this plant, 1e4 N/V, can swing a rod past 0.5 m/s);
# tests of the watchdog and the timeout use the real values.
RELAXED = ["--watchdog-ms", "400", "--reply-timeout-ms", "150", "--rod-speed-limit", "3"]


@contextmanager
def rig_process(*args: str) -> Iterator[tuple[str, subprocess.Popen]]:
    proc = subprocess.Popen([sys.executable, "-m", "vgc_cli", "rig", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        address = proc.stdout.readline().strip()
        if not address:
            raise RuntimeError(f"vgc rig printed no address: {proc.stderr.read()}")
        yield address, proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
