"""Fixtures of the training tests: the hand-made box dataset of ``box_graspnet.py`` (one thread and the
torch seed come from ``tests/conftest.py``)."""

from __future__ import annotations

import pytest
from box_graspnet import write_box_dataset


@pytest.fixture(scope="session")
def box_dataset(tmp_path_factory):
    """Written once per session (its graspness cache fills in on first use); do not modify."""
    return write_box_dataset(tmp_path_factory.mktemp("box_graspnet"), frames=2)
