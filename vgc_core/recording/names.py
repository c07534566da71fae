"""Recording file names: unique, readable, and never outside the recordings folder."""

from __future__ import annotations

import re
import time
from pathlib import Path

from ..errors import RecordingWriteError, UnknownRecording

__all__ = ["create_recording_file", "resolve_recording", "NAME_PATTERN"]

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,200}\.mcap$")
"""What a recording's file name may look like (no separators, no leading dot)."""


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9-]+", "-", text).strip("-")[:40] or "trial"


def create_recording_file(folder: Path, path_kind: str, controller: str):
    """Create and open a new, empty recording file exclusively; return (path, file).

    The name is ``YYYYmmdd-HHMMSS_<path>_<controller>.mcap`` with ``-2``, ``-3``, ...
    added on a collision; the file is created with O_EXCL, so two trials never share
    one. Raises RecordingWriteError with a sentence when the folder cannot be used.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RecordingWriteError(
            f"cannot create the recordings folder {folder}: {err.strerror or err}"
        ) from err
    if not folder.is_dir():
        raise RecordingWriteError(f"the recordings folder {folder} is not a folder")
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
                f"cannot write a recording in {folder}: {err.strerror or err}"
            ) from err
    raise RecordingWriteError(f"too many recordings named {base}* in {folder}")


def resolve_recording(folder: Path, name: str) -> Path:
    """The path of recording ``name`` inside ``folder``; refuses anything that could
    reach outside it (separators, '..', absolute paths, links out)."""
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise UnknownRecording(
            f"recording name {name!r} is not allowed: expected a file name like "
            "20261212-101500_circle_vg.mcap (letters, digits, '.', '_', '-', ending .mcap)"
        )
    root = folder.resolve()
    path = (root / name).resolve()
    if path.parent != root:
        raise UnknownRecording(f"recording name {name!r} is not allowed: it leaves {folder}")
    if not path.is_file():
        raise UnknownRecording(f"no recording named {name!r} in {folder}")
    return path
