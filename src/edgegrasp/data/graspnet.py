"""GraspNet-1Billion reader (layout: ``edgegrasp.data.layout``) and ``read_frame``, the single-frame entry.

``GraspNetDataset`` is lazy: opening it reads nothing but the root folder (and ``splits.json`` when
splits are asked for). Grasp and collision labels are loaded on demand and kept in a bounded LRU cache.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import trimesh

from edgegrasp.data.annotations import read_annotations
from edgegrasp.data.frame import RGBDFrame
from edgegrasp.data.grasp_labels import (
    DEFAULT_FRICTION_THRESHOLD,
    ObjectGraspLabels,
    label_grasps,
    read_collision_labels,
    read_grasp_labels,
)
from edgegrasp.data.images import image_size, read_depth, read_label, read_mask, read_rgb
from edgegrasp.data.layout import GraspNetLayout, dump_path
from edgegrasp.data.meta import FrameMeta, read_meta, resolve_depth_scale
from edgegrasp.data.sdf_file import SdfGrid, read_sdf
from edgegrasp.data.splits import default_splits, read_splits, select_split
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.geometry.camera import CameraIntrinsics, depth_to_metres
from edgegrasp.geometry.workspace import workspace_mask_from_segmentation
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.utils.caches import InstanceCaches
from edgegrasp.utils.npy import read_npy

__all__ = ["GraspNetDataset", "dump_path", "read_frame"]

GRASPNET_IMAGE_SIZE = (1280, 720)
"""(width, height) of GraspNet-1Billion images; used for intrinsics when a frame has no image on disk."""
LABEL_CACHE_SIZE = 10
"""Objects whose grasp labels stay in memory: a GraspNet scene holds ~10 objects, so a scene's frames reuse
them. Memory: ~0.85 GB per object at Np ≈ 3.5k as float32 (Np · 14400 · 4 values + bools)."""
COLLISION_CACHE_SIZE = 4
"""Scenes whose collision labels stay in memory."""
PoseSource = Literal["meta", "xml"]


class GraspNetDataset(InstanceCaches):
    """Read access to a dataset in the GraspNet-1Billion layout, for one camera.

    Frames: object poses, intrinsics and depth units come from ``meta/NNNN.mat`` (or the XML annotations
    for poses when asked). All transforms are (4, 4) float64, metres.
    """

    def __init__(
        self,
        root: str | Path,
        camera: str = "realsense",
        label_cache_size: int = LABEL_CACHE_SIZE,
        collision_cache_size: int = COLLISION_CACHE_SIZE,
    ) -> None:
        self.layout = GraspNetLayout(Path(root), camera)
        if not self.layout.root.is_dir():
            raise DatasetError(f"dataset root not found (or not a folder): {self.layout.root}")
        # per-instance bounded LRU caches (functools: a well-kept library), rebuilt empty when unpickled
        self.add_cache("_grasp_labels", "_read_grasp_labels", label_cache_size)
        self.add_cache("_collision_labels", "_read_collision_labels", collision_cache_size)
        self._splits: dict[str, list[int]] | None = None

    @property
    def root(self) -> Path:
        return self.layout.root

    @property
    def camera(self) -> str:
        return self.layout.camera

    def __repr__(self) -> str:
        return f"GraspNetDataset({str(self.root)!r}, camera={self.camera!r})"

    # ------------------------------------------------------------------ splits and ids
    def splits(self) -> dict[str, list[int]]:
        """``{split: scene ids}`` from ``splits.json`` (with derived ``test`` / ``all``), else GraspNet's."""
        if self._splits is None:
            path = self.layout.splits
            self._splits = read_splits(path) if path.is_file() else default_splits()
        return {name: list(ids) for name, ids in self._splits.items()}

    def scene_ids(self, split: str = "all") -> list[int]:
        """Scene ids of ``split``; ``SplitError`` (listing the known names) when unknown."""
        return select_split(self.splits(), split)

    def scenes_on_disk(self) -> list[int]:
        """Ids of the ``scenes/scene_XXXX`` folders present."""
        if not self.layout.scenes_dir.is_dir():
            return []
        return sorted(
            int(p.name[len("scene_") :])
            for p in self.layout.scenes_dir.glob("scene_*")
            if p.is_dir() and p.name[len("scene_") :].isdigit()
        )

    def ann_ids(self, scene_id: int) -> list[int]:
        """Frame ids on disk for this camera (from ``meta/``, else ``depth/`` or ``rgb/``), sorted."""
        cam_dir = self.layout.camera_dir(scene_id)
        if not cam_dir.is_dir():
            raise DatasetError(f"scene camera folder not found: {cam_dir}")
        for kind, pattern in (("meta", "*.mat"), ("depth", "*.png"), ("rgb", "*.png")):
            folder = cam_dir / kind
            ids = sorted(int(p.stem) for p in folder.glob(pattern) if p.stem.isdigit())
            if ids:
                return ids
        return []

    def expected_ann_ids(self, scene_id: int) -> list[int]:
        """Frame ids the scene should have for this camera: one per pose in ``camera_poses.npy``.

        GraspNet's writer (and ``edgegrasp synth``) writes the camera poses before any frame, so a scene
        whose frames were lost (an interrupted job, a partial copy) still says how many it should hold.

        Raises:
            DatasetError: ``camera_poses.npy`` is missing or malformed (the path is named).
        """
        return list(range(self.camera_poses(scene_id).shape[0]))

    def object_ids(self, scene_id: int) -> list[int]:
        """0-based object ids of the scene, in ``object_id_list.txt`` order (= collision label order)."""
        path = self.layout.object_id_list(scene_id)
        if not path.is_file():
            raise DatasetError(f"object id list not found: {path}")
        try:
            return [int(line) for line in path.read_text().split()]
        except ValueError as exc:
            raise DatasetError(f"{path}: expected one integer object id per line ({exc})") from exc

    # ------------------------------------------------------------------ per frame
    def meta(self, scene_id: int, ann_id: int) -> FrameMeta:
        """The parsed ``meta/NNNN.mat``."""
        return read_meta(self.layout.meta(scene_id, ann_id))

    def image_size(self, scene_id: int, ann_id: int) -> tuple[int, int]:
        """(width, height) from the depth or rgb PNG header, else GraspNet's 1280 × 720."""
        for path in (self.layout.depth(scene_id, ann_id), self.layout.rgb(scene_id, ann_id)):
            if path.is_file():
                return image_size(path)
        return GRASPNET_IMAGE_SIZE

    def intrinsics(self, scene_id: int, ann_id: int) -> CameraIntrinsics:
        """The frame's intrinsics (``meta`` ``intrinsic_matrix``; image size from the PNGs)."""
        width, height = self.image_size(scene_id, ann_id)
        path = self.layout.meta(scene_id, ann_id)
        try:
            return CameraIntrinsics.from_matrix(self.meta(scene_id, ann_id).intrinsic_matrix, width, height)
        except InputError as exc:
            raise DatasetError(f"{path}: {exc}") from exc

    def frame(self, scene_id: int, ann_id: int) -> RGBDFrame:
        """RGB, metric depth (``factor_depth`` from meta), intrinsics and the label image of one frame."""
        meta = self.meta(scene_id, ann_id)
        rgb_path, depth_path = self.layout.rgb(scene_id, ann_id), self.layout.depth(scene_id, ann_id)
        label_path = self.layout.label(scene_id, ann_id)
        rgb, raw, label = read_rgb(rgb_path), read_depth(depth_path), read_label(label_path)
        _check_same_size({rgb_path: rgb.shape, depth_path: raw.shape, label_path: label.shape})
        try:
            k = CameraIntrinsics.from_matrix(meta.intrinsic_matrix, raw.shape[1], raw.shape[0])
        except InputError as exc:
            meta_path = self.layout.meta(scene_id, ann_id)
            raise DatasetError(f"{meta_path}: key 'intrinsic_matrix': {exc}") from exc
        depth = depth_to_metres(raw, meta.factor_depth, name=str(depth_path))
        return RGBDFrame(rgb=rgb, depth=depth, intrinsics=k, label=label)

    def object_poses(self, scene_id: int, ann_id: int, source: PoseSource = "meta") -> dict[int, np.ndarray]:
        """``{object id: (4, 4) float64 object → this camera}`` from ``meta`` (default) or the ``xml``."""
        if source == "meta":
            return self.meta(scene_id, ann_id).pose_dict()
        if source == "xml":
            return {a.obj_id: a.pose for a in read_annotations(self.layout.annotation(scene_id, ann_id))}
        raise InputError(f"pose source must be 'meta' or 'xml', got {source!r}")

    def workspace_mask(self, scene_id: int, ann_id: int, frame: RGBDFrame | None = None) -> np.ndarray:
        """(H, W) bool GraspNet workspace mask of one frame (``geometry.workspace``; foreground box from
        pixels with depth, grown by 2 cm in the table frame, AND depth > 0).

        ``frame``: that frame as the caller has read it already (``self.frame(scene_id, ann_id)``), so
        that its images are not read again; None reads it.
        """
        frame = self.frame(scene_id, ann_id) if frame is None else frame
        cam_to_table = self.cam0_wrt_table(scene_id) @ self.camera_pose(scene_id, ann_id)
        return workspace_mask_from_segmentation(frame.point_map(), frame.label, cam_to_table)

    # ------------------------------------------------------------------ per scene
    def camera_poses(self, scene_id: int) -> np.ndarray:
        """(F, 4, 4) float64: camera of frame k in the frame-0 camera's frame."""
        return _load_transforms(self.layout.camera_poses(scene_id), stacked=True)

    def camera_pose(self, scene_id: int, ann_id: int) -> np.ndarray:
        """(4, 4) float64 camera of frame ``ann_id`` in the frame-0 camera's frame."""
        poses = self.camera_poses(scene_id)
        if not 0 <= ann_id < poses.shape[0]:
            raise DatasetError(
                f"{self.layout.camera_poses(scene_id)}: holds {poses.shape[0]} poses, "
                f"no entry for frame {ann_id}"
            )
        return poses[ann_id]

    def cam0_wrt_table(self, scene_id: int) -> np.ndarray:
        """(4, 4) float64 frame-0 camera in the table frame (z up, table top at z = 0)."""
        return _load_transforms(self.layout.cam0_wrt_table(scene_id), stacked=False)

    def camk(self, scene_id: int) -> np.ndarray:
        """(3, 3) float64 ``camK.npy``."""
        path = self.layout.camk(scene_id)
        k = _load_npy(path)
        if k.shape != (3, 3):
            raise DatasetError(f"{path}: expected a (3, 3) intrinsic matrix, got shape {k.shape}")
        return k.astype(np.float64)

    # ------------------------------------------------------------------ objects
    def model_mesh(self, obj_id: int) -> trimesh.Trimesh:
        """``models/NNN/nontextured.ply`` as a mesh, vertices as stored (no merging), model frame."""
        path = self.layout.model_ply(obj_id)
        mesh = _load_geometry(path)
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise DatasetError(f"{path}: holds a point cloud, not a triangle mesh (use model_points)")
        return mesh

    def model_points(self, obj_id: int) -> np.ndarray:
        """(N, 3) float64 vertices of ``nontextured.ply`` (what graspnetAPI's evaluator uses), model frame."""
        geometry = _load_geometry(self.layout.model_ply(obj_id))
        return np.asarray(geometry.vertices, dtype=np.float64)

    def model_sdf(self, obj_id: int) -> SdfGrid:
        """``models/NNN/textured.sdf``."""
        return read_sdf(self.layout.model_sdf(obj_id))

    def grasp_labels(self, obj_id: int) -> ObjectGraspLabels:
        """``grasp_label/NNN_labels.npz`` (cached; float16 files come back as float32)."""
        return self._grasp_labels(int(obj_id))

    def collision_labels(self, scene_id: int) -> list[np.ndarray]:
        """Per object (object_id_list order): (Np_i, 300, 12, 4) bool scene collisions (cached)."""
        return self._collision_labels(int(scene_id))

    def _read_grasp_labels(self, obj_id: int) -> ObjectGraspLabels:
        return read_grasp_labels(self.layout.grasp_label(obj_id))

    def _read_collision_labels(self, scene_id: int) -> list[np.ndarray]:
        return read_collision_labels(self.layout.collision_label(scene_id))

    def load_grasps(
        self,
        scene_id: int,
        ann_id: int,
        fric_coef_thresh: float = DEFAULT_FRICTION_THRESHOLD,
        pose_source: PoseSource = "meta",
    ) -> GraspSet:
        """All label grasps of a frame in its camera frame (graspnetAPI ``loadGrasp(format='6d')``).

        Objects in ``object_id_list.txt`` order; per object the entries with ``0 < μ ≤ fric_coef_thresh``
        and no scene collision; score ``1.1 − μ``, height 0.02 m. See ``grasp_labels.label_grasps``.
        """
        obj_ids = self.object_ids(scene_id)
        poses = self.object_poses(scene_id, ann_id, pose_source)
        collisions = self.collision_labels(scene_id)
        coll_path = self.layout.collision_label(scene_id)
        if len(collisions) != len(obj_ids):
            raise DatasetError(
                f"{coll_path}: holds {len(collisions)} arrays but {self.layout.object_id_list(scene_id)} "
                f"lists {len(obj_ids)} objects"
            )
        sets = []
        for obj_id, collision in zip(obj_ids, collisions):
            if obj_id not in poses:
                raise DatasetError(
                    f"frame {ann_id} of scene {scene_id} has no {pose_source} pose for object {obj_id}"
                )
            labels = self.grasp_labels(obj_id)
            if collision.shape != labels.scores.shape:
                raise DatasetError(
                    f"{coll_path}: the array of object {obj_id} has shape {collision.shape}, but "
                    f"{self.layout.grasp_label(obj_id)} has {labels.scores.shape}"
                )
            sets.append(label_grasps(labels, collision, poses[obj_id], obj_id, fric_coef_thresh))
        return GraspSet.concatenate(sets) if sets else GraspSet.empty()


