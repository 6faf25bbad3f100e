"""A box and a cylinder on a table, written through ``GraspNetWriter``: the evaluator's test scene.

Table frame: z up, table top at z = 0. Objects (model frame = centred, axis-aligned, z up):

* object 0: box 5 × 8 × 10 cm (x × y × z), centre at table (−0.08, 0, 0.05);
* object 1: cylinder r = 3 cm, h = 12 cm (128 sections, 30 rings), centre at table (0.08, 0, 0.06).

Meshes are refined to edges ≤ 5 mm so that their vertices, voxel-sampled at 8 mm like graspnetAPI
does, are a dense point set (graspnetAPI's empty-grasp test counts them). Frame 0 looks straight down
from 0.5 m; frame 1 is tilted 30° about the table x axis around the scene centre. Depth and label
images (64 × 48) are ray cast. Grasps are built in the table frame with :func:`grasp_row` and moved
to a camera with :func:`to_camera`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grasp_set import GraspSet

SCENE = 0
BOX, CYLINDER = 0, 1
BOX_SIZE = (0.05, 0.08, 0.10)
CYL_RADIUS, CYL_HEIGHT = 0.03, 0.12
CENTRES = {BOX: np.array([-0.08, 0.0, 0.05]), CYLINDER: np.array([0.08, 0.0, 0.06])}
MAX_EDGE = 0.005
CAMERA_HEIGHT = 0.5
TILT_DEG = 30.0
INTRINSICS = CameraIntrinsics(fx=60.0, fy=60.0, cx=31.5, cy=23.5, width=64, height=48)


def box_mesh() -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=BOX_SIZE)
    v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=MAX_EDGE)
    return trimesh.Trimesh(v, f)


def cylinder_mesh(sections: int = 128, rings: int = 30) -> trimesh.Trimesh:
    """Closed cylinder by revolving a profile with vertices along the caps and the wall."""
    r, h = CYL_RADIUS, CYL_HEIGHT
    cap = np.linspace(0.0, r, 7)
    wall = np.linspace(-h / 2, h / 2, rings + 1)
    profile = np.concatenate(
        [
            np.stack([cap, np.full_like(cap, -h / 2)], 1),
            np.stack([np.full(rings - 1, r), wall[1:-1]], 1),
            np.stack([cap[::-1], np.full_like(cap, h / 2)], 1),
        ]
    )
    return trimesh.creation.revolve(profile, sections=sections)


def rot_x(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rotation, translation
    return t


def camera_in_table(tilt_deg: float) -> np.ndarray:
    """(4, 4) camera → table: looking down at the origin from 0.5 m, tilted about the table x axis."""
    down = np.diag([1.0, -1.0, -1.0])  # camera x = table x, camera y = −table y, camera z = −table z
    tilt = rot_x(tilt_deg)
    return make_transform(tilt @ down, tilt @ np.array([0.0, 0.0, CAMERA_HEIGHT]))


@dataclass(frozen=True)
class PrimitiveScene:
    root: Path
    cam_in_table: dict[int, np.ndarray]  # ann id → (4, 4) camera → table
    meshes: dict[int, trimesh.Trimesh]

    def table_to_camera(self, ann: int) -> np.ndarray:
        return np.linalg.inv(self.cam_in_table[ann])


def _render(meshes: dict[int, trimesh.Trimesh], cam_in_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(depth_mm uint16, label int) of the objects and the table plane seen from one camera."""
    parts, owner = [], []
    for obj, mesh in meshes.items():
        posed = mesh.copy()
        posed.apply_translation(CENTRES[obj])
        parts.append(posed)
        owner.append(np.full(len(posed.faces), obj + 1))
    table = trimesh.creation.box(extents=(1.0, 1.0, 0.05))
    table.apply_translation((0.0, 0.0, -0.025))
    parts.append(table)
    owner.append(np.zeros(len(table.faces), dtype=int))
    scene = trimesh.util.concatenate(parts)
    owner = np.concatenate(owner)
    k = INTRINSICS
    v, u = np.indices((k.height, k.width), dtype=np.float64)
    rays_cam = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1).reshape(-1, 3)
    rot, origin = cam_in_table[:3, :3], cam_in_table[:3, 3]
    dirs = rays_cam @ rot.T
    tri, ray, loc = scene.ray.intersects_id(
        np.repeat(origin[None], len(dirs), 0), dirs, multiple_hits=False, return_locations=True
    )
    depth = np.zeros(len(dirs))
    label = np.zeros(len(dirs), dtype=np.int32)
    depth[ray] = ((loc - origin) @ rot)[:, 2]
    label[ray] = owner[tri]
    shape = (k.height, k.width)
    return np.round(depth * 1000).astype(np.uint16).reshape(shape), label.reshape(shape)


