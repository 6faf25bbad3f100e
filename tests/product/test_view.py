"""``edgegrasp view DIR`` and ``predict --html``: the viewer page of a predict output, with its grasps, its
scene cloud and the gripper it was made for; bad folders are named errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from edgegrasp.cli.main import main
from edgegrasp.grasp.export import load_json
from edgegrasp.viz.html_viewer import read_viewer_data


@pytest.fixture()
def frame_files(small_frame, tmp_path):
    rgb, depth, k = tmp_path / "c.png", tmp_path / "d.png", tmp_path / "K.json"
    Image.fromarray(small_frame.rgb).save(rgb)
    Image.fromarray(small_frame.depth_mm).save(depth)
    small_frame.intrinsics.to_json(k)
    return ["--rgb", str(rgb), "--depth", str(depth), "--intrinsics", str(k)]


def test_predict_html_and_view_write_the_same_page_data(model_under_test, frame_files, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["predict", *frame_files, "--gripper", "robotiq_2f_85", *model_under_test.cli_args(), "--html",
            "--out", str(out)]
    assert main(argv) == 0
    page = read_viewer_data((out / "viewer.html").read_text())
    grasps = load_json(out / "grasps.json")
    np.testing.assert_allclose(page["grasps"], grasps.to_array(np.float64), rtol=0, atol=1e-12)
    assert page["gripper"]["max_width"] == 0.085 and page["title"] == "out"
    assert page["fov_deg"] == pytest.approx(2 * np.degrees(np.arctan2(60, 150.0)))  # the frame's K
    cloud = trimesh.load(out / "scene.glb", force="scene").geometry["scene_points"]
    assert page["num_points"] == len(cloud.vertices)
    # edgegrasp view on the folder: the same grasps, points and gripper, read back from the files
    (out / "viewer.html").unlink()
    assert main(["view", str(out), "--title", "again"]) == 0
    again = read_viewer_data((out / "viewer.html").read_text())
    np.testing.assert_allclose(again["grasps"], page["grasps"], rtol=0, atol=1e-12)
    assert again["gripper"] == page["gripper"] and again["num_points"] == page["num_points"]
    assert again["fov_deg"] == pytest.approx(page["fov_deg"]) and again["title"] == "again"
    assert "wrote" in capsys.readouterr().out


def test_view_names_a_folder_it_cannot_use(tmp_path, capsys):
    assert main(["view", str(tmp_path / "missing")]) == 2
    assert "not a folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["view", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert "grasps.json" in err and "Traceback" not in err
    assert not (tmp_path / "empty" / "viewer.html").exists()


def test_predict_watch_refuses_html(tmp_path, capsys):
    (tmp_path / "frames").mkdir()
    assert main(["predict", "--watch", str(tmp_path / "frames"), "--html", "--out", str(tmp_path / "o")]) == 2
    assert "edgegrasp view" in capsys.readouterr().err
