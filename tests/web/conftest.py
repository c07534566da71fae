"""The dashboard in Debian's chromium against a real `vgc serve`."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def _compiled_before_any_server(compiled_kernels) -> None:
    """The servers here must be healthy within 60 s: fill the compile cache first."""
