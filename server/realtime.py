"""Real-time scheduling for the robot process's control-loop thread (Linux).

Only the threads whose lateness matters run at a raised priority: the control loop and
the command thread that receives an emergency stop. Everything else in the robot
process (planning, the recorder's writer, the sender of blocks to the web process) runs
at normal priority, so the loop preempts it. Measured (docs/performance.md): with the
whole process at SCHED_FIFO, the recorder's writer thread, inheriting the policy,
could hold the CPU and the interpreter lock for tens of ms (a 105 ms stall in one 10 s
trial); with it at normal priority the loop's worst case stays under a millisecond.

On Linux scheduling policy and nice value belong to each thread: every call here
changes only the calling thread. SCHED_FIFO needs root, CAP_SYS_NICE or an
RLIMIT_RTPRIO of at least ``FIFO_PRIORITY`` (docker/compose.yaml sets it); without,
a nice value of ``NICE`` is tried, then nothing. ``VGC_ROBOT_PRIORITY`` = auto
(default), fifo, nice or off chooses.
"""

from __future__ import annotations

import contextlib
import os

__all__ = ["Scheduling", "FIFO_PRIORITY", "NICE", "WEB_NICE", "name_process", "die_with_parent",
           "raise_web_process"]  # fmt: skip

FIFO_PRIORITY = 10
NICE = -10
BACKGROUND_FIFO_PRIORITY = 5
BACKGROUND_NICE = -5
MODES = ("auto", "fifo", "nice", "off")
WEB_NICE = -5
"""The web process's priority when permitted: its event loop carries the emergency stop."""


def raise_web_process() -> str:
    """Run the calling thread (the web process's main thread, before the event loop and
    its threads start: they inherit it) at nice ``WEB_NICE`` when the OS allows, so a
    machine busy with ordinary work (a browser, a script polling the API, the load
    clients of bench/bench_estop.py) does not delay the emergency stop's handler. Below
    the robot process's loop (SCHED_FIFO or nice -10); the worker pool sets its own
    nice 10. ``VGC_WEB_PRIORITY=off`` leaves it ordinary. Returns what was obtained."""
    if os.environ.get("VGC_WEB_PRIORITY", "auto") == "off":
        return "normal"
    try:
        os.setpriority(os.PRIO_PROCESS, 0, WEB_NICE)
    except OSError:
        return "normal"
    return f"nice {WEB_NICE}"


def name_process(name: str) -> None:
    """Name the calling process (``ps``, ``top``, /proc/PID/comm; at most 15 bytes), so
    that an operator and the tests can tell the robot process from the workers."""
    with contextlib.suppress(Exception):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(15, name.encode()[:15], 0, 0, 0)  # PR_SET_NAME


def die_with_parent() -> None:
    """Have the kernel kill the calling process when its parent ends (PR_SET_PDEATHSIG),
    however the parent ends: a worker must never outlive the server that started it."""
    with contextlib.suppress(Exception):
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() == 1:  # the parent ended before the call
            os._exit(0)


class Scheduling:
    """What the OS grants this process, and how to apply it to the calling thread."""

    def __init__(self, mode: str | None = None) -> None:
        mode = mode or os.environ.get("VGC_ROBOT_PRIORITY", "auto")
        if mode not in MODES:
            mode = "auto"
        self.kind = "normal"
        if mode in ("auto", "fifo") and self._try_fifo():
            self.kind = "fifo"
        elif mode != "off" and self._try_nice():
            self.kind = "nice"
        self.normal()  # probed on the calling thread; it raises itself when it needs to

    @property
    def description(self) -> str:
        """'SCHED_FIFO 10', 'nice -10' or 'normal' (reported by /api/robot)."""
        return {"fifo": f"SCHED_FIFO {FIFO_PRIORITY}", "nice": f"nice {NICE}"}.get(
            self.kind, "normal"
        )

    def raised(self) -> None:
        """Run the calling thread at the granted priority (the loop, the commands)."""
        if self.kind == "fifo":
            self._try_fifo()
        elif self.kind == "nice":
            self._try_nice()

    def background(self) -> None:
        """Run the calling thread below the loop but above everything outside the
        robot process (the recorder's writer, the sender of blocks). Were they ordinary
        threads, another process could preempt one while it holds the interpreter lock,
        and the loop would wait for the lock behind that process: priority inversion."""
        if self.kind == "fifo":
            self._try_fifo(BACKGROUND_FIFO_PRIORITY)
        elif self.kind == "nice":
            self._try_nice(BACKGROUND_NICE)

    def normal(self) -> None:
        """Run the calling thread as an ordinary one."""
        self.normal_thread()

    @staticmethod
    def normal_thread() -> None:
        """Run the calling thread as an ordinary one: SCHED_OTHER, nice 0 (lowering is
        always permitted; a thread created by a raised one inherits its priority)."""
        with contextlib.suppress(OSError, AttributeError):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, 0, 0)

    @staticmethod
    def _try_fifo(priority: int = FIFO_PRIORITY) -> bool:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            return True
        except (OSError, AttributeError):
            return False

    @staticmethod
    def _try_nice(nice: int = NICE) -> bool:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
            return True
        except OSError:
            return False
