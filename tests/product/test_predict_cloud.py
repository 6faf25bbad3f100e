"""Organized point clouds: ``GraspPredictor.predict_cloud`` and ``edgegrasp predict --cloud`` give the
grasps of the depth image the cloud was made from; the intrinsics come back from the grid (the real
RealSense frame's K within 1e-3 px); clouds that are not a camera-frame grid are refused by name."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from edgegrasp.cli.main import main
from edgegrasp.data.images import read_depth, read_mask, read_rgb, write_rgb
from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics, depth_to_metres, depth_to_points
from edgegrasp.geometry.cloud import intrinsics_from_cloud
from edgegrasp.grasp.grasp_set import GraspSet

RECOVERED_K_TOL_PX = 1e-3
GRASP_TOL = 1e-5
"""Grasps from recovered intrinsics (≈ 1e-8 px off) against those from the true ones: poses, widths, m."""
WIDTH_TIE_TOL = 1e-4
SCORE_TIE_TOL = 0.01
"""... widths within 0.1 mm and scores within this share of the best where the frame is the hand-made one:
its planes lie at whole millimetres, so some of its points sit exactly on a voxel or grouping-cylinder
boundary, and a 1e-8 px change of K moves them to the other side (measured with the v6 checkpoint: widths
off by up to 1.1e-5 m, one score of 41 by 5e-3 of the best; centres and rotations unchanged)."""


def _cloud(depth_mm: np.ndarray, k: CameraIntrinsics, invalid=0.0) -> np.ndarray:
    points = depth_to_points(depth_to_metres(depth_mm, 1000.0), k)
    points[depth_mm == 0] = invalid
    return points


def _same(a: GraspSet, b: GraspSet, atol: float = 0.0) -> None:
    assert len(a) == len(b)
    np.testing.assert_allclose(a.to_array(np.float64), b.to_array(np.float64), rtol=0, atol=atol)


def _same_up_to_ties(a: GraspSet, b: GraspSet) -> None:
    """The same grasps in any order: each of ``b``'s found in ``a`` with its centre, rotation, height and
    depth within :data:`GRASP_TOL`, its width within :data:`WIDTH_TIE_TOL` and its score within
    :data:`SCORE_TIE_TOL` of the best."""
    assert len(a) == len(b)
    got, want = a.to_array(np.float64), b.to_array(np.float64)
    score_tol = SCORE_TIE_TOL * float(np.abs(want[:, 0]).max())
    for k, row in enumerate(want):
        pose = np.abs(got[:, 2:16] - row[2:16]).max(axis=1) <= GRASP_TOL
        near = pose & (np.abs(got[:, 1] - row[1]) <= WIDTH_TIE_TOL)
        near &= np.abs(got[:, 0] - row[0]) <= score_tol
        assert near.any(), f"grasp {k} (score {row[0]:.4f}) not found"


@pytest.fixture()
def holed_frame(small_frame):
    depth = small_frame.depth_mm.copy()
    depth[:5, :7] = 0  # no readings, as a camera gives at edges
    return small_frame.rgb, depth, small_frame.intrinsics


def test_cloud_gives_the_grasps_of_its_depth_image(predictor, holed_frame):
    rgb, depth, k = holed_frame
    expected = predictor.predict(rgb, depth, k)
    assert len(expected) > 0
    for invalid in (0.0, np.nan):  # RealSense SDK zeros, ROS PointCloud2 NaNs
        cloud = _cloud(depth, k, invalid)
        _same(predictor.predict_cloud(cloud, rgb, intrinsics=k), expected)
        _same_up_to_ties(predictor.predict_cloud(cloud, rgb), expected)  # intrinsics from the grid
        _same_up_to_ties(predictor.predict_cloud(cloud.astype(np.float64), rgb.astype(np.float32) / 255),
                         expected)


def test_intrinsics_recovered_from_the_real_frames_grid(real_frame):
    raw = read_depth(real_frame.depth)
    k = CameraIntrinsics.from_meta_mat(real_frame.meta, raw.shape[1], raw.shape[0])
    for invalid in (0.0, np.nan):
        got = intrinsics_from_cloud(_cloud(raw, k, invalid))
        assert (got.width, got.height) == (k.width, k.height)
        np.testing.assert_allclose([got.fx, got.fy, got.cx, got.cy], [k.fx, k.fy, k.cx, k.cy], rtol=0,
                                   atol=RECOVERED_K_TOL_PX)


def test_real_frame_cloud_gives_the_grasps_of_its_depth(predictor, real_frame):
    raw = read_depth(real_frame.depth)
    k = CameraIntrinsics.from_meta_mat(real_frame.meta, raw.shape[1], raw.shape[0])
    expected = predictor.predict(real_frame.color, real_frame.depth, real_frame.meta, mask=real_frame.mask)
    assert len(expected) > 0
    got = predictor.predict_cloud(_cloud(raw, k, np.nan), read_rgb(real_frame.color), mask=real_frame.mask)
    _same(got, expected, GRASP_TOL)


def test_clouds_that_are_not_a_camera_grid_are_refused(predictor, holed_frame):
    rgb, depth, k = holed_frame
    cloud = _cloud(depth, k)
    with pytest.raises(InputError, match="organized"):
        predictor.predict_cloud(cloud.reshape(-1, 3), rgb)
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    in_base = cloud @ rot.T + np.array([0.1, 0.2, 0.3])
    with pytest.raises(InputError, match="another frame"):
        predictor.predict_cloud(in_base, rgb)
    other = CameraIntrinsics(k.fx * 1.2, k.fy * 1.2, k.cx, k.cy, k.width, k.height)
    with pytest.raises(InputError, match="given intrinsics"):
        predictor.predict_cloud(cloud, rgb, intrinsics=other)
    bad = cloud.copy()
    bad[10, 10, 0] = np.inf
    with pytest.raises(InputError, match="infinite"):
        predictor.predict_cloud(bad, rgb)
    with pytest.raises(InputError, match="millimetres given as metres"):
        predictor.predict_cloud(cloud * 1000, rgb)
    with pytest.raises(InputError, match="cloud colours"):
        predictor.predict_cloud(cloud, rgb[:, :-1])
    with pytest.raises(InputError, match="at least 16"):
        predictor.predict_cloud(np.full_like(cloud, np.nan), rgb)


def test_a_cloud_without_colours_is_predicted_with_a_warning(predictor, holed_frame, caplog):
    _rgb, depth, k = holed_frame
    grasps = predictor.predict_cloud(_cloud(depth, k))
    assert isinstance(grasps, GraspSet) and "without colours" in caplog.text


def test_predict_cli_with_a_cloud(model_under_test, predictor, holed_frame, tmp_path, capsys):
    rgb, depth, k = holed_frame
    cloud = _cloud(depth, k, np.nan)
    np.save(tmp_path / "cloud.npy", cloud)
    write_rgb(tmp_path / "color.png", rgb)
    mask = np.zeros(depth.shape, bool)
    mask[10:110, 20:150] = True
    Image.fromarray(mask).save(tmp_path / "mask.png")
    out = tmp_path / "out"
    code = main(["predict", "--cloud", str(tmp_path / "cloud.npy"), "--rgb", str(tmp_path / "color.png"),
                 "--mask", str(tmp_path / "mask.png"), *model_under_test.cli_args(), "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    expected = predictor.predict(rgb, depth, k, mask=read_mask(tmp_path / "mask.png"))
    _same_up_to_ties(GraspSet.from_array(np.load(out / "grasps.npy")), expected)  # K from the grid
    assert main(["predict", "--cloud", str(tmp_path / "cloud.npy"), "--depth", "d.png", "--out",
                 str(tmp_path / "o2")]) == 2
    assert "cannot be combined with --cloud" in capsys.readouterr().err
