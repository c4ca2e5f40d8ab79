"""Shared fixtures: everything runs on Warp's CPU device with small sizes."""

import os

import numpy as np
import pytest
import torch
import warp as wp

wp.config.quiet = True


@pytest.fixture
def rng() -> np.random.Generator:
    """Fresh random draws every run; the seed is printed (shown on failure), MONOPICK_TEST_SEED replays it."""
    seed = int(os.environ.get("MONOPICK_TEST_SEED", np.random.SeedSequence().entropy % 2**32))
    print(f"rng seed {seed} (replay with MONOPICK_TEST_SEED={seed})")
    return np.random.default_rng(seed)


@pytest.fixture(autouse=True)
def _one_intra_op_thread():
    """Small tensors: one intra-op thread is as fast and does not stall when another process holds the second core
    (OpenMP barriers then wait for a descheduled thread)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
