"""The compiled kernels' cache folder is keyed on the source of every kernel module
(numba checks only the defining file, and our kernels inline across modules)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

from numba.core import config

import vgc_core
from vgc_core import kernel_cache

PACKAGE = Path(vgc_core.__file__).parent


def test_numba_caches_in_the_folder_of_these_kernel_sources():
    assert str(kernel_cache.kernel_cache_dir()) == config.CACHE_DIR
    assert Path(config.CACHE_DIR).name == f"vgc_core-{kernel_cache.kernel_digest()}"


def test_every_module_that_uses_numba_is_in_the_digest():
    uses = {str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
            if re.search(r"^\s*(from numba|import numba)", p.read_text(), re.M)}  # fmt: skip
    assert uses <= set(kernel_cache.KERNEL_MODULES), uses - set(kernel_cache.KERNEL_MODULES)


def test_a_change_to_an_inlined_module_changes_the_folder(tmp_path):
    """The bug this prevents: editing dynamics.py alone left the simulator's cached
    closed-loop kernel (which inlines it) on the old physics."""
    copy = tmp_path / "vgc_core"
    for name in kernel_cache.KERNEL_MODULES:
        (copy / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(PACKAGE / name, copy / name)
    before = kernel_cache.kernel_digest(copy)
    assert before == kernel_cache.kernel_digest()
    dyn = copy / "dynamics.py"
    dyn.write_text(dyn.read_text() + "\n# one more line\n")
    assert kernel_cache.kernel_digest(copy) != before


def test_the_folder_follows_numba_cache_dir_and_xdg(tmp_path):
    digest = kernel_cache.kernel_digest()
    got = kernel_cache.kernel_cache_dir({"NUMBA_CACHE_DIR": str(tmp_path / "n")})
    assert got == tmp_path / "n" / f"vgc_core-{digest}"
    got = kernel_cache.kernel_cache_dir({"XDG_CACHE_HOME": str(tmp_path / "x")})
    assert got == tmp_path / "x" / "vgc-lab" / "numba" / f"vgc_core-{digest}"


def test_a_fresh_process_uses_it_too(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", "import vgc_core; from numba.core import config; "
         "print(config.CACHE_DIR)"],
        capture_output=True, text=True, timeout=120, check=True,
        env={"PATH": "/usr/bin:/bin", "NUMBA_CACHE_DIR": str(tmp_path),
             "PYTHONPATH": str(PACKAGE.parent)},
    )  # fmt: skip
    assert out.stdout.strip() == str(tmp_path / f"vgc_core-{kernel_cache.kernel_digest()}")


def test_the_same_sources_elsewhere_load_the_cached_kernels_and_compile_none(tmp_path):
    """A fresh clone or an installed wheel holds the same sources at another path: it
    must load what this checkout compiled (before, it compiled everything again: 60-100
    s on two cores, and `vgc serve` of a fresh install gave up waiting)."""
    from vgc_core import Geometry, velocity_sensitivity

    velocity_sensitivity(Geometry(), [0.0, 0.0, 0.0, 0.0], "x")  # compiled (or loaded) here
    copy = tmp_path / "elsewhere"
    shutil.copytree(PACKAGE, copy / "vgc_core", ignore=shutil.ignore_patterns("__pycache__"))
    code = (
        "import vgc_core, numpy as np; from vgc_core import Geometry, velocity_sensitivity;"
        "velocity_sensitivity(Geometry(), np.zeros(4), 'x'); print(vgc_core.__file__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300,
                         env={**__import__("os").environ, "PYTHONPATH": str(copy),
                              "NUMBA_DEBUG_CACHE": "1"})  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip().splitlines()[-1]).is_relative_to(copy)
    assert "data loaded" in out.stdout and "data saved" not in out.stdout, out.stdout[-2000:]
    assert str(copy) not in "".join(re.findall(r"loaded from '([^']+)'", out.stdout))
