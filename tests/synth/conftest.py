"""The ``tiny`` synthetic dataset, generated once per test session through the CLI."""

from __future__ import annotations

import pytest

from edgegrasp.cli.main import main


@pytest.fixture(scope="session")
def tiny_synth(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth") / "tiny"
    assert main(["synth", str(root), "--preset", "tiny", "--preview", "--quiet"]) == 0
    return root
