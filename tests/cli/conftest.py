"""Every CLI test runs in its own empty folder, so recordings land in a temp dir."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _in_tmp_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="session", autouse=True)
def _compiled_before_any_command(compiled_kernels) -> None:
    """Fill the compile cache in this process first: the first `vgc run` otherwise
    compiles every kernel inside its subprocess (108 s on a clean clone here, against
    the helpers' 180 s timeout)."""
