"""Fixtures of the data tests: the hand-made dataset of ``tiny_graspnet.py``."""

from __future__ import annotations

import pytest
from tiny_graspnet import TinyDataset, build_tiny_dataset


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> TinyDataset:
    """Written once per session; tests must not modify it (copy it first)."""
    return build_tiny_dataset(tmp_path_factory.mktemp("tiny_graspnet"))


@pytest.fixture()
def fresh_dataset(tmp_path) -> TinyDataset:
    """A private copy that a test may modify."""
    return build_tiny_dataset(tmp_path / "ds")
