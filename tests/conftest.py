"""Fixtures of every test folder: one torch thread, a seeded torch, and the real RealSense frame."""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers.paths import realsense_example_dir, realsense_example_missing

TEST_THREADS = 1
"""torch CPU threads in the tests: on a machine shared with other jobs, 2 threads stall each other."""


@pytest.fixture(autouse=True, scope="session")
def _one_thread():
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(TEST_THREADS)
    yield
    torch.set_num_threads(before)


@pytest.fixture(autouse=True)
def _seed_torch():
    import torch

    torch.manual_seed(0)


@pytest.fixture(scope="session")
def realsense_example() -> Path:
    """The real RealSense frame's folder (``color.png``, ``depth.png``, ``meta.mat``,
    ``workspace_mask.png``); the test skips where it is absent."""
    reason = realsense_example_missing()
    if reason:
        pytest.skip(reason)
    return realsense_example_dir()
