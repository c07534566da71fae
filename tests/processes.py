"""Subprocesses that announce an address on their first stdout line (`vgc rig`,
`vgc-board`): waiting for that line, and ending the process cleanly (pytest turns
leaked pipes into errors)."""

from __future__ import annotations

import select
import subprocess


def first_line(proc: subprocess.Popen, timeout_s: float, what: str) -> str:
    """``proc``'s first stdout line, waited for with a deadline; ``what`` names the
    process and the line in the error ("vgc rig printed no address")."""
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    if not ready:
        proc.kill()
        stderr = proc.stderr.read() if proc.stderr is not None else ""
        raise RuntimeError(f"{what} in {timeout_s:g} s: {stderr}")
    line = proc.stdout.readline().strip()
    if not line:
        stderr = proc.stderr.read() if proc.stderr is not None else ""
        raise RuntimeError(f"{what}: it exited. {stderr}")
    return line


def end_process(proc: subprocess.Popen) -> None:
    """Terminate ``proc`` (kill it if it does not go within 10 s), wait for it and close
    its pipes."""
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()
