"""An empty table gets no grasps (the workspace is one plane); a table with objects is predicted as before.

The threshold (``PredictorConfig.empty_scene_fraction``, docs/predict.md) is checked here on the frames it
was chosen on: planes at several tilts and noise levels, and the demo sample's cluttered frame with all
its objects or with each object alone.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from product_helpers import SMALL_H, SMALL_W, TABLE_MM

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.geometry.support_plane import fit_dominant_plane
from edgegrasp.predict.config import EMPTY_SCENE_FRACTION, EMPTY_SCENE_HEIGHT, PredictorConfig
from edgegrasp.predict.demo import DEMO_CAMERA, demo_sample_root

NOISE_AT_1M = (0.0, 0.0025, 0.01)
"""Axial noise σ at 1 m, m (σ ∝ z²): none, a D435's ~2.5 mm, and 4× that."""


def plane_depth(k, tilt_deg: float, distance: float) -> np.ndarray:
    """(H, W) depth of a plane ``distance`` m in front of the camera, tilted about the camera x axis."""
    v, u = np.indices((k.height, k.width), dtype=np.float64)
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)
    a = np.deg2rad(tilt_deg)
    normal = np.array([0.0, np.sin(a), -np.cos(a)])
    return distance / -(rays @ normal)  # t with n·(t ray) = -distance


def noisy(depth: np.ndarray, sigma_at_1m: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = depth + rng.normal(0.0, 1.0, depth.shape) * sigma_at_1m * depth**2
    return np.round(np.clip(d, 0, None) * 1000.0) / 1000.0  # millimetre quantisation, like a uint16 PNG


def test_plane_fit_by_hand(small_frame):
    points = np.array([[x, y, 0.5 + 0.1 * x] for x in np.linspace(-0.2, 0.2, 9) for y in (-0.1, 0.0, 0.1)])
    plane = fit_dominant_plane(points)
    np.testing.assert_allclose(plane.distance(points), 0.0, atol=1e-9)
    np.testing.assert_allclose(abs(plane.normal @ np.array([-0.1, 0.0, 1.0]) / np.hypot(0.1, 1.0)), 1.0)


@pytest.mark.parametrize("tilt", [0.0, 30.0])
@pytest.mark.parametrize("sigma", NOISE_AT_1M)
def test_empty_table_gets_no_grasps_and_a_message(predictor, small_frame, caplog, tilt, sigma):
    depth = noisy(plane_depth(small_frame.intrinsics, tilt, TABLE_MM / 1000.0), sigma, seed=int(tilt))
    with caplog.at_level(logging.WARNING, logger="edgegrasp.predict.predictor"):
        grasps = predictor.predict(small_frame.rgb, depth, small_frame.intrinsics, depth_scale=1)
    assert len(grasps) == 0
    assert "no object in the workspace" in caplog.text


def test_a_box_on_the_table_is_not_empty(predictor, small_frame, caplog):
    with caplog.at_level(logging.WARNING, logger="edgegrasp.predict.predictor"):
        frame = predictor.make_frame(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics)
        predictor.predict_frame(frame)
    assert "no object in the workspace" not in caplog.text


def test_the_check_can_be_turned_off(predictor, small_frame, caplog, tmp_path, model_under_test, capsys):
    flat = np.full((SMALL_H, SMALL_W), TABLE_MM, np.uint16)
    off = predictor.with_config(empty_scene_fraction=None)
    with caplog.at_level(logging.WARNING, logger="edgegrasp.predict.predictor"):
        off.predict(small_frame.rgb, flat, small_frame.intrinsics)
    assert "no object in the workspace" not in caplog.text
    with pytest.raises(Exception, match="empty_scene_fraction"):
        PredictorConfig(empty_scene_fraction=1.5)
    from PIL import Image

    rgb, depth, k = tmp_path / "c.png", tmp_path / "d.png", tmp_path / "K.json"
    Image.fromarray(small_frame.rgb).save(rgb)
    Image.fromarray(flat).save(depth)
    small_frame.intrinsics.to_json(k)
    argv = ["predict", "--rgb", str(rgb), "--depth", str(depth), "--intrinsics", str(k),
            *model_under_test.cli_args(), "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    assert "no grasps" in capsys.readouterr().out
    assert main([*argv, "--no-empty-check"]) == 0


def test_calibration_frames_of_the_demo_sample():
    """The statistic on the sample's frame: cluttered, each object alone, a 1 cm domino alone, and the bare
    table under noise."""
    from edgegrasp.geometry.support_plane import off_plane_share_image

    ds = GraspNetDataset(demo_sample_root(), DEMO_CAMERA)
    (scene,) = ds.scenes_on_disk()
    ann = ds.ann_ids(scene)[0]
    frame, mask = ds.frame(scene, ann), ds.workspace_mask(scene, ann)
    k = frame.intrinsics
    cam_to_table = ds.cam0_wrt_table(scene) @ ds.camera_pose(scene, ann)
    v, u = np.indices(frame.shape, dtype=np.float64)
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)

    def plane_at(height):  # depth of the plane z = height (m) of the table frame
        return (height - cam_to_table[2, 3]) / (rays @ cam_to_table[2, :3])

    def share(depth):
        return off_plane_share_image(depth, mask, k.fx, k.fy, k.cx, k.cy, EMPTY_SCENE_HEIGHT)

    table = plane_at(0.0)
    assert share(frame.depth) > 10 * EMPTY_SCENE_FRACTION
    label = frame.label
    for obj in np.unique(label[label > 0]):
        alone = np.where((label == 0) | (label == obj), frame.depth, table)
        assert share(alone) > 10 * EMPTY_SCENE_FRACTION, obj
    # a domino lying flat (4 × 8 cm, 1 cm high) in the middle of the workspace: 2.7–3.0 % of its pixels
    world = (rays * table[..., None]) @ cam_to_table[:3, :3].T + cam_to_table[:3, 3]
    rows, cols = np.nonzero(mask)
    middle = world[int(rows.mean()), int(cols.mean())]
    domino = (np.abs(world[..., 0] - middle[0]) < 0.02) & (np.abs(world[..., 1] - middle[1]) < 0.04)
    for seed, sigma in enumerate(NOISE_AT_1M):
        assert share(noisy(np.where(domino, plane_at(0.01), table), sigma, seed)) > 10 * EMPTY_SCENE_FRACTION
        assert share(noisy(table, sigma, seed)) < EMPTY_SCENE_FRACTION / 2
