"""GraspNet-1Billion writer: the layout of ``edgegrasp.data.layout``, files that graspnetAPI reads.

Every file is written atomically (temp file in the same folder, then ``os.replace``); folders are
created as needed. Objects are written in the scene's ``object_id_list.txt`` order wherever graspnetAPI
pairs entries by position (meta ``cls_indexes``, XML ``<obj>``, collision ``arr_i``).
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.data.annotations import (
    ObjectAnnotation,
    default_object_name,
    default_object_path,
    write_annotations,
)
from edgegrasp.data.grasp_labels import (
    ObjectGraspLabels,
    check_collision_array,
    write_collision_labels,
    write_grasp_labels,
)
from edgegrasp.data.images import write_depth, write_label, write_rgb
from edgegrasp.data.layout import GraspNetLayout
from edgegrasp.data.meta import GRASPNET_FACTOR_DEPTH, check_rigid, write_meta
from edgegrasp.data.sdf_file import SdfGrid, write_sdf
from edgegrasp.data.splits import validate_splits
from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics, depth_to_metres
from edgegrasp.utils.atomic import write_bytes_atomic, write_text_atomic


class GraspNetWriter:
    """Writes a dataset in the GraspNet-1Billion layout for one camera."""

    def __init__(self, root: str | Path, camera: str = "realsense") -> None:
        self.layout = GraspNetLayout(Path(root), camera)

    @property
    def root(self) -> Path:
        return self.layout.root

    # ------------------------------------------------------------------ objects
    def write_model(
        self, obj_id: int, mesh: trimesh.Trimesh, textured: trimesh.Trimesh | None = None
    ) -> Path:
        """``models/NNN/nontextured.ply`` (binary PLY, vertices as given) [+ ``textured.obj``, geometry only].

        Returns the model folder.
        """
        for what, m in (("mesh", mesh), ("textured", textured)):
            if m is not None and (not isinstance(m, trimesh.Trimesh) or len(m.vertices) == 0):
                raise InputError(f"write_model({obj_id}): {what} must be a non-empty trimesh.Trimesh")
        write_bytes_atomic(self.layout.model_ply(obj_id), mesh.export(file_type="ply"))
        if textured is not None:
            obj_text = trimesh.exchange.obj.export_obj(textured, include_texture=False)
            write_text_atomic(self.layout.model_obj(obj_id), obj_text)
        return self.layout.model_dir(obj_id)

    def write_sdf(self, obj_id: int, grid: np.ndarray, origin: np.ndarray, voxel_size: float) -> Path:
        """``models/NNN/textured.sdf`` in SDFGen text format.

        Args:
            grid: (nx, ny, nz) signed distances, metres, negative inside.
            origin: (3,) position of grid point (0, 0, 0), metres, model frame.
            voxel_size: grid spacing, metres.
        """
        return write_sdf(self.layout.model_sdf(obj_id), SdfGrid(grid, origin, voxel_size))

    def write_grasp_label(
        self, obj_id: int, points: np.ndarray, offsets: np.ndarray, scores: np.ndarray, collision: np.ndarray
    ) -> Path:
        """``grasp_label/NNN_labels.npz``: points (Np, 3), offsets (Np, 300, 12, 4, 3) [angle, depth, width],
        scores (Np, 300, 12, 4) μ (−1 = none), collision (Np, 300, 12, 4) bool; floats stored as float32."""
        labels = ObjectGraspLabels(points, offsets, scores, collision)
        return write_grasp_labels(self.layout.grasp_label(obj_id), labels)

    def write_collision_label(self, scene_id: int, arrays: list[np.ndarray]) -> Path:
        """``collision_label/scene_XXXX/collision_labels.npz``: ``arr_i`` = (Np_i, 300, 12, 4) bool scene
        collisions of the i-th object of ``object_id_list.txt``."""
        path = self.layout.collision_label(scene_id)
        obj_list = self.layout.object_id_list(scene_id)
        if obj_list.is_file():
            n = len(obj_list.read_text().split())
            if n != len(arrays):
                raise InputError(
                    f"write_collision_label: {len(arrays)} arrays for the {n} objects in {obj_list}"
                )
        checked = [check_collision_array(a, f"arrays[{i}]") for i, a in enumerate(arrays)]
        return write_collision_labels(path, checked)

    # ------------------------------------------------------------------ scenes and frames
    def write_scene(
        self,
        scene_id: int,
        object_ids: list[int],
        camK: np.ndarray,  # noqa: N803 (GraspNet's file name)
        camera_poses: np.ndarray,
        cam0_wrt_table: np.ndarray,
    ) -> Path:
        """``object_id_list.txt``, and ``camK.npy``, ``camera_poses.npy`` (F, 4, 4: camera k in camera 0's
        frame), ``cam0_wrt_table.npy`` (4, 4) in the camera folder. Returns the scene folder."""
        ids = [int(i) for i in object_ids]
        if len(set(ids)) != len(ids) or any(i < 0 for i in ids):
            raise InputError(f"write_scene: object ids must be distinct non-negative integers, got {ids}")
        k = np.asarray(camK, dtype=np.float64)
        if k.shape != (3, 3):
            raise InputError(f"write_scene: camK must be (3, 3), got {k.shape}")
        poses = np.asarray(camera_poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4) or poses.shape[0] == 0:
            raise InputError(f"write_scene: camera_poses must be (F, 4, 4) with F ≥ 1, got {poses.shape}")
        for i, p in enumerate(poses):
            check_rigid(p, f"camera_poses[{i}]")
        table = check_rigid(cam0_wrt_table, "cam0_wrt_table")
        write_text_atomic(self.layout.object_id_list(scene_id), "".join(f"{i}\n" for i in ids))
        self._save_npy(self.layout.camk(scene_id), k)
        self._save_npy(self.layout.camera_poses(scene_id), poses)
        self._save_npy(self.layout.cam0_wrt_table(scene_id), table)
        return self.layout.scene_dir(scene_id)

    def write_frame(
        self,
        scene_id: int,
        ann_id: int,
        rgb: np.ndarray,
        depth_mm: np.ndarray,
        label: np.ndarray,
        poses: dict[int, np.ndarray],
        intrinsics: CameraIntrinsics,
        factor_depth: float = GRASPNET_FACTOR_DEPTH,
        object_names: dict[int, str] | None = None,
        rgb_writer: Callable[[Path, np.ndarray], object] | None = None,
    ) -> Path:
        """rgb/depth/label PNGs, ``meta/NNNN.mat`` and ``annotations/NNNN.xml`` of one frame.

        Args:
            rgb: (H, W, 3) uint8.
            depth_mm: (H, W) uint16 depth in 1/``factor_depth`` m (millimetres), 0 = no reading.
            label: (H, W) int, 0 background, object id + 1.
            poses: ``{object id: (4, 4) object → this camera}``; when the scene's ``object_id_list.txt``
                exists the keys must be exactly its ids, and they are written in its order.
            intrinsics: camera of the images (size must match).
            factor_depth: depth units per metre.
            object_names: optional ``<obj_name>`` per id (default ``NNN``).
            rgb_writer: ``(path, rgb)`` that writes the colour PNG (default ``images.write_rgb``; synth's
                random look passes a faster encoder of the same image).
        Returns:
            The camera folder of the scene.
        """
        rgb, depth, label = np.asarray(rgb), np.asarray(depth_mm), np.asarray(label)
        if depth.dtype != np.uint16:
            raise InputError(
                f"write_frame: depth_mm must be uint16 in units of 1/{factor_depth:g} m (millimetres), got "
                f"{depth.dtype}; convert metres with np.round(depth_m * {factor_depth:g}).astype(np.uint16)"
            )
        # unit check only (raises when the values look like metres)
        depth_to_metres(depth, factor_depth, name=f"depth_mm of scene {scene_id} frame {ann_id}")
        for what, a in (("rgb", rgb), ("depth_mm", depth), ("label", label)):
            intrinsics.check_image(a.shape, f"write_frame {what}")
        ordered = self._ordered_poses(scene_id, poses)
        if label.size and label.max() > 0:
            unknown = sorted({int(v) - 1 for v in np.unique(label[label > 0])} - set(ordered))
            if unknown:
                raise InputError(f"write_frame: label image has object id(s) {unknown} without a pose")
        names = object_names or {}
        (rgb_writer or write_rgb)(self.layout.rgb(scene_id, ann_id), rgb)
        write_depth(self.layout.depth(scene_id, ann_id), depth)
        write_label(self.layout.label(scene_id, ann_id), label)
        write_meta(self.layout.meta(scene_id, ann_id), ordered, intrinsics.matrix, factor_depth)
        annotations = [
            ObjectAnnotation(i, names.get(i, default_object_name(i)), default_object_path(i), pose)
            for i, pose in ordered.items()
        ]
        write_annotations(self.layout.annotation(scene_id, ann_id), annotations)
        return self.layout.camera_dir(scene_id)

    def write_splits(self, splits: dict[str, list[int]]) -> Path:
        """``splits.json`` at the root: ``{split name: [scene ids]}``."""
        checked = validate_splits(splits, "write_splits")
        return write_text_atomic(self.layout.splits, json.dumps(checked, indent=1) + "\n")

    # ------------------------------------------------------------------ helpers
    def _ordered_poses(self, scene_id: int, poses: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
        checked = {int(i): check_rigid(p, f"pose of object {i}") for i, p in poses.items()}
        obj_list = self.layout.object_id_list(scene_id)
        if not obj_list.is_file():
            return checked
        ids = [int(x) for x in obj_list.read_text().split()]
        if set(ids) != set(checked):
            raise InputError(
                f"write_frame: poses are for objects {sorted(checked)} but {obj_list} lists {ids}; "
                "graspnetAPI pairs collision labels with annotations by position, so they must agree"
            )
        return {i: checked[i] for i in ids}

    @staticmethod
    def _save_npy(path: Path, array: np.ndarray) -> Path:
        buf = io.BytesIO()
        np.save(buf, array)
        return write_bytes_atomic(path, buf.getvalue())
