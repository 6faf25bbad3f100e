"""Fixtures of the model tests (helpers live in ``model_fixtures.py``)."""

from __future__ import annotations

import pytest
import torch
from model_fixtures import box_frame

from edgegrasp.data.frame import RGBDFrame


@pytest.fixture()
def frame() -> RGBDFrame:
    return box_frame()


@pytest.fixture(autouse=True)
def _seed_torch():
    torch.manual_seed(0)
