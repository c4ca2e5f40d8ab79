"""Shared fixtures: everything runs on Warp's CPU device with small sizes."""

import numpy as np
import pytest
import warp as wp

wp.config.quiet = True


@pytest.fixture
def rng(request) -> np.random.Generator:
    """A fresh generator per test, seeded from the test's name so failures replay."""
    return np.random.default_rng(abs(hash(request.node.nodeid)) % (2**32))
