"""Where the compiled kernels are cached: a folder named for the source of every kernel.

Numba's on-disk cache checks only the file that defines a kernel. Our kernels inline
functions from other modules (``inline="always"`` throughout, for speed), so a change
to, say, the damping in ``dynamics.py`` left the cached closed-loop kernel of
``backends/simulator.py`` as it was: the simulator kept running the old physics until
its own file changed (seen when the damping default changed: a checkout with a warm
cache printed the old reading's numbers). Keying the cache folder on a digest of all
kernel sources makes any change to any of them compile afresh, and lets checkouts of
different versions share a machine without mixing their kernels.

The folder is ``$NUMBA_CACHE_DIR/vgc_core-<digest>`` when that variable is set (the
Docker image sets it), else ``~/.cache/vgc-lab/numba/vgc_core-<digest>``
(``$XDG_CACHE_HOME`` is honoured). ``configure`` runs when this module is imported,
which ``vgc_core/__init__.py`` does first, before any kernel is defined.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["KERNEL_MODULES", "configure", "kernel_digest", "kernel_cache_dir"]

PACKAGE = Path(__file__).resolve().parent
KERNEL_MODULES = (
    "_linalg.py", "backends/simulator.py", "controllers.py", "dynamics.py",
    "estimation.py", "fluctuation.py", "integrators.py", "kinematics.py", "planning.py",
    "sensitivity.py", "kernel_cache.py",
)  # fmt: skip
"""The files that define or inline compiled kernels (a test checks that every file of
vgc_core that uses numba is listed)."""


def kernel_digest(package: Path = PACKAGE) -> str:
    """16 hex digits of SHA-256 over the kernel modules' names and bytes."""
    h = hashlib.sha256()
    for name in KERNEL_MODULES:
        h.update(name.encode() + b"\0")
        try:
            h.update((package / name).read_bytes())
        except OSError:
            h.update(b"<missing>")
        h.update(b"\0")
    return h.hexdigest()[:16]


def kernel_cache_dir(environ: dict[str, str] | os._Environ = os.environ) -> Path:
    """The cache folder for this version of the kernels (see the module's docstring)."""
    base = environ.get("NUMBA_CACHE_DIR")
    if base:
        root = Path(base)
    else:
        xdg = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = Path(xdg) / "vgc-lab" / "numba"
    return root / f"vgc_core-{kernel_digest()}"


def configure() -> Path:
    """Point numba's cache at ``kernel_cache_dir()`` (numba reads its ``CACHE_DIR`` when
    each kernel is defined, so this must run before the kernel modules are imported)."""
    from numba.core import config

    path = kernel_cache_dir()
    config.CACHE_DIR = str(path)
    return path


configure()
