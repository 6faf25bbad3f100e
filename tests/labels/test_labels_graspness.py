"""Graspness labels: hand-counted point/view graspness, 1-NN transfer to the frame, the cache, the CLI."""

from __future__ import annotations

import time

import numpy as np
import pytest
from graspness_fixtures import BOX_TOP, GOOD_CONFIGS, build_labelled_scene, eval_primitives

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.geometry.camera import depth_to_points
from edgegrasp.geometry.workspace import workspace_mask_from_segmentation
from edgegrasp.labels import graspness as gr

BOX, CYLINDER, SCENE = eval_primitives.BOX, eval_primitives.CYLINDER, eval_primitives.SCENE


@pytest.fixture(scope="module")
def labelled_scene(tmp_path_factory):
    return build_labelled_scene(tmp_path_factory.mktemp("graspness_primitives"))


def test_point_graspness_hand_counted():
    scores = np.full((2, 300, 12, 4), -1.0)
    collision = np.zeros(scores.shape, dtype=bool)
    s0 = scores[0].reshape(-1)
    s0[:100] = 0.5
    collision[0].reshape(-1)[:50] = True  # half of them collide
    s0[100:120] = 0.9  # above 0.8
    s0[120:130] = 0.0  # not > 0
    s0[130:140] = 0.8  # the boundary counts
    g = gr.point_graspness(scores, collision)
    np.testing.assert_allclose(g, [60 / 14400, 0.0], rtol=1e-6)
    assert g.dtype == np.float32
    with pytest.raises(InputError):
        gr.point_graspness(scores, collision.astype(int))


def test_view_graspness_hand_counted():
    scores = np.full((1, 300, 12, 4), -1.0)
    collision = np.zeros(scores.shape, dtype=bool)
    scores[0, 3].reshape(-1)[:24] = 0.6  # view 3: 24 of 48
    scores[0, 5] = 0.2  # view 5: all 48 good ...
    collision[0, 5, :3] = True  # ... but 12 collide -> 36 of 48
    scores[0, 7] = 0.7  # view 7: above the 0.6 threshold
    vg = gr.view_graspness(scores, collision)
    assert vg.shape == (1, 300)
    top = 0.75 + gr.VIEW_NORM_EPS
    np.testing.assert_allclose(vg[0, [3, 5, 7, 0]], [0.5 / top, 0.75 / top, 0.0, 0.0], rtol=1e-6)


def test_min_max_and_transfer():
    np.testing.assert_allclose(gr.min_max(np.array([2.0, 4.0, 3.0])), [0.0, 1.0, 0.5])
    assert not gr.min_max(np.full(4, 0.3)).any()
    labels = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    values = np.array([0.2, 0.7])
    query = np.array([[0.1, 0, 0], [0.9, 5.0, 0], [0.6, 0, 0]])  # no distance cut-off
    np.testing.assert_allclose(gr.transfer_to_points(labels, values, query), [0.2, 0.7, 0.7])


def brute_force_map(dataset: GraspNetDataset, ann: int, points: dict) -> np.ndarray:
    """The same label, computed without a KD-tree: all-pairs nearest label point."""
    frame = dataset.frame(SCENE, ann)
    pmap = depth_to_points(frame.depth, frame.intrinsics)
    cam_to_table = dataset.cam0_wrt_table(SCENE) @ dataset.camera_pose(SCENE, ann)
    mask = workspace_mask_from_segmentation(pmap, frame.label, cam_to_table)
    poses = dataset.object_poses(SCENE, ann)
    lab, val = [], []
    for obj, pts in points.items():
        lab.append(pts @ poses[obj][:3, :3].T + poses[obj][:3, 3])
        val.extend(GOOD_CONFIGS[(obj, i)] / 14400 for i in range(len(pts)))
    lab = np.concatenate(lab)
    q = pmap[mask]
    nearest = np.argmin(((q[:, None, :] - lab[None]) ** 2).sum(-1), axis=1)
    g = np.asarray(val)[nearest]
    out = np.zeros(mask.shape, np.float32)
    out[mask] = (g - g.min()) / (g.max() - g.min())
    return out, mask


@pytest.mark.parametrize("ann", [0, 1])
def test_point_graspness_map_matches_brute_force(labelled_scene, ann):
    dataset = GraspNetDataset(labelled_scene.scene.root)
    g = gr.compute_point_graspness_map(dataset, SCENE, ann)
    expected, mask = brute_force_map(dataset, ann, labelled_scene.points)
    assert g.shape == (eval_primitives.INTRINSICS.height, eval_primitives.INTRINSICS.width)
    assert g.dtype == np.float32
    np.testing.assert_allclose(g, expected, atol=1e-6)
    assert not g[~mask].any() and g.max() == pytest.approx(1.0) and g[mask].min() == 0.0
    # the pixel seeing the box's top centre takes the box-top point's value, the best one -> 1
    top_cam = dataset.object_poses(SCENE, ann)[BOX] @ np.r_[BOX_TOP, 1.0]
    k = eval_primitives.INTRINSICS
    u, v = (
        int(round(k.fx * top_cam[0] / top_cam[2] + k.cx)),
        int(round(k.fy * top_cam[1] / top_cam[2] + k.cy)),
    )
    assert g[v, u] == pytest.approx(1.0)


