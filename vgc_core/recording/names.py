"""Recording file names: unique, readable, and never outside the recordings folder.

The recordings folder is treated as hostile input: anyone who can write there (another
program, a copied-in file, a link) must not be able to crash a reader, make it block,
or make the server open or describe a file elsewhere. So an entry of the folder is
looked at with ``lstat`` and opened with ``O_NOFOLLOW | O_NONBLOCK``: a symbolic link
is never followed, not even to another recording of the folder (its target can change
between any check and the open, and one recording would be listed under two names);
a link put in place of a file between the check and the open is refused by the open
itself; and a named pipe neither blocks the open nor is read.

Messages name the recording by its file name only: the server passes them to clients,
which must not learn where the server keeps its files.
"""

from __future__ import annotations

import errno
import os
import re
import stat
import time
from pathlib import Path
from typing import BinaryIO

from ..errors import NotARecording, RecordingWriteError, UnknownRecording

__all__ = [
    "create_recording_file",
    "resolve_recording",
    "open_recording_file",
    "display_name",
    "NAME_PATTERN",
]

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,200}\.mcap$")
"""What a recording's file name may look like (no separators, no leading dot)."""


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9-]+", "-", text).strip("-")[:40] or "trial"


def _why(err: OSError) -> str:
    """The reason of an OSError without the file name it carries (often a full path)."""
    return err.strerror or type(err).__name__


def display_name(name: str) -> str:
    """``name`` as text that is always valid UTF-8 (undecodable bytes as \\xNN), so that
    a listing can show any file name without breaking JSON."""
    return os.fsencode(name).decode("utf-8", "backslashreplace")


def create_recording_file(folder: Path, path_kind: str, controller: str):
    """Create and open a new, empty recording file exclusively; return (path, file).

    The name is ``YYYYmmdd-HHMMSS_<path>_<controller>.mcap`` with ``-2``, ``-3``, ...
    added on a collision; the file is created with O_EXCL, so two trials never share
    one. Raises RecordingWriteError with a sentence when the folder cannot be used.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RecordingWriteError(f"cannot create the recordings folder: {_why(err)}") from err
    if not folder.is_dir():
        raise RecordingWriteError("the recordings folder is not a folder")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = f"{stamp}_{_slug(path_kind)}_{_slug(controller)}"
    for n in range(1, 1000):
        name = f"{base}.mcap" if n == 1 else f"{base}-{n}.mcap"
        path = folder / name
        try:
            return path, open(path, "xb")  # noqa: SIM115 - the recorder owns and closes it
        except FileExistsError:
            continue
        except OSError as err:
            raise RecordingWriteError(
                f"cannot write a recording in the recordings folder: {_why(err)}"
            ) from err
    raise RecordingWriteError(f"too many recordings named {base}* in the recordings folder")


def _link_refused(name: str) -> UnknownRecording:
    return UnknownRecording(
        f"recording {name!r} is a symbolic link: links in the recordings folder are not "
        "followed (copy the file in instead)"
    )


def _check_kind(mode: int, name: str) -> None:
    """Refuse what is not a regular file (links are refused before this)."""
    if stat.S_ISDIR(mode):
        raise NotARecording(f"{name} is a folder, not a recording file")
    if not stat.S_ISREG(mode):
        raise NotARecording(f"{name} is not a regular file (a pipe, socket or device?)")


def resolve_recording(folder: Path, name: str) -> Path:
    """The path of recording ``name`` inside ``folder``; refuses names that could reach
    outside it (separators, '..', absolute paths), links, and what is not a file.

    UnknownRecording (404) for a bad name, a link or a missing file; NotARecording
    (422) for a folder or a pipe of that name.
    """
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise UnknownRecording(
            f"recording name {name!r} is not allowed: expected a file name like "
            "20261212-101500_circle_vg.mcap (letters, digits, '.', '_', '-', ending .mcap)"
        )
    path = Path(folder).resolve() / name
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        raise UnknownRecording(f"no recording named {name!r}") from None
    except OSError as err:
        raise NotARecording(f"cannot look at {name}: {_why(err)}") from None
    if stat.S_ISLNK(mode):
        raise _link_refused(name)
    _check_kind(mode, name)
    return path


def _open_fd(path: Path, name: str, follow: bool) -> int:
    flags = os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | (0 if follow else os.O_NOFOLLOW)
    try:
        return os.open(path, flags)
    except FileNotFoundError:
        if follow:  # a path a person typed: say it plainly
            raise NotARecording(f"cannot open {name}: no such file") from None
        raise UnknownRecording(f"no recording named {name!r}") from None
    except OSError as err:
        if err.errno == errno.ELOOP and not follow:
            raise _link_refused(name) from None
        raise NotARecording(f"cannot open {name}: {_why(err)}") from None


def open_recording_file(
    path: Path, name: str | None = None, *, follow: bool = False
) -> tuple[BinaryIO, os.stat_result]:
    """Open ``path`` for reading; return the file and its ``fstat``.

    With ``follow=False`` (an entry of the recordings folder) a link is refused by the
    open itself, so nothing swapped in after a check is ever followed. The file is
    opened without blocking (a named pipe would otherwise wait for a writer) and then
    checked on the descriptor: what was opened is what is read, whatever the name
    points at by then. ``name`` is what messages call the file (default: its name).
    """
    name = name or Path(path).name
    fd = _open_fd(Path(path), name, follow)
    try:
        st = os.fstat(fd)
        _check_kind(st.st_mode, name)
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb"), st
    except BaseException:
        os.close(fd)
        raise
