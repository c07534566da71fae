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

Inside it, numba would file each kernel under a hash of its source file's *absolute*
folder, so the same sources in another place (a fresh clone, a wheel installed into a
virtual environment) compiled everything again: 60-100 s on two cores, longer than
`vgc serve` waited for its robot process, so a freshly installed wheel could not start.
``PackageCacheLocator`` files them under their place in the package instead
(``vgc_core``, ``vgc_core_backends``); numba's own stamp is a hash of the file's
content, and the folder's digest covers every kernel source, so a cached kernel is only
ever used for the very sources it was compiled from.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import config
from numba.core.caching import UserProvidedCacheLocator

__all__ = ["KERNEL_MODULES", "configure", "kernel_digest", "kernel_cache_dir",
           "PackageCacheLocator"]  # fmt: skip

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


class PackageCacheLocator(UserProvidedCacheLocator):
    """numba's locator for ``CACHE_DIR``, keyed by a kernel file's folder within the
    package rather than by its absolute path (see the module's docstring); files
    outside vgc_core are left to numba's own locators."""

    def __init__(self, py_func, py_file) -> None:
        super().__init__(py_func, py_file)
        place = Path(py_file).resolve().parent.relative_to(PACKAGE.parent)
        self._cache_path = os.path.join(config.CACHE_DIR, "_".join(place.parts))

    @classmethod
    def from_function(cls, py_func, py_file):
        if not Path(py_file).resolve().is_relative_to(PACKAGE):
            return None
        return super().from_function(py_func, py_file)


_LOCATORS = (
    "vgc_core.kernel_cache.PackageCacheLocator,UserProvidedCacheLocator,"
    "InTreeCacheLocator,UserWideCacheLocator,IPythonCacheLocator,ZipCacheLocator"
)


def configure() -> Path:
    """Point numba's cache at ``kernel_cache_dir()`` with ``PackageCacheLocator`` first
    (numba reads both when each kernel is defined, so this must run before the kernel
    modules are imported)."""
    path = kernel_cache_dir()
    config.CACHE_DIR = str(path)
    config.CACHE_LOCATOR_CLASSES = _LOCATORS
    return path


configure()
