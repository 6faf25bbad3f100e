"""Fixtures of the server tests: a tiny model checkpoint and its predictor (no collision filter: an
untrained model's widths are arbitrary, so every grasp would collide; as in tests/product)."""

from __future__ import annotations

import pytest

pytest.importorskip("fastapi", reason="edgegrasp[serve] (fastapi) not installed")
pytest.importorskip("httpx", reason="fastapi's TestClient needs httpx")

from edgegrasp.models.checkpoint import save_checkpoint  # noqa: E402
from edgegrasp.predict.config import PredictorConfig  # noqa: E402
from edgegrasp.predict.predictor import GraspPredictor  # noqa: E402
from helpers.models import fallback_model  # noqa: E402


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "edgegrasp_tiny_untrained.pt"
    save_checkpoint(path, fallback_model())
    return path


@pytest.fixture(scope="session")
def tiny_predictor(tiny_checkpoint) -> GraspPredictor:
    return GraspPredictor.from_checkpoint(tiny_checkpoint, config=PredictorConfig(collision_thresh=None))
