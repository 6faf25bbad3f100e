"""``input.image_channels = rgb_geometry``: the depth-derived channels, the widened ViT, the mirror."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.models.build import create_model
from edgegrasp.models.config import InputConfig
from edgegrasp.models.inputs import NORMAL_X_CHANNEL, collate_inputs, geometry_image, prepare_frame
from edgegrasp.train.augment import apply_transform

W, H = 256, 128
K = CameraIntrinsics(fx=200.0, fy=200.0, cx=127.5, cy=63.5, width=W, height=H)
CFG = InputConfig(num_points=2000, image_height=64, image_width=128, image_channels="rgb_geometry")


def _frame(tilt: float = 0.0) -> RGBDFrame:
    """A plane z = 0.5 + tilt·x (camera frame, m) with a 4 cm box and a hole in the top-left corner."""
    v, u = np.indices((H, W), dtype=np.float64)
    # plane z = z0 + tilt * x with x = (u - cx) z / fx  →  z = z0 / (1 - tilt (u - cx) / fx)
    depth = 0.5 / (1.0 - tilt * (u - K.cx) / K.fx)
    depth[40:80, 100:160] -= 0.04
    depth[:16, :32] = 0.0
    rgb = np.full((H, W, 3), 100, np.uint8)
    return RGBDFrame(rgb=rgb, depth=depth.astype(np.float32), intrinsics=K)


def test_flat_plane_normal_faces_camera_and_relative_depth():
    g = geometry_image(_frame().depth, K, CFG)
    assert g.shape == (4, 64, 128)
    # table away from the box and the hole: normal (0, 0, -1), relative depth (0.5 - median) / 0.1
    np.testing.assert_allclose(g[:3, 50, 20], [0.0, 0.0, -1.0], atol=1e-5)
    np.testing.assert_allclose(g[3, 50, 20], 0.0, atol=1e-5)  # the table is the median depth
    # box top: 4 cm nearer → -0.4; hole: all zero
    np.testing.assert_allclose(g[3, 30, 65], -0.04 / CFG.depth_channel_scale, atol=1e-5)
    assert np.all(g[:, :6, :14] == 0)


def test_tilted_plane_normal_matches_hand_computed():
    tilt = 0.5  # z = 0.5 + 0.5 x  →  normal ∝ (0.5, 0, -1), facing the camera
    g = geometry_image(_frame(tilt).depth, K, CFG)
    expected = np.array([0.5, 0.0, -1.0]) / np.linalg.norm([0.5, 0.0, -1.0])
    np.testing.assert_allclose(g[:3, 55, 110], expected, atol=2e-3)


def test_rgb_frames_unchanged_by_the_default():
    frame = _frame()
    rgb_cfg = InputConfig(num_points=2000, image_height=64, image_width=128)
    a = prepare_frame(frame, rgb_cfg, np.random.default_rng(0))
    b = prepare_frame(frame, CFG, np.random.default_rng(0))
    assert a.image.shape == (3, 64, 128) and b.image.shape == (7, 64, 128)
    np.testing.assert_array_equal(a.image, b.image[:3])
    np.testing.assert_array_equal(a.points, b.points)


def test_widened_vit_computes_what_the_rgb_one_did_until_trained():
    torch.manual_seed(0)
    rgb_model = create_model("edgegrasp_tiny").eval()
    geo_model = create_model("edgegrasp_tiny", ["input.image_channels=rgb_geometry"]).eval()
    import tempfile
    from pathlib import Path

    from edgegrasp.models.checkpoint import save_checkpoint
    from edgegrasp.train.warm_start import warm_start

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rgb.pt"
        save_checkpoint(path, rgb_model)
        extended = warm_start(geo_model, path)
    assert extended == ["image_encoder.vit.embeddings.patch_embeddings.projection.weight"]
    frame = _frame()
    rgb_in = collate_inputs([prepare_frame(frame, rgb_model.cfg.input, np.random.default_rng(1))])
    geo_in = collate_inputs([prepare_frame(frame, geo_model.cfg.input, np.random.default_rng(1))])
    assert geo_in.image.shape[1] == 7
    with torch.no_grad():
        a, _ = rgb_model(rgb_in)
        b, _ = geo_model(geo_in)
    torch.testing.assert_close(a.graspable_logits, b.graspable_logits)
    torch.testing.assert_close(a.graspness, b.graspness)
    # and the geometric channels do reach the network once their weights are not zero
    with torch.no_grad():
        geo_model.image_encoder.vit.embeddings.patch_embeddings.projection.weight[:, 3:] += 0.5
        c, _ = geo_model(geo_in)
    assert not torch.allclose(b.graspable_logits, c.graspable_logits)


def test_warm_start_rejects_another_architecture(tmp_path):
    from edgegrasp.errors import InputError
    from edgegrasp.models.checkpoint import save_checkpoint
    from edgegrasp.train.warm_start import warm_start

    save_checkpoint(tmp_path / "gsnet.pt", create_model("gsnet_tiny"))
    with pytest.raises(InputError, match="do not fit"):
        warm_start(create_model("edgegrasp_tiny"), tmp_path / "gsnet.pt")
    with pytest.raises(InputError, match="not found"):
        warm_start(create_model("edgegrasp_tiny"), tmp_path / "missing.pt")


def test_mirror_negates_the_normal_x_channel():
    from edgegrasp.train.augment import MIRROR_X

    prepared = prepare_frame(_frame(0.5), CFG, np.random.default_rng(0))

    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Labels:
        def rotated(self, linear):
            return self

    @dataclass(frozen=True)
    class Sample:  # the parts of a TrainSample that apply_transform touches
        inputs: object
        graspable_mask: np.ndarray
        grasp_labels: Labels

    sample = Sample(prepared, np.zeros((64, 128), bool), Labels())
    out = apply_transform(sample, MIRROR_X, mirrored=True)
    img, mirrored = prepared.image, out.inputs.image
    np.testing.assert_array_equal(mirrored[:3], img[:3, :, ::-1])
    np.testing.assert_array_equal(mirrored[NORMAL_X_CHANNEL], -img[NORMAL_X_CHANNEL, :, ::-1])
    np.testing.assert_array_equal(mirrored[NORMAL_X_CHANNEL + 1 :], img[NORMAL_X_CHANNEL + 1 :, :, ::-1])
    # the mirrored image's normals are those of the mirrored plane z = 0.5 − 0.5 x
    mirrored_plane = geometry_image(_frame(-0.5).depth, K, CFG)
    np.testing.assert_allclose(mirrored[3:6, 55, 17], mirrored_plane[:3, 55, 17], atol=2e-3)


def test_plane_channel_is_the_height_above_the_table_by_hand():
    """rgb_geometry_plane on the box frame: the table (0.60 m, facing the camera) is the dominant plane,
    so the table reads 0 and the box top (0.55 m) 0.05 m / depth_channel_scale; the first 4 channels
    are those of rgb_geometry."""
    from dataclasses import replace

    from edgegrasp.models.inputs import geometry_image
    from edgegrasp.models.registry import model_config
    from helpers.box_frames import box_frame

    cfg = replace(model_config("edgegrasp_tiny").input, image_channels="rgb_geometry_plane")
    frame = box_frame()
    g = geometry_image(frame.depth, frame.intrinsics, cfg)
    assert g.shape == (5, cfg.image_height, cfg.image_width)
    four = geometry_image(frame.depth, frame.intrinsics, replace(cfg, image_channels="rgb_geometry"))
    np.testing.assert_array_equal(g[:4], four)
    h = g[4] * cfg.depth_channel_scale
    assert abs(float(h[2, 2])) < 1e-6  # a table corner
    centre = h[cfg.image_height // 2, cfg.image_width // 2]  # on the box top
    assert abs(float(centre) - 0.05) < 1e-5