def _check_same_size(shapes: dict[Path, tuple[int, ...]]) -> None:
    sizes = {path: shape[:2] for path, shape in shapes.items()}
    if len(set(sizes.values())) > 1:
        text = ", ".join(f"{p} is {s[1]}x{s[0]}" for p, s in sizes.items())
        raise InputError(f"image sizes differ (W x H): {text}")


def _load_npy(path: Path) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f"file not found: {path}")
    return read_npy(path, DatasetError)


def _load_transforms(path: Path, stacked: bool) -> np.ndarray:
    a = _load_npy(path)
    expected_ndim = 3 if stacked else 2
    if a.ndim != expected_ndim or a.shape[-2:] != (4, 4):
        expected = "(F, 4, 4)" if stacked else "(4, 4)"
        raise DatasetError(f"{path}: expected {expected} transforms, got shape {a.shape}")
    return a.astype(np.float64)


def _load_geometry(path: Path) -> trimesh.Trimesh | trimesh.PointCloud:
    """A ply as stored: a mesh, or a point cloud (GraspNet's evaluator only needs vertices); no merging."""
    if not path.is_file():
        raise DatasetError(f"model file not found: {path}")
    try:
        geometry = trimesh.load(path, process=False)  # force="mesh" would drop a point cloud's vertices
    except Exception as exc:  # trimesh raises many types for bad files
        raise DatasetError(f"{path}: cannot be read as a mesh ({exc})") from exc
    if isinstance(geometry, trimesh.Scene):
        parts = list(geometry.geometry.values())
        geometry = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)
    if not isinstance(geometry, (trimesh.Trimesh, trimesh.PointCloud)) or len(geometry.vertices) == 0:
        raise DatasetError(f"{path}: holds no vertices")
    return geometry


