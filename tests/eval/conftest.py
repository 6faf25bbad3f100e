"""Fixtures of the evaluator tests: the box + cylinder scene of ``eval_primitives.py``."""

from __future__ import annotations

import pytest

from edgegrasp.data.graspnet import GraspNetDataset
from helpers.eval_primitives import PrimitiveScene, build_primitive_dataset


@pytest.fixture(scope="session")
def primitive_scene(tmp_path_factory) -> PrimitiveScene:
    """Written once per session (two frames); tests must not modify it."""
    return build_primitive_dataset(tmp_path_factory.mktemp("eval_primitives"))


@pytest.fixture(scope="session")
def primitive_dataset(primitive_scene) -> GraspNetDataset:
    return GraspNetDataset(primitive_scene.root)
