"""Shared fixtures: everything runs on Warp's CPU device with small sizes."""

import os

import numpy as np
import pytest
import torch
import warp as wp

wp.config.quiet = True


def fresh_seed(what: str) -> int:
    """A seed drawn fresh every run, or MONOPICK_TEST_SEED's; printed (pytest shows it on failure)."""
    seed = int(os.environ.get("MONOPICK_TEST_SEED", np.random.SeedSequence().entropy % 2**32))
    print(f"{what} seed {seed} (replay with MONOPICK_TEST_SEED={seed})")
    return seed


@pytest.fixture
def rng() -> np.random.Generator:
    """Fresh random draws every run; the seed is printed (shown on failure), MONOPICK_TEST_SEED replays it."""
    return np.random.default_rng(fresh_seed("rng"))


@pytest.fixture(scope="module")
def module_seed() -> int:
    """The same for a module-scoped fixture (which cannot use ``rng``): one seed per module."""
    return fresh_seed("module")


@pytest.fixture(autouse=True)
def _one_intra_op_thread():
    """Small tensors: one intra-op thread is as fast and does not stall when another process holds the second core
    (OpenMP barriers then wait for a descheduled thread)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
