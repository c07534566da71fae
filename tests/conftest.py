"""Shared fixtures: the default geometry and a random generator with a fixed seed."""

from __future__ import annotations

import numpy as np
import pytest

from vgc_core import ArmDynamics, Geometry


@pytest.fixture
def geometry() -> Geometry:
    return Geometry()


@pytest.fixture
def dynamics() -> ArmDynamics:
    return ArmDynamics()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20211)


def random_configs(rng: np.random.Generator, n: int, limit: float = 0.5) -> np.ndarray:
    """n random configurations with every angle in [-limit, limit] rad."""
    return rng.uniform(-limit, limit, size=(n, 4))