def test_cache_is_written_then_read(labelled_scene, tmp_path, monkeypatch):
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(labelled_scene.scene.root, root)
    dataset = GraspNetDataset(root)
    first = gr.point_graspness_map(dataset, SCENE, 0)
    path = gr.graspness_path(root, SCENE, "realsense", 0)
    assert path == root / "graspness" / "scene_0000" / "realsense" / "0000.npy" and path.is_file()
    assert not list(path.parent.glob("*.tmp"))  # atomic write left no temp file

    def fail(*args, **kwargs):
        raise AssertionError("recomputed although cached")

    monkeypatch.setattr(gr, "compute_point_graspness_map", fail)
    np.testing.assert_array_equal(gr.point_graspness_map(dataset, SCENE, 0), first)
    monkeypatch.undo()
    for broken in (b"broken", path.read_bytes()[:-7]):  # garbage, and a truncated copy
        path.write_bytes(broken)
        with pytest.raises(DatasetError, match="0000.npy"):
            gr.read_graspness_map(path)
        np.testing.assert_array_equal(gr.point_graspness_map(dataset, SCENE, 0), first)  # recomputed ...
        np.testing.assert_array_equal(gr.read_graspness_map(path), first)  # ... and repaired


def test_cli_writes_every_frame_and_resumes(labelled_scene, tmp_path, capsys):
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(labelled_scene.scene.root, root)
    argv = ["graspness", "--dataset", str(root), "--scenes", "0", "--no-progress"]
    start = time.perf_counter()
    assert main(argv) == 0
    per_frame = (time.perf_counter() - start) / 2
    assert "2 frame(s) written" in capsys.readouterr().out
    assert per_frame < 5.0  # generous on a shared CI core; a 1280x720 frame is measured in docs/eval.md
    for ann in (0, 1):
        expected = gr.compute_point_graspness_map(GraspNetDataset(root), SCENE, ann)
        np.testing.assert_array_equal(np.load(gr.graspness_path(root, SCENE, "realsense", ann)), expected)
    assert main(argv) == 0
    assert "0 frame(s) written, 2 already cached" in capsys.readouterr().out
    cached = gr.graspness_path(root, SCENE, "realsense", 1)
    cached.write_bytes(cached.read_bytes()[:100])  # a truncated cache file is not "already cached"
    assert main(argv) == 0
    assert "1 frame(s) written, 1 already cached" in capsys.readouterr().out
    expected = gr.compute_point_graspness_map(GraspNetDataset(root), SCENE, 1)
    np.testing.assert_array_equal(np.load(cached), expected)


def test_cli_split_takes_the_scenes_on_disk(labelled_scene, tmp_path, capsys):
    import json
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(labelled_scene.scene.root, root)
    (root / "splits.json").write_text(json.dumps({"train": [SCENE, SCENE + 7]}))  # one scene not made yet
    assert main(["graspness", "--dataset", str(root), "--split", "train", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "1 of the 2 scenes of split 'train' are on disk" in out and "2 frame(s) written" in out
    (root / "splits.json").write_text(json.dumps({"train": [SCENE + 7]}))
    assert main(["graspness", "--dataset", str(root), "--split", "train", "--no-progress"]) == 2
    assert "no scene of split 'train' on disk" in capsys.readouterr().err


def test_cli_split_without_frames_is_a_named_error(labelled_scene, tmp_path, capsys):
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(labelled_scene.scene.root, root)
    cam = root / "scenes" / f"scene_{SCENE:04d}" / "realsense"
    for kind in ("meta", "depth", "rgb"):
        shutil.rmtree(cam / kind, ignore_errors=True)
    assert main(["graspness", "--dataset", str(root), "--scenes", str(SCENE), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "hold no frames" in err and "Traceback" not in err
    assert not (root / gr.GRASPNESS_DIR).exists()


def test_cli_cache_that_cannot_be_written_is_a_named_error(labelled_scene, tmp_path, capsys, monkeypatch):
    import os
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(labelled_scene.scene.root, root)
    argv = ["graspness", "--dataset", str(root), "--scenes", str(SCENE), "--no-progress"]
    (root / gr.GRASPNESS_DIR).write_text("a file where the cache goes")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "the graspness cache" in err and "is a file" in err and "Traceback" not in err
    (root / gr.GRASPNESS_DIR).unlink()
    root.chmod(0o555)
    if os.access(root, os.W_OK):  # root ignores the mode bits: report the dataset not writable
        real_access = os.access
        monkeypatch.setattr(os, "access", lambda p, mode: str(p) != str(root) and real_access(p, mode))
    try:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "not writable" in err and "Traceback" not in err
    finally:
        root.chmod(0o755)
