"""Fixtures: recorded trials made once per module, in temporary folders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vgc_core import CirclePath, Controller, Simulator, run_trial
from vgc_core.defaults import paper_gains


def record(folder: Path, kind: str = "vg", duration: float = 3.0, blocks: list | None = None):
    subs = [blocks.append] if blocks is not None else []
    return run_trial(
        Simulator(), Controller(paper_gains("circle", kind)), CirclePath(), duration_s=duration,
        recordings=folder, subscribers=subs,
    )  # fmt: skip


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(result, blocks) of a 3 s VG circle recorded into a temp folder."""
    folder = tmp_path_factory.mktemp("recordings")
    blocks: list = []
    result = record(folder, "vg", 3.0, blocks)
    return result, blocks


def concat(blocks, name: str) -> np.ndarray:
    return np.concatenate([getattr(b, name) for b in blocks])
