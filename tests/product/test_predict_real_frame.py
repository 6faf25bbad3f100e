"""GraspPredictor and ``edgegrasp predict`` on the real RealSense frame (skipped where it is absent)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.spatial import cKDTree

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import read_frame
from edgegrasp.geometry.camera import points_to_pixels
from edgegrasp.grasp.export import load_json
from edgegrasp.grasp.grasp_set import GRASP_ARRAY_LEN, GraspSet

MIN_GRASPS = 10
MAX_WIDTH_M = 0.10
SURFACE_TOL_M = 0.02
ORTHONORMAL_TOL = 1e-5


@pytest.fixture(scope="module")
def real_grasps(predictor, real_frame) -> GraspSet:
    return predictor.predict(real_frame.color, real_frame.depth, real_frame.meta, mask=real_frame.mask)


def test_real_frame_grasps_are_valid_and_on_the_surface(real_grasps, real_frame):
    g = real_grasps
    assert len(g) >= MIN_GRASPS
    eye = np.broadcast_to(np.eye(3), g.rotations.shape)
    assert np.abs(np.einsum("nji,njk->nik", g.rotations, g.rotations) - eye).max() < ORTHONORMAL_TOL
    assert np.allclose(np.linalg.det(g.rotations), 1.0, atol=ORTHONORMAL_TOL)
    assert g.widths.min() >= 0.0 and g.widths.max() <= MAX_WIDTH_M
    assert np.all(np.diff(g.scores) <= 0), "grasps must come sorted by descending score"
    frame = read_frame(real_frame.color, real_frame.depth, real_frame.meta)
    distance, _ = cKDTree(frame.point_cloud()).query(g.translations)
    assert distance.max() < SURFACE_TOL_M
    masked = read_frame(real_frame.color, real_frame.depth, real_frame.meta, real_frame.mask)
    uv = np.rint(points_to_pixels(g.translations, masked.intrinsics)).astype(int)
    assert masked.mask[uv[:, 1], uv[:, 0]].all(), "grasp centres must lie in the workspace mask"


def test_arrays_and_files_give_the_same_grasps(predictor, real_frame, real_grasps):
    frame = read_frame(real_frame.color, real_frame.depth, real_frame.meta, real_frame.mask)
    raw_mm = np.asarray(Image.open(real_frame.depth))
    again = predictor.predict(frame.rgb, raw_mm, frame.intrinsics.matrix, mask=frame.mask)
    np.testing.assert_array_equal(again.to_array(), real_grasps.to_array())


def test_predict_cli_writes_graspnet_json_png_and_glb(model_under_test, real_frame, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["predict", "--rgb", str(real_frame.color), "--depth", str(real_frame.depth),
                 "--intrinsics", str(real_frame.meta), "--mask", str(real_frame.mask), "--top-k", "20",
                 *model_under_test.cli_args(), "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "grasps" in printed and "wrote" in printed
    array = np.load(out / "grasps.npy")
    assert array.dtype == np.float32 and array.ndim == 2 and array.shape[1] == GRASP_ARRAY_LEN
    assert MIN_GRASPS <= len(array) <= 20
    from_json = load_json(out / "grasps.json")
    np.testing.assert_allclose(from_json.to_array(), array, atol=1e-6)
    meta = json.loads((out / "grasps.json").read_text())
    assert meta["frame"] == "camera" and meta["units"] == "metres" and meta["image_size"] == [1280, 720]
    with Image.open(out / "overlay.png") as overlay:
        assert overlay.size == (1280, 720)
    scene = trimesh.load(out / "scene.glb")
    assert isinstance(scene, trimesh.Scene) and len(scene.geometry) == 2  # points + grippers


def test_predict_rules_recommended_orders_the_grasps_as_the_episode_chooses(model_under_test, real_frame,
                                                                            tmp_path, capsys):
    """``--rules recommended`` on the real frame: the table found (its normal up, towards the camera), the
    first grasp within the approach cone, passed by the stricter cloud check, and the most likely of the
    free ones to hold; every grasp of the plain run kept (plus centred copies)."""
    from edgegrasp.grasp.selection import RECOMMENDED_RULES, approach_from_down_deg, camera_pose_from_plane

    base = ["predict", "--rgb", str(real_frame.color), "--depth", str(real_frame.depth), "--intrinsics",
            str(real_frame.meta), "--mask", str(real_frame.mask), *model_under_test.cli_args()]
    assert main([*base, "--out", str(tmp_path / "plain"), "--lift-above-plane", "0.006"]) == 0
    assert main([*base, "--out", str(tmp_path / "rules"), "--rules", "recommended"]) == 0
    assert "rules (recommended):" in capsys.readouterr().out
    plain = load_json(tmp_path / "plain" / "grasps.json")
    ranked = load_json(tmp_path / "rules" / "grasps.json")
    record = json.loads((tmp_path / "rules" / "grasps.json").read_text())["robot_rules"]
    assert record["settings"]["stability_model"] == RECOMMENDED_RULES["stability_model"]
    normal = np.array(record["table_plane"]["normal"])
    assert normal[2] < -0.8  # the table faces the camera, which looks down at it
    assert len(ranked) >= len(plain) and record["clear"][0]
    pose = camera_pose_from_plane(normal, record["table_plane"]["offset"])
    assert approach_from_down_deg(ranked[:1], pose)[0] <= RECOMMENDED_RULES["max_approach_deg"] + 1e-6
    p = np.array([np.nan if v is None else v for v in record["p_lifted"]])
    free = np.array(record["clear"])
    assert np.all(np.diff(p[free]) <= 1e-4)  # the free ones, most likely to hold first (4-digit record)
    # every plain grasp is among the ranked ones (the same network, filter and lift)
    same = np.isclose(plain.translations[:, None], ranked.translations[None], atol=1e-6).all(axis=2)
    assert same.any(axis=1).all()
