"""Fixtures of the training tests: the hand-made box dataset of ``box_graspnet.py``."""

from __future__ import annotations

import pytest
import torch
from box_graspnet import write_box_dataset


@pytest.fixture(scope="session")
def box_dataset(tmp_path_factory):
    """Written once per session (its graspness cache fills in on first use); do not modify."""
    return write_box_dataset(tmp_path_factory.mktemp("box_graspnet"), frames=2)


TEST_THREADS = 1
"""torch CPU threads in these tests: on a machine shared with other jobs, 2 threads stall each other."""


@pytest.fixture(autouse=True, scope="session")
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(TEST_THREADS)
    yield
    torch.set_num_threads(before)


@pytest.fixture(autouse=True)
def _seed_torch():
    torch.manual_seed(0)
