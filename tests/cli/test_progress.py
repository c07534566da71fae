"""`vgc run` draws a progress bar when stderr is a terminal (a real pseudo-terminal)."""

from __future__ import annotations

import os
import pty
import subprocess
import sys


def test_progress_bar_on_a_terminal_and_not_in_a_pipe():
    controller, terminal = pty.openpty()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "vgc_cli", "run", "--path", "circle", "--duration", "2",
             "--json"],
            stdout=subprocess.PIPE, stderr=terminal, timeout=300,
        )  # fmt: skip
        os.close(terminal)
        terminal = -1
        chunks = []
        while True:
            try:
                data = os.read(controller, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(controller)
        if terminal >= 0:
            os.close(terminal)
    drawn = b"".join(chunks).decode(errors="replace")
    assert proc.returncode == 0
    assert "100.0%" in drawn and "t = 2.0 / 2.0 s" in drawn and "[####" in drawn
    assert proc.stdout.count(b"\n") == 1  # stdout keeps exactly the JSON line
    piped = subprocess.run(
        [sys.executable, "-m", "vgc_cli", "run", "--path", "circle", "--duration", "1"],
        capture_output=True, timeout=300,
    )  # fmt: skip
    assert b"%" not in piped.stderr  # no bar when stderr is not a terminal
