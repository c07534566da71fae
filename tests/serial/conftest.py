"""A `vgc rig` in its own process (as on the bench: the board is not in the host's
process), on a pseudo-terminal or a loopback TCP port; the rig's command log; and a
fixture that fills the compile cache before any process with a start-up deadline."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tests.processes import end_process, first_line

# Timing limits for the tests: this 2-core machine runs the suite, the rig and the host
# at once, so the defaults (50 ms watchdog, 20 ms silence) are relaxed where a test is
# not about them (a late step on this plant, 1e4 N/V, can swing a rod past 0.5 m/s);
# tests of the watchdog and the timeout use the real values.
RELAXED = ["--watchdog-ms", "400", "--reply-timeout-ms", "150", "--rod-speed-limit", "3"]

RIG_START_S = 300.0
"""How long a rig may take to print its address: it compiles first when the cache is
empty (80 s seen on this machine under load), and loads in about a second otherwise."""


@contextmanager
def rig_process(*args: str) -> Iterator[tuple[str, subprocess.Popen]]:
    proc = subprocess.Popen([sys.executable, "-m", "vgc_cli", "rig", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        yield first_line(proc, RIG_START_S, "vgc rig printed no address"), proc
    finally:
        end_process(proc)


def read_command_log(path: Path) -> list[dict]:
    """The entries of a rig's --log-commands file so far (a line still being written
    is left for the next read)."""
    if not path.exists():
        return []
    lines = path.read_text().split("\n")
    return [json.loads(line) for line in lines[:-1] if line]
