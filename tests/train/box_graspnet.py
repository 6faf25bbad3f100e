"""A hand-made GraspNet-layout dataset: one box on a table, written with GraspNetWriter.

Camera 0 sits 0.25 m in front of and 0.55 m above the table origin and looks at it (x right, y down,
z forward), so the box's top and front faces are visible. Depth and the label image are ray-cast
(trimesh) against the box (object id 0, 0.06 × 0.08 × 0.05 m, standing at the table origin) and a table
slab. Label points sit on the top face and the upper rims of the sides; their μ grid is drawn from a
seeded generator: ~8 % of the (view, angle, depth) entries are grasps with μ ∈ {0.2, 0.4, 0.6, 0.8},
width 0.06 m; one in ten of those collides with the scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.geometry.camera import CameraIntrinsics

WIDTH, HEIGHT = 224, 128
INTRINSICS = CameraIntrinsics(fx=200.0, fy=200.0, cx=111.5, cy=63.5, width=WIDTH, height=HEIGHT)
CAMERA_POSITION_M = np.array([0.0, -0.25, 0.55])
"""Camera centre in the table frame (z up, table top at z = 0)."""
BOX_SIZE_M = (0.06, 0.08, 0.05)
TABLE_SIZE_M = (1.0, 1.0, 0.02)
OBJECT_ID = 0
SCENE_ID = 0
LABEL_POINTS = 48
GRID = (300, 12, 4)
GRASP_SHARE = 0.08
LABEL_WIDTH_M = 0.06


def camera_to_table() -> np.ndarray:
    """(4, 4) camera 0 → table: looking from CAMERA_POSITION_M at the table origin."""
    z = -CAMERA_POSITION_M / np.linalg.norm(CAMERA_POSITION_M)
    x = np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    out = np.eye(4)
    out[:3, :3] = np.stack([x, y, z], axis=1)
    out[:3, 3] = CAMERA_POSITION_M
    return out


CAM0_WRT_TABLE = camera_to_table()


def box_pose_in_camera() -> np.ndarray:
    """Object (box centre) → camera 0."""
    obj_to_table = np.eye(4)
    obj_to_table[2, 3] = BOX_SIZE_M[2] / 2
    return np.linalg.inv(CAM0_WRT_TABLE) @ obj_to_table


def render(with_object: bool, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rgb uint8, depth uint16 mm, label int32) ray-cast from camera 0."""
    rng = np.random.default_rng(seed)
    table = trimesh.creation.box(TABLE_SIZE_M)
    table.apply_translation([0.0, 0.0, -TABLE_SIZE_M[2] / 2])
    meshes = [table]
    if with_object:
        box = trimesh.creation.box(BOX_SIZE_M)
        box.apply_translation([0.0, 0.0, BOX_SIZE_M[2] / 2])
        meshes.append(box)
    scene = trimesh.util.concatenate(meshes)
    v, u = np.indices((HEIGHT, WIDTH), dtype=np.float64)
    rays_cam = np.stack(
        [(u - INTRINSICS.cx) / INTRINSICS.fx, (v - INTRINSICS.cy) / INTRINSICS.fy, np.ones_like(u)], -1
    ).reshape(-1, 3)
    t = CAM0_WRT_TABLE
    origins = np.repeat(t[None, :3, 3], len(rays_cam), axis=0)
    hits, ray_idx, tri_idx = scene.ray.intersects_location(
        origins, rays_cam @ t[:3, :3].T, multiple_hits=False
    )
    depth = np.zeros(HEIGHT * WIDTH)
    label = np.zeros(HEIGHT * WIDTH, dtype=np.int32)
    hits_cam = (hits - t[:3, 3]) @ t[:3, :3]  # table → camera
    depth[ray_idx] = hits_cam[:, 2]
    label[ray_idx] = np.where(tri_idx >= len(table.faces), OBJECT_ID + 1, 0)
    depth, label = depth.reshape(HEIGHT, WIDTH), label.reshape(HEIGHT, WIDTH)
    rgb = np.where(label[..., None] > 0, np.array([200, 60, 40]), np.array([110, 110, 110]))
    rgb = np.clip(rgb + rng.integers(-8, 8, rgb.shape), 0, 255).astype(np.uint8)
    return rgb, np.round(depth * 1000).astype(np.uint16), label


def box_labels(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    sx, sy, sz = (s / 2 for s in BOX_SIZE_M)
    top = np.stack([rng.uniform(-sx, sx, 32), rng.uniform(-sy, sy, 32), np.full(32, sz)], 1)
    rim_x = np.stack(
        [np.sign(rng.uniform(-1, 1, 8)) * sx, rng.uniform(-sy, sy, 8), np.full(8, sz - 0.005)], 1
    )
    rim_y = np.stack(
        [rng.uniform(-sx, sx, 8), np.sign(rng.uniform(-1, 1, 8)) * sy, np.full(8, sz - 0.005)], 1
    )
    points = np.concatenate([top, rim_x, rim_y]).astype(np.float32)
    shape = (LABEL_POINTS, *GRID)
    grasp = rng.random(shape) < GRASP_SHARE
    scores = np.where(grasp, rng.choice([0.2, 0.4, 0.6, 0.8], size=shape), -1.0).astype(np.float32)
    offsets = np.zeros((*shape, 3), dtype=np.float32)
    offsets[..., 0] = (np.arange(GRID[1]) * np.pi / GRID[1])[None, None, :, None]
    offsets[..., 1] = ((np.arange(GRID[2]) + 1) * 0.01)[None, None, None, :]
    offsets[..., 2] = LABEL_WIDTH_M
    collision = np.zeros(shape, dtype=bool)
    scene_collision = grasp & (rng.random(shape) < 0.1)
    return {
        "points": points,
        "offsets": offsets,
        "scores": scores,
        "collision": collision,
        "scene_collision": scene_collision,
    }


def write_box_dataset(root: Path, frames: int = 1, with_object: bool = True) -> Path:
    """Write the dataset (scene 0 with ``frames`` identical-pose frames; splits train = test_seen = [0])."""
    writer = GraspNetWriter(root, "realsense")
    mesh = trimesh.creation.box(BOX_SIZE_M)
    writer.write_model(OBJECT_ID, mesh, textured=mesh)
    lab = box_labels()
    writer.write_grasp_label(OBJECT_ID, lab["points"], lab["offsets"], lab["scores"], lab["collision"])
    writer.write_scene(
        SCENE_ID, [OBJECT_ID], INTRINSICS.matrix, np.stack([np.eye(4)] * frames), CAM0_WRT_TABLE
    )
    writer.write_collision_label(SCENE_ID, [lab["scene_collision"]])
    for ann in range(frames):
        rgb, depth, label = render(with_object, seed=ann)
        writer.write_frame(SCENE_ID, ann, rgb, depth, label, {OBJECT_ID: box_pose_in_camera()}, INTRINSICS)
    writer.write_splits({"train": [SCENE_ID], "test_seen": [SCENE_ID]})
    return Path(root)
