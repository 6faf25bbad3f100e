"""Fixtures of the product tests: the real RealSense frame, a model checkpoint, a small hand-made frame."""

from __future__ import annotations

import numpy as np
import pytest
from product_helpers import (
    BOX_COLS,
    BOX_ROWS,
    BOX_TOP_MM,
    SMALL_H,
    SMALL_K,
    SMALL_W,
    TABLE_MM,
    ModelUnderTest,
    RealFrame,
    SmallFrame,
)

from edgegrasp.models.checkpoint import save_checkpoint
from edgegrasp.predict.checkpoint import default_checkpoint_path
from edgegrasp.predict.predictor import GraspPredictor
from helpers.models import fallback_model


@pytest.fixture(scope="session")
def real_frame(realsense_example) -> RealFrame:
    root = realsense_example
    return RealFrame(root / "color.png", root / "depth.png", root / "meta.mat", root / "workspace_mask.png")


@pytest.fixture(scope="session")
def model_under_test(tmp_path_factory) -> ModelUnderTest:
    shipped = default_checkpoint_path()
    if shipped.is_file():
        return ModelUnderTest(shipped, trained=True)
    path = tmp_path_factory.mktemp("ckpt") / "edgegrasp_tiny_untrained.pt"
    save_checkpoint(path, fallback_model())
    return ModelUnderTest(path, trained=False)


@pytest.fixture(scope="session")
def predictor(model_under_test) -> GraspPredictor:
    return model_under_test.predictor()


@pytest.fixture(scope="session")
def demo_frame():
    """The demo sample's cluttered frame (with its label image) inside its workspace mask."""
    from edgegrasp.data.graspnet import GraspNetDataset
    from edgegrasp.predict.demo import DEMO_CAMERA, demo_sample_root

    ds = GraspNetDataset(demo_sample_root(), DEMO_CAMERA)
    (scene,) = ds.scenes_on_disk()
    ann = ds.ann_ids(scene)[0]
    return ds.frame(scene, ann).with_mask(ds.workspace_mask(scene, ann))


@pytest.fixture()
def small_frame() -> SmallFrame:
    rgb = np.full((SMALL_H, SMALL_W, 3), 120, np.uint8)
    depth = np.full((SMALL_H, SMALL_W), TABLE_MM, np.uint16)
    depth[BOX_ROWS, BOX_COLS] = BOX_TOP_MM
    rgb[BOX_ROWS, BOX_COLS] = (200, 40, 30)
    return SmallFrame(rgb, depth, SMALL_K)
