"""RGBDFrame validation, ``read_frame`` (a user's own camera frame), and the real RealSense example frame."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
from tiny_graspnet import INTRINSICS

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.data.graspnet import read_frame
from edgegrasp.data.images import read_depth, write_depth, write_mask, write_rgb
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.geometry.camera import CameraIntrinsics, points_to_pixels
from helpers.paths import REALSENSE_FILES

H, W = INTRINSICS.height, INTRINSICS.width


def _frame_files(tmp_path, depth_mm=None, size=(H, W)):
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (*size, 3), dtype=np.uint8)
    depth = rng.integers(400, 900, size).astype(np.uint16) if depth_mm is None else depth_mm
    mask = np.zeros(size, bool)
    mask[4:10, 6:20] = True
    write_rgb(tmp_path / "c.png", rgb)
    write_depth(tmp_path / "d.png", depth)
    write_mask(tmp_path / "m.png", mask)
    return rgb, depth, mask


# ----------------------------------------------------------------------------------------- RGBDFrame


def test_frame_validation():
    rgb = np.zeros((H, W, 3), np.uint8)
    depth = np.full((H, W), 0.5)
    frame = RGBDFrame(rgb, depth, INTRINSICS, mask=np.ones((H, W), np.uint8))
    assert frame.depth.dtype == np.float32 and frame.mask.dtype == bool and frame.shape == (H, W)
    with pytest.raises(InputError, match="uint8"):
        RGBDFrame(rgb.astype(np.float32), depth, INTRINSICS)
    with pytest.raises(InputError, match="float metres"):
        RGBDFrame(rgb, (depth * 1000).astype(np.uint16), INTRINSICS)
    with pytest.raises(InputError, match="depth is"):
        RGBDFrame(rgb, depth[:, :-1], INTRINSICS)
    with pytest.raises(InputError, match="intrinsics"):
        RGBDFrame(rgb[:-1], depth[:-1], INTRINSICS)
    with pytest.raises(InputError, match="finite"):
        RGBDFrame(rgb, np.where(depth > 0, np.nan, 0.0), INTRINSICS)
    with pytest.raises(InputError, match="mask"):
        RGBDFrame(rgb, depth, INTRINSICS, mask=np.ones((H, W + 1), bool))
    with pytest.raises(InputError, match="label"):
        RGBDFrame(rgb, depth, INTRINSICS, label=np.zeros((H, W), np.float32))


def test_point_cloud_hand_computed():
    """One valid pixel (row 2, col 5) at 0.5 m: x = (5 − cx)·z/fx, y = (2 − cy)·z/fy."""
    depth = np.zeros((H, W), np.float32)
    depth[2, 5] = 0.5
    depth[3, 3] = 0.7  # outside the mask below
    mask = np.zeros((H, W), bool)
    mask[:3, :] = True
    frame = RGBDFrame(np.zeros((H, W, 3), np.uint8), depth, INTRINSICS, mask=mask)
    np.testing.assert_array_equal(frame.valid_pixels(), [[2, 5]])
    x = (5 - INTRINSICS.cx) * 0.5 / INTRINSICS.fx
    y = (2 - INTRINSICS.cy) * 0.5 / INTRINSICS.fy
    np.testing.assert_allclose(frame.point_cloud(), [[x, y, 0.5]], rtol=1e-6)
    assert frame.with_mask(None).point_cloud().shape == (2, 3)
    # the point map is back-projected once, shared with masked copies, and cannot be written through
    points = frame.point_map()
    assert frame.point_map() is points and frame.with_mask(None).point_map() is points
    np.testing.assert_allclose(points[2, 5], [x, y, 0.5], rtol=1e-6)
    with pytest.raises(ValueError, match="read-only"):
        points[0, 0] = 1.0


def test_target_by_hand():
    """A target of two pixels: the points back-projected from its valid pixel are on it, every other point
    (another pixel, off the image, behind the camera, outside the workspace) is not."""
    depth = np.full((H, W), 0.6, np.float32)
    depth[4, 9] = 0.0  # a target pixel without depth
    target = np.zeros((H, W), bool)
    target[4, 8:10] = True
    target[0, 0] = True  # outside the workspace below
    workspace = np.ones((H, W), bool)
    workspace[0, 0] = False
    frame = RGBDFrame(np.zeros((H, W, 3), np.uint8), depth, INTRINSICS, mask=workspace,
                      target=target.astype(np.uint8))
    assert frame.target.dtype == bool
    np.testing.assert_array_equal(np.argwhere(frame.target_mask()), [[4, 8]])
    k = INTRINSICS
    on = [(8 - k.cx) * 0.6 / k.fx, (4 - k.cy) * 0.6 / k.fy, 0.6]
    beside = [(7 - k.cx) * 0.6 / k.fx, (4 - k.cy) * 0.6 / k.fy, 0.6]
    far = [on[0] * 2, on[1] * 2, 1.2]  # the same ray, twice as far: the same pixel
    off_image = [(W + 5 - k.cx) * 0.6 / k.fx, 0.0, 0.6]
    behind = [on[0], on[1], -0.6]
    np.testing.assert_array_equal(frame.on_target(np.array([on, beside, far, off_image, behind])),
                                  [True, False, True, False, False])
    np.testing.assert_allclose(frame.target_cloud(), [on], rtol=1e-6)
    np.testing.assert_array_equal(frame.point_cloud().shape, (H * W - 2, 3))  # the workspace's cloud
    # the network's seeds are cloud points: each projects back onto its own pixel
    assert frame.on_target(frame.point_map()[frame.target_mask()]).all()
    assert frame.with_mask(None).target is frame.target
    assert RGBDFrame(frame.rgb, frame.depth, k).on_target(np.array([behind])).all()  # no target: any
    with pytest.raises(InputError, match="target"):
        RGBDFrame(frame.rgb, frame.depth, k, target=np.ones((H, W + 1), bool))


# ----------------------------------------------------------------------------------------- read_frame


@pytest.mark.parametrize("kind", ["json", "mat", "npy"])
def test_read_frame_intrinsics_formats(tmp_path, kind):
    rgb, depth, mask = _frame_files(tmp_path)
    if kind == "json":
        path = tmp_path / "k.json"
        INTRINSICS.to_json(path)
    elif kind == "mat":
        path = tmp_path / "meta.mat"
        scipy.io.savemat(str(path), {"intrinsic_matrix": INTRINSICS.matrix, "factor_depth": [[1000.0]]})
    else:
        path = tmp_path / "camK.npy"
        np.save(path, INTRINSICS.matrix)
    frame = read_frame(tmp_path / "c.png", tmp_path / "d.png", path, tmp_path / "m.png")
    assert frame.intrinsics == INTRINSICS  # size from the images when the file carries none
    np.testing.assert_array_equal(frame.rgb, rgb)
    np.testing.assert_array_equal(frame.depth, (depth / 1000.0).astype(np.float32))
    np.testing.assert_array_equal(frame.mask, mask)
    assert frame.label is None


def test_read_frame_depth_npy_in_metres(tmp_path):
    _frame_files(tmp_path)
    metres = np.full((H, W), 0.75, np.float32)
    np.save(tmp_path / "d.npy", metres)
    INTRINSICS.to_json(tmp_path / "k.json")
    frame = read_frame(tmp_path / "c.png", tmp_path / "d.npy", tmp_path / "k.json", depth_scale=1.0)
    np.testing.assert_array_equal(frame.depth, metres)
    assert frame.mask is None


def test_read_frame_errors(tmp_path):
    _frame_files(tmp_path)
    INTRINSICS.to_json(tmp_path / "k.json")
    c, d, k = tmp_path / "c.png", tmp_path / "d.png", tmp_path / "k.json"
    with pytest.raises(DatasetError, match="nope.png"):
        read_frame(tmp_path / "nope.png", d, k)
    with pytest.raises(DatasetError, match="nope.png"):
        read_frame(c, tmp_path / "nope.png", k)
    with pytest.raises(DatasetError, match="nope.json"):
        read_frame(c, d, tmp_path / "nope.json")
    # intrinsics for another image size
    other = CameraIntrinsics(30.0, 31.0, 15.5, 11.5, W * 2, H * 2)
    other.to_json(tmp_path / "k2.json")
    with pytest.raises(InputError, match="k2.json"):
        read_frame(c, d, tmp_path / "k2.json")
    # RGB / depth size mismatch
    write_depth(tmp_path / "small.png", np.full((H - 1, W), 500, np.uint16))
    with pytest.raises(InputError, match="small.png"):
        read_frame(c, tmp_path / "small.png", k)
    # depth in metres (0..2) where millimetres are expected
    write_depth(tmp_path / "metres.png", np.ones((H, W), np.uint16))
    with pytest.raises(InputError, match="metres"):
        read_frame(c, tmp_path / "metres.png", k)
    # an 8-bit image given as depth
    write_rgb(tmp_path / "rgb_as_depth.png", np.zeros((H, W, 3), np.uint8))
    with pytest.raises(InputError, match="16-bit"):
        read_frame(c, tmp_path / "rgb_as_depth.png", k)
    # mask of another size
    write_mask(tmp_path / "m_small.png", np.ones((H, W - 2), bool))
    with pytest.raises(InputError, match="m_small.png"):
        read_frame(c, d, k, mask_path=tmp_path / "m_small.png")
    (tmp_path / "k.txt").write_text(json.dumps({}))
    with pytest.raises(InputError, match="k.txt"):
        read_frame(c, d, tmp_path / "k.txt")


# --------------------------------------------------------------------------------- the real RealSense frame

VALID_DEPTH_FRACTION_RANGE = (0.93, 0.995)
"""Share of workspace-mask pixels with a depth reading; measured 0.9694 (513,688 of 529,920) on this frame."""


@pytest.fixture(scope="module")
def real_frame(realsense_example):
    return read_frame(*(realsense_example / name for name in REALSENSE_FILES))


def test_real_depth_png_is_uint16_millimetres(real_frame, realsense_example):
    raw = read_depth(realsense_example / "depth.png")
    assert raw.dtype == np.uint16 and raw.shape == (720, 1280)
    np.testing.assert_array_equal(real_frame.depth, (raw / 1000.0).astype(np.float32))


def test_real_frame_reads(real_frame):
    assert real_frame.rgb.shape == (720, 1280, 3) and real_frame.rgb.dtype == np.uint8
    assert real_frame.depth.dtype == np.float32 and real_frame.mask.dtype == bool
    k = real_frame.intrinsics
    assert (k.width, k.height) == (1280, 720)
    np.testing.assert_allclose([k.fx, k.fy, k.cx, k.cy], [631.55, 631.21, 638.44, 366.50], atol=0.01)


def test_real_frame_masked_point_cloud(real_frame):
    mask, depth = real_frame.mask, real_frame.depth
    fraction = float((depth[mask] > 0).mean())
    assert VALID_DEPTH_FRACTION_RANGE[0] < fraction < VALID_DEPTH_FRACTION_RANGE[1], fraction
    points = real_frame.point_cloud()
    valid = mask & (depth > 0)
    assert points.shape == (int(valid.sum()), 3) and points.dtype == np.float32
    # z range equals the masked depth range (metres)
    assert points[:, 2].min() == depth[valid].min() and points[:, 2].max() == depth[valid].max()
    assert 0.2 < points[:, 2].min() < points[:, 2].max() < 2.0  # a tabletop seen from ~0.3–1.6 m
    # every point projects back into its own pixel, inside the mask
    pixels = points_to_pixels(points, real_frame.intrinsics)
    np.testing.assert_allclose(pixels[:, ::-1], real_frame.valid_pixels(), atol=1e-3)
    # x / y extents lie within the back-projection of the mask's bounding box over the z range
    rows, cols = np.nonzero(valid)
    k = real_frame.intrinsics
    z = np.array([points[:, 2].min(), points[:, 2].max()], dtype=np.float64)
    x_corners = np.outer([cols.min() - k.cx, cols.max() - k.cx], z) / k.fx
    y_corners = np.outer([rows.min() - k.cy, rows.max() - k.cy], z) / k.fy
    tol = 1e-5
    assert x_corners.min() - tol <= points[:, 0].min() and points[:, 0].max() <= x_corners.max() + tol
    assert y_corners.min() - tol <= points[:, 1].min() and points[:, 1].max() <= y_corners.max() + tol
    # and the extremes are reached on the box's edge columns / rows
    left, right = cols == cols.min(), cols == cols.max()
    x, z_valid = points[:, 0].astype(np.float64), depth[valid]
    np.testing.assert_allclose(x[left].min(), (cols.min() - k.cx) * z_valid[left].max() / k.fx, rtol=1e-5)
    np.testing.assert_allclose(x[right].max(), (cols.max() - k.cx) * z_valid[right].max() / k.fx, rtol=1e-5)
