"""Fixtures of the model tests (helpers live in ``model_fixtures.py``; one thread and the torch seed come
from ``tests/conftest.py``)."""

from __future__ import annotations

import pytest
from model_fixtures import box_frame

from edgegrasp.data.frame import RGBDFrame


@pytest.fixture()
def frame() -> RGBDFrame:
    return box_frame()