def read_frame(
    rgb_path: str | Path,
    depth_path: str | Path,
    meta_or_intrinsics_path: str | Path,
    mask_path: str | Path | None = None,
    depth_scale: float | None = None,
) -> RGBDFrame:
    """One RGB-D frame from a user's camera (or a GraspNet frame), as an ``RGBDFrame``.

    Args:
        rgb_path: 8-bit colour image (PNG/JPEG).
        depth_path: 16-bit PNG, or ``.npy`` (H, W) raw depth.
        meta_or_intrinsics_path: GraspNet ``meta.mat`` (``intrinsic_matrix``), ``.json`` (fx, fy, cx, cy,
            width, height) or a 3×3 ``.npy``. When the file carries an image size, the images must match it.
        mask_path: optional workspace mask image (nonzero = inside).
        depth_scale: raw depth units per metre (1000 = millimetres, 1 = metres); None = the
            ``factor_depth`` of a ``meta.mat``, else 1000. Given with a ``meta.mat``, it must match.
    Returns:
        RGBDFrame with depth in metres (float32, 0 = no reading) and no label.
    Raises:
        DatasetError: a file is missing or unreadable (the path is named).
        InputError: sizes disagree, or the depth does not look like ``depth_scale`` units.
    """
    rgb_path, depth_path = Path(rgb_path), Path(depth_path)
    rgb = read_rgb(rgb_path)
    raw = _read_depth_any(depth_path)
    _check_same_size({rgb_path: rgb.shape, depth_path: raw.shape})
    height, width = raw.shape
    k_path = Path(meta_or_intrinsics_path)
    if not k_path.is_file():
        raise DatasetError(f"intrinsics file not found: {k_path}")
    intrinsics = CameraIntrinsics.load(k_path, width=width, height=height)
    try:
        intrinsics.check_image(raw.shape, f"depth image {depth_path}")
    except InputError as exc:
        raise InputError(f"{exc} (from {k_path})") from exc
    scale = resolve_depth_scale(depth_scale, k_path)
    depth = depth_to_metres(raw, scale, name=str(depth_path))
    mask = None
    if mask_path is not None:
        mask = read_mask(mask_path)
        _check_same_size({depth_path: raw.shape, Path(mask_path): mask.shape})
    return RGBDFrame(rgb=rgb, depth=depth, intrinsics=intrinsics, mask=mask)


def _read_depth_any(path: Path) -> np.ndarray:
    if path.suffix.lower() == ".npy":
        a = _load_npy(path)
        if a.ndim != 2:
            raise InputError(f"{path}: depth must be a (H, W) array, got shape {a.shape}")
        return a
    return read_depth(path)
