"""Scene collision labels: table and neighbour tests, hand-built cases."""

from __future__ import annotations

import numpy as np
import trimesh

from edgegrasp.geometry.views import grasp_views, views_to_rotation
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER
from edgegrasp.labels.antipodal import label_object
from edgegrasp.labels.collision_labels import (
    SceneCollisionConfig,
    gripper_min_z,
    probe_segments,
    scene_collision_labels,
)
from edgegrasp.labels.eval_points import voxel_average
from edgegrasp.synth.objects import dense_mesh


def test_gripper_min_z_of_a_top_down_grasp():
    # approach straight down (x = -z), closing along world x, height along world y
    rot = np.array([[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]]])
    centre = np.array([[0.0, 0.0, 0.10]])
    z = gripper_min_z(rot, centre, np.array([0.05]), np.array([0.03]), GRASPNET_GRIPPER)
    np.testing.assert_allclose(z, [0.10 - 0.03])  # the fingertips
    # a horizontal approach: the lowest point is a finger's lower edge, height/2 below the centre
    rot_h = np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])
    z_h = gripper_min_z(rot_h, centre, np.array([0.05]), np.array([0.03]), GRASPNET_GRIPPER)
    np.testing.assert_allclose(z_h, [0.10 - GRASPNET_GRIPPER.height / 2])


def test_probe_segments_stay_inside_the_gripper_boxes():
    g = GRASPNET_GRIPPER
    rot = np.eye(3)[None]
    origins, dirs, lengths = probe_segments(
        rot, np.zeros((1, 3)), np.array([0.06]), np.array([0.02]), g, SceneCollisionConfig()
    )
    ends = origins + dirs * lengths[..., None]
    for p in np.concatenate([origins[0], ends[0]]):
        in_finger = -g.base_depth - 1e-9 <= p[0] <= 0.02 + 1e-9 and 0.03 - 1e-9 <= abs(p[1]) <= 0.04 + 1e-9
        in_palm = (
            -g.base_depth - g.finger_width - 1e-9 <= p[0] <= -g.base_depth + 1e-9 and abs(p[1]) <= 0.04 + 1e-9
        )
        assert (in_finger or in_palm) and abs(p[2]) <= g.height / 2 + 1e-9


def _box_labels(box: trimesh.Trimesh, view: int):
    normal = grasp_views()[view]
    top = np.array([0.0, 0.0, box.extents[2] / 2])
    return label_object(box, voxel_average(dense_mesh(box).vertices), points=(top[None], normal[None]))


def test_table_and_neighbour_collisions():
    box = trimesh.creation.box((0.04, 0.06, 0.03))  # low box: side grasps hit the table
    view_top = int(np.argmax(grasp_views()[:, 2]))
    labels = _box_labels(box, view_top)
    good = (labels.scores > 0) & ~labels.collision
    assert good[0, view_top].any()
    on_table = np.eye(4)
    on_table[2, 3] = 0.015  # resting on z = 0
    alone = scene_collision_labels([labels], on_table[None], box.copy().apply_transform(on_table))[0]
    # top-down grasps (fingertips at most 4 cm below the top at z = 3 cm) collide only when d >= 3 cm
    free_top = ~alone[0, view_top]
    assert free_top[:, :2].any() and not free_top[:, 3].any()
    assert not (free_top & ~good[0, view_top]).any()  # never free where the object labels say no
    # a tall neighbour right next to the 6 cm faces blocks the grasps that close across them
    wall = trimesh.creation.box((0.10, 0.005, 0.10))
    wall.apply_translation([0.0, 0.035, 0.05])
    scene = trimesh.util.concatenate([box.copy().apply_transform(on_table), wall])
    crowded = scene_collision_labels([labels], on_table[None], scene)[0]
    rot = views_to_rotation(-grasp_views()[view_top], np.arange(12) * np.pi / 12)
    across_y = np.abs(rot[:, 1, 1]) > 0.9  # closing roughly along world y (towards the wall)
    assert free_top[across_y].any() and not (~crowded[0, view_top][across_y]).any()
    assert (crowded >= alone).all()  # adding an object only adds collisions
