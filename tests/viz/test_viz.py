"""Pictures: gripper geometry worked out by hand, overlays land where projection says, 3D files load back."""

from __future__ import annotations

import numpy as np
import trimesh

from edgegrasp import CameraIntrinsics, GraspSet
from edgegrasp.viz import draw_grasps, export_scene, gripper_boxes, gripper_skeleton


def _grasp(t=(0.0, 0.0, 0.0), rot=None, width=0.04, depth=0.02, score=1.0) -> GraspSet:
    rot = np.eye(3) if rot is None else rot
    return GraspSet(
        scores=np.array([score]),
        widths=np.array([width]),
        heights=np.array([0.02]),
        depths=np.array([depth]),
        rotations=rot[None],
        translations=np.array([t], dtype=float),
        object_ids=np.array([-1]),
    )


def test_gripper_boxes_by_hand():
    # identity grasp, width 4 cm, depth 2 cm, GraspNet gripper (finger 1 cm, base depth 2 cm, height 2 cm):
    # left finger spans x [-0.02, 0.02], y [-0.03, -0.02], z [-0.01, 0.01]
    boxes = gripper_boxes(_grasp())[0]
    left = boxes[0]
    np.testing.assert_allclose(left.min(0), [-0.02, -0.03, -0.01], atol=1e-12)
    np.testing.assert_allclose(left.max(0), [0.02, -0.02, 0.01], atol=1e-12)
    right = boxes[1]
    np.testing.assert_allclose(right.min(0), [-0.02, 0.02, -0.01], atol=1e-12)
    palm = boxes[2]
    np.testing.assert_allclose(palm.min(0)[0], -0.03, atol=1e-12)
    np.testing.assert_allclose(palm.max(0)[0], -0.02, atol=1e-12)


def test_gripper_boxes_follow_pose():
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90° about z
    t = np.array([0.1, 0.2, 0.3])
    posed = gripper_boxes(_grasp(t=t, rot=rot))[0]
    local = gripper_boxes(_grasp())[0]
    np.testing.assert_allclose(posed, local @ rot.T + t, atol=1e-12)


def test_skeleton_fingertips_at_depth_and_half_width():
    sk = gripper_skeleton(_grasp(width=0.06, depth=0.03))[0]
    np.testing.assert_allclose(sk[2], [0.03, -0.03, 0.0], atol=1e-12)
    np.testing.assert_allclose(sk[5], [0.03, 0.03, 0.0], atol=1e-12)


def test_overlay_draws_at_projected_pixel():
    k = CameraIntrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)
    # top-down grasp 0.5 m in front of the camera: approach +z, closing along camera x
    rot = np.stack([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], axis=1)
    image = np.asarray(draw_grasps(np.zeros((480, 640, 3), np.uint8), _grasp(t=(0, 0, 0.5), rot=rot), k))
    # the left fingertip is at camera (-0.02, 0, 0.52) -> u = 320 - 600*0.02/0.52 ≈ 296.9, v = 240
    u = int(round(320 - 600 * 0.02 / 0.52))
    assert image[238:243, u - 2 : u + 3].any(), "finger line missing at its projected pixel"
    assert not image[:100].any(), "nothing should be drawn far from the grasp"


def test_export_scene_glb_and_ply(tmp_path):
    points = np.random.default_rng(0).random((50, 3))
    g = _grasp()
    scene = trimesh.load(export_scene(tmp_path / "s.glb", points, g))
    assert isinstance(scene, trimesh.Scene) and len(scene.geometry) == 2
    clouds = [geom for geom in scene.geometry.values() if isinstance(geom, trimesh.PointCloud)]
    n_points = sum(len(c.vertices) for c in clouds)
    assert n_points == 50
    ply = trimesh.load(export_scene(tmp_path / "s.ply", points, g), process=False)
    assert len(ply.vertices) == 50 + 4 * 8
    assert not list(tmp_path.glob("*.tmp"))


def test_json_round_trip(tmp_path):
    from scipy.spatial.transform import Rotation

    from edgegrasp.grasp.export import load_json, save_json

    rot = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    g = _grasp(t=(0.1, -0.05, 0.6), rot=rot, score=0.7)
    back = load_json(save_json(g, tmp_path / "g.json"))
    np.testing.assert_allclose(back.to_array(np.float64), g.to_array(np.float64))
    import json

    record = json.loads((tmp_path / "g.json").read_text())["grasps"][0]
    np.testing.assert_allclose(Rotation.from_quat(record["quaternion_xyzw"]).as_matrix(), rot, atol=1e-12)
    np.testing.assert_allclose(record["approach"], rot[:, 0])
