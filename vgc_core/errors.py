"""Domain errors of the core. The server maps each class to a stable HTTP error body.

Every message names the bad value and says what is allowed, so a user reading it in a
terminal or a browser knows what to change.
"""

from __future__ import annotations

__all__ = [
    "VgcError",
    "InvalidParameter",
    "UnreachablePath",
    "BackendFault",
    "RecordingError",
    "NotARecording",
    "RecordingWriteError",
    "UnknownRecording",
    "excerpt",
]

EXCERPT_CHARS = 80
"""How much of a bad value a message shows: enough to find it, never the whole input
(a rejected list of 20,000 waypoints must not come back as a 2 MB error)."""


def excerpt(value: object, limit: int = EXCERPT_CHARS) -> str:
    """``repr(value)``, cut to ``limit`` characters with its length said when cut."""
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text):,} characters)"


class VgcError(Exception):
    """Base class of every error raised on purpose by vgc_core."""

    code = "vgc_error"

    def __reduce__(self) -> tuple:
        # Subclasses take their fields, not a message, in __init__: rebuild from the
        # message and the fields, so that an error crosses a process boundary intact
        # (the server's robot process raises them in the web process).
        return (_rebuild, (type(self), self.args, self.__dict__))


def _rebuild(cls: type[VgcError], args: tuple, state: dict) -> VgcError:
    err = cls.__new__(cls)
    Exception.__init__(err, *args)
    err.__dict__.update(state)
    return err


class InvalidParameter(VgcError, ValueError):
    """A parameter is outside its allowed range or of the wrong kind."""

    code = "invalid_parameter"

    def __init__(self, name: str, value: object, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"{name} = {excerpt(value)} is not allowed: expected {allowed}.")


class UnreachablePath(VgcError, ValueError):
    """A desired path cannot be followed; raised before anything moves.

    ``index`` and ``time_s`` locate the first bad sample of the path, ``point_m`` is
    the desired tip position there, and ``reason`` says why it is refused.
    """

    code = "unreachable_path"

    def __init__(self, index: int, time_s: float, point_m: tuple[float, float, float], reason: str):
        self.index = index
        self.time_s = time_s
        self.point_m = point_m
        self.reason = reason
        x, y, z = point_m
        super().__init__(
            f"path refused at sample {index} (t = {time_s:.3f} s, point "
            f"[{x:.4f}, {y:.4f}, {z:.4f}] m): {reason}"
        )


class BackendFault(VgcError, RuntimeError):
    """The robot backend failed during a trial; the outputs were zeroed."""

    code = "backend_fault"


class RecordingError(VgcError):
    """A recording cannot be written or read."""

    code = "recording_error"


class NotARecording(RecordingError, ValueError):
    """The file is not an MCAP file, not a vgc-lab recording, or of a newer format."""

    code = "not_a_recording"


class UnknownRecording(RecordingError, LookupError):
    """No recording of that name exists in the recordings folder (or the name is unsafe)."""

    code = "unknown_recording"


class RecordingWriteError(RecordingError, OSError):
    """Writing a recording failed: before motion (the trial is refused) or during it
    (the trial is stopped safely and the file keeps everything written so far)."""

    code = "recording_write_error"
