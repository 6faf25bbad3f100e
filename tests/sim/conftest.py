"""A one-view ``tiny`` synthetic dataset for the simulator's tests, generated once per session."""

from __future__ import annotations

import pytest

from edgegrasp.cli.main import main

TINY_ARGS = ("--preset", "tiny", "--views", "1", "--points-per-object", "32", "--quiet")
"""Smaller than the synth tests' dataset: one view per scene and 32 label points per object."""


@pytest.fixture(scope="session")
def sim_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("simgrasp") / "tiny"
    assert main(["synth", str(root), *TINY_ARGS]) == 0
    return root
