"""Pinhole camera: intrinsics I/O, scaling, depth units, back-projection and projection."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.io import savemat

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import (
    MAX_PLAUSIBLE_DEPTH_M,
    CameraIntrinsics,
    depth_to_metres,
    depth_to_points,
    points_to_pixels,
)

K_SMALL = CameraIntrinsics(fx=600.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)


def test_matrix():
    np.testing.assert_array_equal(K_SMALL.matrix, [[600, 0, 320], [0, 500, 240], [0, 0, 1]])


def test_back_projection_of_one_pixel_by_hand():
    depth = np.zeros((480, 640), dtype=np.float32)
    depth[140, 420] = 2.0  # row v = 140, column u = 420
    points = depth_to_points(depth, K_SMALL)
    assert points.shape == (480, 640, 3) and points.dtype == np.float32
    # x = (u - cx) z / fx = 100 * 2 / 600, y = (v - cy) z / fy = -100 * 2 / 500, z = 2
    np.testing.assert_allclose(points[140, 420], [1 / 3, -0.4, 2.0], rtol=1e-6)
    # invalid pixels give the origin
    assert np.count_nonzero(points.any(axis=-1)) == 1


def test_depth_points_pixels_round_trip():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 3.0, (480, 640))
    points = depth_to_points(depth, K_SMALL).reshape(-1, 3)
    pixels = points_to_pixels(points, K_SMALL)
    v, u = np.indices((480, 640))
    # pixel centres sit at integer (u, v)
    np.testing.assert_allclose(pixels, np.stack([u.ravel(), v.ravel()], axis=1), atol=1e-3)
    assert pixels.shape == (480 * 640, 2)


def test_points_to_pixels_behind_camera_is_nan():
    px = points_to_pixels(np.array([[0.0, 0.0, 1.0], [0.1, 0.1, 0.0], [0.1, 0.1, -1.0]]), K_SMALL)
    np.testing.assert_allclose(px[0], [320, 240])
    assert np.isnan(px[1:]).all()
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        points_to_pixels(np.zeros((3, 2)), K_SMALL)


def test_size_mismatch():
    with pytest.raises(InputError, match="640x480"):
        depth_to_points(np.ones((240, 320)), K_SMALL)
    with pytest.raises(InputError, match="image"):
        K_SMALL.check_image((480, 641, 3))
    K_SMALL.check_image((480, 640, 3))  # matches


def test_from_matrix_and_validation():
    k = CameraIntrinsics.from_matrix(K_SMALL.matrix, 640, 480)
    assert k == K_SMALL
    with pytest.raises(InputError, match=r"\(3, 3\)"):
        CameraIntrinsics.from_matrix(np.eye(4), 640, 480)
    skewed = K_SMALL.matrix.copy()
    skewed[0, 1] = 1.0
    with pytest.raises(InputError, match="expected"):
        CameraIntrinsics.from_matrix(skewed, 640, 480)
    with pytest.raises(InputError, match="fx"):
        CameraIntrinsics(-1.0, 500.0, 320.0, 240.0, 640, 480)
    with pytest.raises(InputError, match="cy"):
        CameraIntrinsics(600.0, 500.0, 320.0, np.nan, 640, 480)
    with pytest.raises(InputError, match="size"):
        CameraIntrinsics(600.0, 500.0, 320.0, 240.0, 0, 480)


def test_json_both_forms(tmp_path):
    flat = tmp_path / "flat.json"
    K_SMALL.to_json(flat)
    assert json.loads(flat.read_text())["fx"] == 600.0
    assert CameraIntrinsics.from_json(flat) == K_SMALL
    assert CameraIntrinsics.load(flat) == K_SMALL
    matrix = tmp_path / "matrix.json"
    matrix.write_text(json.dumps({"K": K_SMALL.matrix.tolist(), "width": 640, "height": 480}))
    assert CameraIntrinsics.load(matrix) == K_SMALL


@pytest.mark.parametrize(
    ("payload", "match"),
    [
        ('{"fx": 600, "fy": 500, "cx": 320, "width": 640, "height": 480}', "missing field 'cy'"),
        ('{"K": [[600, 0, 320], [0, 500, 240], [0, 0, 1]], "width": 640}', "missing field 'height'"),
        ('{"fx": "wide", "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480}', "fx"),
        ('{"fx": 600, "fy": 500, "cx": 320, "cy": 240, "width": 640.5, "height": 480}', "width"),
        ('{"fx": -600, "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480}', "fx"),
        ("[600, 500, 320, 240]", "JSON object"),
        ('{"fx": 600,', "not valid JSON"),
    ],
)
def test_bad_json(tmp_path, payload, match):
    path = tmp_path / "bad.json"
    path.write_text(payload)
    with pytest.raises(InputError, match=match) as info:
        CameraIntrinsics.from_json(path)
    assert "bad.json" in str(info.value)


def test_meta_mat(tmp_path):
    path = tmp_path / "0000.mat"
    savemat(path, {"intrinsic_matrix": K_SMALL.matrix, "factor_depth": np.array([[1000.0]])})
    assert CameraIntrinsics.from_meta_mat(path, 640, 480) == K_SMALL
    assert CameraIntrinsics.load(path, 640, 480) == K_SMALL
    default = CameraIntrinsics.load(path)  # GraspNet images are 1280x720
    assert (default.width, default.height) == (1280, 720)
    nokey = tmp_path / "nokey.mat"
    savemat(nokey, {"factor_depth": np.array([[1000.0]])})
    with pytest.raises(InputError, match="intrinsic_matrix"):
        CameraIntrinsics.from_meta_mat(nokey)


def test_camk_npy(tmp_path):
    path = tmp_path / "camK.npy"
    np.save(path, K_SMALL.matrix)
    assert CameraIntrinsics.load(path, 640, 480) == K_SMALL


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        CameraIntrinsics.load(tmp_path / "missing.json")
    with pytest.raises(FileNotFoundError):
        CameraIntrinsics.load(tmp_path / "missing.npy")
    with pytest.raises(InputError, match="unknown intrinsics format"):
        CameraIntrinsics.load(tmp_path / "k.yaml")


def test_scaled_halving_maps_pixel_centres():
    half = K_SMALL.scaled(320, 240)
    assert (half.width, half.height) == (320, 240)
    assert half.fx == pytest.approx(300.0) and half.fy == pytest.approx(250.0)
    # new pixel (u', v') covers old pixels 2u'..2u'+1: its centre is the old sub-pixel (2u' + 0.5, 2v' + 0.5)
    assert half.cx == pytest.approx((320 + 0.5) / 2 - 0.5)
    rng = np.random.default_rng(1)
    new_px = np.stack([rng.integers(0, 320, 50), rng.integers(0, 240, 50)], axis=1).astype(np.float64)
    old_px = 2 * new_px + 0.5
    z = rng.uniform(0.5, 2.0, 50)
    x = (old_px[:, 0] - K_SMALL.cx) * z / K_SMALL.fx
    y = (old_px[:, 1] - K_SMALL.cy) * z / K_SMALL.fy
    points = np.stack([x, y, z], axis=1)
    np.testing.assert_allclose(points_to_pixels(points, half), new_px, atol=1e-9)
    # a flat depth image: the downsampled point at (u', v') is the mean of its 2x2 block of old points
    old = depth_to_points(np.full((480, 640), 1.5), K_SMALL)
    new = depth_to_points(np.full((240, 320), 1.5), half)
    block_mean = old.reshape(240, 2, 320, 2, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(new, block_mean, atol=1e-6)
    # scaling back up is the inverse
    back = half.scaled(640, 480)
    np.testing.assert_allclose([back.fx, back.fy, back.cx, back.cy], [600, 500, 320, 240], atol=1e-12)


def test_depth_to_metres_units():
    mm = np.array([[0, 500], [1000, 2000]], dtype=np.uint16)
    m = depth_to_metres(mm)
    assert m.dtype == np.float32
    np.testing.assert_allclose(m, [[0, 0.5], [1.0, 2.0]])
    np.testing.assert_allclose(depth_to_metres(np.array([[0.5, 0.0]]), depth_scale=1.0), [[0.5, 0.0]])
    np.testing.assert_array_equal(depth_to_metres(np.zeros((2, 2), np.uint16)), 0.0)  # no reading at all


def test_depth_to_metres_detects_wrong_units():
    # millimetres passed with depth_scale=1 (as if metres): median 800 m
    with pytest.raises(InputError, match="millimetres given as metres"):
        depth_to_metres(np.full((4, 4), 800.0), depth_scale=1.0, name="d.png")
    assert 800.0 > MAX_PLAUSIBLE_DEPTH_M
    # metres passed with the default depth_scale=1000 (as if millimetres): 0.8 mm
    with pytest.raises(InputError, match="metres given as millimetres"):
        depth_to_metres(np.full((4, 4), 0.8, dtype=np.float32))


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_depth_to_metres_median_of_huge_or_integer_readings_does_not_overflow():
    # two middle float32 readings near the float32 maximum: their float32 sum would overflow
    huge = np.full((2, 2), 3.0e38, dtype=np.float32)
    with pytest.raises(InputError, match="median depth"):
        depth_to_metres(huge)
    # every integer dtype (an even count: the median is the mean of the two middle readings)
    for dtype in (np.uint16, np.int32, np.int64):
        raw = np.array([[0, 600], [800, 1000]], dtype=dtype)
        np.testing.assert_allclose(depth_to_metres(raw), [[0, 0.6], [0.8, 1.0]], rtol=1e-6)
    wide = np.array([[65535, 65535]], dtype=np.uint16)  # sum of the two middle values > uint16 max
    with pytest.raises(InputError, match="median raw value 6.554e\\+04"):
        depth_to_metres(wide, depth_scale=1.0)


def test_depth_to_metres_bad_values():
    d = np.ones((3, 3), dtype=np.float32)
    d[1, 1] = np.nan
    with pytest.raises(InputError, match=r"depth.png: contains NaN depth \(1 pixels\)"):
        depth_to_metres(d, depth_scale=1.0, name="depth.png")
    with pytest.raises(InputError, match="negative depth"):
        depth_to_metres(np.array([[1.0, -0.1]]), depth_scale=1.0)
    with pytest.raises(InputError, match="infinite"):
        depth_to_metres(np.array([[1.0, np.inf]]), depth_scale=1.0)
    with pytest.raises(InputError, match=r"\(H, W\)"):
        depth_to_metres(np.ones((2, 2, 3)))
    with pytest.raises(InputError, match="numeric"):
        depth_to_metres(np.array([["a", "b"]]))


def test_realsense_example_intrinsics(realsense_example):
    root = realsense_example
    from PIL import Image

    k = CameraIntrinsics.load(root / "meta.mat")
    assert (k.width, k.height) == (1280, 720)
    assert k.fx == pytest.approx(631.55, abs=0.01) and k.cy == pytest.approx(366.50, abs=0.01)
    depth = depth_to_metres(np.asarray(Image.open(root / "depth.png")), 1000.0, name="depth.png")
    points = depth_to_points(depth, k)
    valid = depth > 0
    columns = points_to_pixels(points[valid][:1000], k)[:, 0]
    np.testing.assert_allclose(columns, np.nonzero(valid)[1][:1000], atol=1e-2)


# ---------------------------------------------------------------------------------------------- issue 11
@pytest.mark.parametrize("raw, scale, unit, suggested", [
    (40.0, 1000.0, "centimetres given as millimetres", 100),  # was told "use depth_scale=1"
    (40.0, 1.0, "centimetres given as metres", 100),  # was told "use depth_scale=1000": circular
    (600.0, 1e6, "millimetres given as micrometres", 1000),  # was told "use depth_scale=1"
    (600.0, 1.0, "millimetres given as metres", 1000),
    (0.6, 1000.0, "metres given as millimetres", 1),
])
def test_depth_unit_hint_suggests_the_scale_that_fits(raw, scale, unit, suggested):
    with pytest.raises(InputError, match=f"{unit} \\(use depth_scale={suggested}, ") as info:
        depth_to_metres(np.full((4, 4), raw), depth_scale=scale, name="d.png")
    median = raw / suggested
    assert 0.2 <= median <= 3.0 and f"median at {median:.2f} m" in str(info.value)
    depth_to_metres(np.full((4, 4), raw), depth_scale=suggested)  # the suggestion is accepted


def test_depth_that_is_complex_or_inf_is_named():
    with pytest.raises(InputError, match="real numeric"):
        depth_to_metres(np.full((2, 2), 0.5 + 1j), depth_scale=1.0)
    d = np.ones((3, 3))
    d[0, :2] = np.inf
    with pytest.raises(InputError, match=r"infinite depth \(2 pixels\)"):
        depth_to_metres(d, depth_scale=1.0)


def test_intrinsic_matrix_with_nan_skew_is_refused(tmp_path):
    k = K_SMALL.matrix.copy()
    k[0, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        CameraIntrinsics.from_matrix(k, 640, 480)
    path = tmp_path / "0000.mat"
    savemat(path, {"intrinsic_matrix": k})
    with pytest.raises(InputError, match="0000.mat"):  # a meta.mat's K error names the file
        CameraIntrinsics.load(path, 640, 480)
    npy = tmp_path / "camK.npy"
    np.save(npy, k)
    with pytest.raises(InputError, match="camK.npy"):
        CameraIntrinsics.load(npy, 640, 480)


def test_field_of_view(caplog):
    import logging

    assert K_SMALL.field_of_view_deg()[0] == pytest.approx(2 * np.degrees(np.arctan(320 / 600)))
    K_SMALL.check_field_of_view()  # 56° x 51°: nothing to say
    wide = CameraIntrinsics(100.0, 100.0, 320.0, 240.0, 640, 480)  # 145° wide
    with caplog.at_level(logging.WARNING):
        wide.check_field_of_view("K")
    assert "field of view" in caplog.text
    for fx in (1e-6, 1.88, 6.3, 1e6):
        with pytest.raises(InputError, match="field of view"):
            CameraIntrinsics(fx, fx, 639.5, 359.5, 1280, 720).check_field_of_view()


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_signalling_nan_in_a_matrix_is_refused_without_a_numpy_warning():
    k = K_SMALL.matrix.astype(np.float32)
    k.view(np.uint32)[0, 2] = 0x7FA00000  # a signalling NaN (random bytes in camK.npy make them)
    with pytest.raises(InputError, match="NaN or inf"):
        CameraIntrinsics.from_matrix(k, 640, 480)


@pytest.mark.parametrize("content, words", [
    (b"[" * 100_000, "nest too deep"),  # raised RecursionError
    (b"\xff\xfe{}", "not UTF-8"),
], ids=["nested too deep", "not utf-8"])
def test_json_nested_too_deep_or_not_utf8_names_the_file(tmp_path, content, words):
    path = tmp_path / "K.json"
    path.write_bytes(content)
    with pytest.raises(InputError, match=f"K.json: .*{words}"):
        CameraIntrinsics.from_json(path)
