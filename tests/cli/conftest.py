"""Every CLI test runs in its own empty folder, so recordings land in a temp dir."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _in_tmp_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
