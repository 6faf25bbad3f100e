"""``--gripper NAME|FILE`` on GraspPredictor, ``edgegrasp predict`` and ``predict --watch``: grasps no wider
than the gripper opens, none colliding under its box model (the real frame is skipped where it is absent)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import read_frame
from edgegrasp.grasp.collision import COLLISION_THRESH, COLLISION_VOXEL_SIZE, ModelFreeCollisionDetector
from edgegrasp.grasp.export import load_json
from edgegrasp.grasp.gripper import load_gripper
from edgegrasp.predict.postprocess import GRIPPER_WIDTH_TOL
from edgegrasp.predict.watch import READY_MARKER

MIN_GRASPS = 10
FRANKA_OPENING_M = 0.08


def test_franka_hand_on_the_real_frame_no_grasp_too_wide_none_colliding(model_under_test, predictor,
                                                                          real_frame):
    if not model_under_test.trained:
        pytest.skip("needs the shipped checkpoint: an untrained model's grasps are arbitrary and all collide")
    franka = load_gripper("franka_hand")
    args = (real_frame.color, real_frame.depth, real_frame.meta)
    graspnet = predictor.with_config(top_k=None).predict(*args, mask=real_frame.mask)
    assert (graspnet.widths > FRANKA_OPENING_M).any(), "GraspNet's 0.10 m gripper: some grasps are wider"
    grasps = predictor.with_config(top_k=None, gripper="franka_hand").predict(*args, mask=real_frame.mask)
    assert len(grasps) >= MIN_GRASPS
    assert grasps.widths.max() <= FRANKA_OPENING_M + GRIPPER_WIDTH_TOL
    np.testing.assert_allclose(grasps.heights, franka.height, rtol=0, atol=1e-12)
    # checked again from the outside: the Franka Hand's boxes against the workspace's cloud
    cloud = read_frame(*args, real_frame.mask).point_cloud()
    result = ModelFreeCollisionDetector(cloud, COLLISION_VOXEL_SIZE, franka).detect(
        grasps, franka.approach_dist, COLLISION_THRESH)
    assert not result.collision.any(), f"max occupied fraction {result.global_iou.max():.4f}"


def _frame_files(folder, small_frame):
    folder.mkdir(parents=True)
    Image.fromarray(small_frame.rgb).save(folder / "color.png")
    Image.fromarray(small_frame.depth_mm).save(folder / "depth.png")
    small_frame.intrinsics.to_json(folder / "K.json")
    return folder / "color.png", folder / "depth.png", folder / "K.json"


def test_predict_and_watch_take_a_gripper_name_or_file(model_under_test, small_frame, tmp_path, capsys):
    rgb, depth, k = _frame_files(tmp_path / "frame", small_frame)
    base = ["predict", "--rgb", str(rgb), "--depth", str(depth), "--intrinsics", str(k), "--top-k", "0",
            *model_under_test.cli_args()]
    assert main([*base, "--out", str(tmp_path / "graspnet")]) == 0
    widest = load_json(tmp_path / "graspnet" / "grasps.json").widths.max()
    assert main([*base, "--gripper", "robotiq_2f_85", "--out", str(tmp_path / "robotiq")]) == 0
    record = json.loads((tmp_path / "robotiq" / "grasps.json").read_text())
    assert record["gripper"] == "robotiq_2f_85" and record["predictor"]["gripper"]["max_width"] == 0.085
    robotiq = load_json(tmp_path / "robotiq" / "grasps.json")
    assert len(robotiq) and robotiq.widths.max() <= 0.085 + GRIPPER_WIDTH_TOL
    if model_under_test.trained:  # the shipped model opens wider than 85 mm on this box
        assert widest > 0.085
    # a spec file of one's own, with --watch
    narrow = {**load_gripper("franka_hand").to_dict(), "max_width": 0.06}
    spec = tmp_path / "narrow.yaml"
    spec.write_text("".join(f"{key}: {value}\n" for key, value in narrow.items()))
    frames = tmp_path / "frames"
    _frame_files(frames / "f1", small_frame)
    (frames / "f1" / READY_MARKER).touch()
    code = main(["predict", "--watch", str(frames), "--max-frames", "1", "--poll", "0.02", "--gripper",
                 str(spec), *model_under_test.cli_args(), "--top-k", "0", "--out", str(tmp_path / "watched")])
    assert code == 0
    watched = load_json(tmp_path / "watched" / "f1" / "grasps.json")
    assert len(watched) == 0 or watched.widths.max() <= 0.06 + GRIPPER_WIDTH_TOL
    capsys.readouterr()


@pytest.mark.parametrize("value, message", [
    ("franka", "neither a shipped gripper"),
    ("mm.yaml", "in metres"),
])
def test_predict_names_a_bad_gripper(model_under_test, small_frame, tmp_path, capsys, value, message):
    rgb, depth, k = _frame_files(tmp_path / "frame", small_frame)
    (tmp_path / "mm.yaml").write_text("max_width: 80\nfinger_width: 10\nfinger_length: 54\nheight: 20\n"
                                      "base_depth: 20\napproach_dist: 50\n")
    code = main(["predict", "--rgb", str(rgb), "--depth", str(depth), "--intrinsics", str(k), "--gripper",
                 value if value == "franka" else str(tmp_path / value), *model_under_test.cli_args(),
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
