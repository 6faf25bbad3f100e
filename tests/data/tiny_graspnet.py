"""A small hand-made dataset in GraspNet layout: 2 boxes (object ids 3 and 7), scene 2, frames 0, 1.

Label entries are set by hand (everything else has μ = −1):

| object | point | view | angle | depth | μ   | scene collision | kept at μ ≤ 0.4 |
|--------|-------|------|-------|-------|-----|-----------------|-----------------|
| 3      | 0     | 0    | 6     | 2     | 0.2 | no              | yes (worked out in test_load_grasps) |
| 3      | 0     | 17   | 5     | 3     | 0.3 | yes             | no              |
| 3      | 1     | 0    | 0     | 0     | 0.4 | no              | yes (boundary)  |
| 3      | 1     | 1    | 1     | 1     | 0.0 | no              | no (μ must be > 0) |
| 3      | 2     | 299  | 11    | 3     | 0.5 | no              | no              |
| 7      | 2     | 150  | 3     | 1     | 0.1 | no              | yes             |
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.data.grasp_labels import NUM_OFFSETS
from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grid import GRASPNET_GRID

SCENE = 2
OBJECTS = (3, 7)
WIDTH, HEIGHT = 32, 24
INTRINSICS = CameraIntrinsics(fx=30.0, fy=31.0, cx=15.5, cy=11.5, width=WIDTH, height=HEIGHT)
NUM_POINTS = 3
GRID_SHAPE = GRASPNET_GRID.shape
LABEL_WIDTH_M = 0.05
"""Width stored in every label entry (m)."""
ANGLE_STEP = np.pi / 12
DEPTH_STEP_M = 0.01

# (object, point, view, angle, depth, mu, scene collision)
LABEL_ENTRIES = [
    (3, 0, 0, 6, 2, 0.2, False),
    (3, 0, 17, 5, 3, 0.3, True),
    (3, 1, 0, 0, 0, 0.4, False),
    (3, 1, 1, 1, 1, 0.0, False),
    (3, 2, 299, 11, 3, 0.5, False),
    (7, 2, 150, 3, 1, 0.1, False),
]
LABEL_POINTS = {
    3: np.array([[0.01, 0.02, 0.03], [-0.01, 0.0, 0.02], [0.0, -0.02, -0.01]]),
    7: np.array([[0.02, 0.0, 0.0], [0.0, 0.01, 0.0], [-0.015, 0.005, 0.01]]),
}


def rot_z(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def rot_x(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])


def transform(r: np.ndarray, t) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = r, t
    return out


# object -> camera 0; object 3's pose is used in the worked example (Rz(90°), t = (0.1, −0.05, 0.6))
POSES_CAM0 = {
    3: transform(rot_z(90.0), [0.1, -0.05, 0.6]),
    7: transform(rot_x(30.0) @ rot_z(-40.0), [-0.08, 0.03, 0.55]),
}
# camera k in camera 0's frame
CAMERA_POSES = np.stack([np.eye(4), transform(rot_x(20.0) @ rot_z(15.0), [0.05, -0.1, 0.02])])
CAM0_WRT_TABLE = transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.65])  # looking straight down, 0.65 m up


def poses_in_frame(ann: int) -> dict[int, np.ndarray]:
    """Object -> camera ``ann``: inv(camera_poses[ann]) @ (object -> camera 0)."""
    inv = np.linalg.inv(CAMERA_POSES[ann])
    return {i: inv @ POSES_CAM0[i] for i in OBJECTS}


def make_labels(obj_id: int) -> dict[str, np.ndarray]:
    offsets = np.zeros((NUM_POINTS, *GRID_SHAPE, NUM_OFFSETS), dtype=np.float32)
    offsets[..., 0] = (np.arange(GRID_SHAPE[1]) * ANGLE_STEP)[None, None, :, None]
    offsets[..., 1] = ((np.arange(GRID_SHAPE[2]) + 1) * DEPTH_STEP_M)[None, None, None, :]
    offsets[..., 2] = LABEL_WIDTH_M
    scores = np.full((NUM_POINTS, *GRID_SHAPE), -1.0, dtype=np.float32)
    collision = np.zeros((NUM_POINTS, *GRID_SHAPE), dtype=bool)
    scene_collision = np.zeros_like(collision)
    for obj, p, v, a, d, mu, coll in LABEL_ENTRIES:
        if obj == obj_id:
            scores[p, v, a, d] = mu
            scene_collision[p, v, a, d] = coll
    collision[0, 5, 5, 0] = True  # object-only collision: not used by load_grasps
    return {
        "points": LABEL_POINTS[obj_id].astype(np.float32),
        "offsets": offsets,
        "scores": scores,
        "collision": collision,
        "scene_collision": scene_collision,
    }


def make_images(ann: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(100 + ann)
    rgb = rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    depth = rng.integers(300, 65535, (HEIGHT, WIDTH)).astype(np.uint16)  # full uint16 range survives
    depth[:, :WIDTH // 2] = rng.integers(400, 800, (HEIGHT, WIDTH // 2))  # realistic mm on the left half
    depth[rng.random((HEIGHT, WIDTH)) < 0.1] = 0
    label = rng.choice([0, OBJECTS[0] + 1, OBJECTS[1] + 1], size=(HEIGHT, WIDTH)).astype(np.int32)
    return rgb, depth, label


@dataclass(frozen=True)
class TinyDataset:
    root: Path
    meshes: dict[int, trimesh.Trimesh]
    labels: dict[int, dict[str, np.ndarray]]
    images: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]


def build_tiny_dataset(root: Path) -> TinyDataset:
    writer = GraspNetWriter(root, "realsense")
    meshes = {3: trimesh.creation.box((0.04, 0.06, 0.08)), 7: trimesh.creation.box((0.1, 0.03, 0.02))}
    labels = {i: make_labels(i) for i in OBJECTS}
    for i in OBJECTS:
        writer.write_model(i, meshes[i], textured=meshes[i] if i == 3 else None)
        lab = labels[i]
        writer.write_grasp_label(i, lab["points"], lab["offsets"], lab["scores"], lab["collision"])
    writer.write_scene(SCENE, list(OBJECTS), INTRINSICS.matrix, CAMERA_POSES, CAM0_WRT_TABLE)
    writer.write_collision_label(SCENE, [labels[i]["scene_collision"] for i in OBJECTS])
    images = {}
    for ann in (0, 1):
        images[ann] = make_images(ann)
        rgb, depth, label = images[ann]
        writer.write_frame(SCENE, ann, rgb, depth, label, poses_in_frame(ann), INTRINSICS)
    return TinyDataset(root, meshes, labels, images)
