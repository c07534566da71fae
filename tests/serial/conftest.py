"""A `vgc rig` in its own process (as on the bench: the board is not in the host's
process), on a pseudo-terminal or a loopback TCP port; the rig's command log; and a
fixture that fills the compile cache before any process with a start-up deadline."""

from __future__ import annotations

import json
import select
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

# Timing limits for the tests: this 2-core machine runs the suite, the rig and the host
# at once, so the defaults (50 ms watchdog, 20 ms silence) are relaxed where a test is
# not about them (a late step on this plant, 1e4 N/V, can swing a rod past 0.5 m/s);
# tests of the watchdog and the timeout use the real values.
RELAXED = ["--watchdog-ms", "400", "--reply-timeout-ms", "150", "--rod-speed-limit", "3"]

RIG_START_S = 300.0
"""How long a rig may take to print its address: it compiles first when the cache is
empty (80 s seen on this machine under load), and loads in about a second otherwise."""


def _first_line(proc: subprocess.Popen, timeout_s: float) -> str:
    """The rig's first stdout line (its address), waited for with a deadline."""
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    if not ready:
        proc.kill()
        raise RuntimeError(f"vgc rig printed no address in {timeout_s:g} s: "
                           f"{proc.stderr.read()}")  # fmt: skip
    address = proc.stdout.readline().strip()
    if not address:
        raise RuntimeError(f"vgc rig printed no address: {proc.stderr.read()}")
    return address


@contextmanager
def rig_process(*args: str) -> Iterator[tuple[str, subprocess.Popen]]:
    proc = subprocess.Popen([sys.executable, "-m", "vgc_cli", "rig", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        yield _first_line(proc, RIG_START_S), proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


def read_command_log(path: Path) -> list[dict]:
    """The entries of a rig's --log-commands file so far (a line still being written
    is left for the next read)."""
    if not path.exists():
        return []
    lines = path.read_text().split("\n")
    return [json.loads(line) for line in lines[:-1] if line]
