"""Waiting in tests: on a condition, with a deadline, never a fixed sleep (a busy
machine makes any fixed sleep too short, and a quiet one makes it too long)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_until(condition: Callable[[], T], timeout_s: float, what: str) -> T:
    """Poll ``condition`` until it returns something true, and return that;
    AssertionError naming ``what`` at the deadline."""
    deadline = time.monotonic() + timeout_s
    while not (value := condition()):
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout_s:g} s")
        time.sleep(0.002)
    return value
