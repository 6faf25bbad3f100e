"""Fixtures of the model tests (helpers live in ``model_fixtures.py``)."""

from __future__ import annotations

import pytest
import torch
from model_fixtures import box_frame

from edgegrasp.data.frame import RGBDFrame


@pytest.fixture()
def frame() -> RGBDFrame:
    return box_frame()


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