def build_primitive_dataset(root: Path, frames: int = 2) -> PrimitiveScene:
    meshes = {BOX: box_mesh(), CYLINDER: cylinder_mesh()}
    writer = GraspNetWriter(root)
    for obj, mesh in meshes.items():
        writer.write_model(obj, mesh)
    cams = {a: camera_in_table(TILT_DEG * a) for a in range(frames)}
    cam0 = cams[0]
    camera_poses = np.stack([np.linalg.inv(cam0) @ cams[a] for a in range(frames)])
    writer.write_scene(SCENE, list(meshes), INTRINSICS.matrix, camera_poses, cam0)
    for ann, cam in cams.items():
        depth, label = _render(meshes, cam)
        poses = {o: np.linalg.inv(cam) @ make_transform(np.eye(3), CENTRES[o]) for o in meshes}
        rgb = np.full((*depth.shape, 3), 128, dtype=np.uint8)
        writer.write_frame(SCENE, ann, rgb, depth, label, poses, INTRINSICS)
    return PrimitiveScene(root=root, cam_in_table=cams, meshes=meshes)


def grasp_row(
    centre: np.ndarray,
    approach: np.ndarray,
    closing: np.ndarray,
    width: float,
    depth: float,
    score: float = 1.0,
) -> np.ndarray:
    """(17,) graspnetAPI row of a grasp given in the table frame (axes need not be exactly orthogonal)."""
    x = np.asarray(approach, float) / np.linalg.norm(approach)
    y = np.asarray(closing, float) - np.dot(closing, x) * x
    y /= np.linalg.norm(y)
    rot = np.stack([x, y, np.cross(x, y)], axis=1)
    return np.concatenate([[score, width, 0.02, depth], rot.reshape(-1), centre, [-1.0]])


def to_camera(rows: np.ndarray, table_to_camera: np.ndarray) -> np.ndarray:
    """Rows from the table frame to a camera frame."""
    g = GraspSet.from_array(np.atleast_2d(rows))
    return g.transformed(table_to_camera).to_array(np.float64)


DOWN = np.array([0.0, 0.0, -1.0])
X_AXIS = np.array([1.0, 0.0, 0.0])


def good_box_grasp(score: float = 1.0) -> np.ndarray:
    """Top-down on the box, closing across its 5 cm side: collision-free, μ = 0.2."""
    top = CENTRES[BOX] + [0, 0, BOX_SIZE[2] / 2]
    return grasp_row(top, DOWN, X_AXIS, width=0.07, depth=0.02, score=score)


def table_collision_grasp(score: float = 1.0) -> np.ndarray:
    """Side grasp of the box 4 mm above the table: the fingers reach into the table."""
    centre = CENTRES[BOX] * [1, 1, 0] + [0, -BOX_SIZE[1] / 2, 0.004]
    return grasp_row(centre, [0, 1.0, 0], X_AXIS, width=0.07, depth=0.02, score=score)


def empty_grasp(score: float = 1.0) -> np.ndarray:
    """Top-down 5 cm above the box: nothing between the fingers."""
    centre = CENTRES[BOX] + [0, 0, BOX_SIZE[2] / 2 + 0.05]
    return grasp_row(centre, DOWN, X_AXIS, width=0.07, depth=0.01, score=score)


def cylinder_offset_grasp(offset: float, score: float = 1.0) -> np.ndarray:
    """Top-down on the cylinder, closing along table x on a line ``offset`` m from the axis (along y)."""
    top = CENTRES[CYLINDER] + [0, offset, CYL_HEIGHT / 2]
    return grasp_row(top, DOWN, X_AXIS, width=0.09, depth=0.03, score=score)
