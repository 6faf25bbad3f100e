"""Paths of the GraspNet-1Billion on-disk layout (reference A.1), shared by the reader and the writer.

::

    ROOT/
      splits.json                                   (optional, edgegrasp extension)
      scenes/scene_XXXX/object_id_list.txt
      scenes/scene_XXXX/<camera>/{rgb,depth,label}/NNNN.png, meta/NNNN.mat, annotations/NNNN.xml
      scenes/scene_XXXX/<camera>/{camK,camera_poses,cam0_wrt_table}.npy
      models/NNN/{nontextured.ply,textured.obj,textured.sdf}
      grasp_label/NNN_labels.npz
      collision_label/scene_XXXX/collision_labels.npz
    DUMP/scene_XXXX/<camera>/NNNN.npy               (grasp dumps for evaluation)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partialmethod
from pathlib import Path

from edgegrasp.errors import InputError

CAMERAS = ("realsense", "kinect")
"""The two GraspNet-1Billion cameras; other names are allowed for self-made data."""
SPLITS_FILE = "splits.json"


def scene_name(scene_id: int) -> str:
    """``scene_XXXX`` (4 digits, as in GraspNet)."""
    return f"scene_{_check_id(scene_id, 'scene_id'):04d}"


def frame_name(ann_id: int) -> str:
    """``NNNN`` (4 digits; frame / annotation id)."""
    return f"{_check_id(ann_id, 'ann_id'):04d}"


def object_name(obj_id: int) -> str:
    """``NNN`` (3 digits; object id as in ``models/`` and ``grasp_label/``)."""
    return f"{_check_id(obj_id, 'obj_id'):03d}"


def _check_id(value: int, what: str) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < 0:
        raise InputError(f"{what} must be a non-negative integer, got {value!r}")
    return int(value)


def dump_path(dump_root: str | Path, scene_id: int, camera: str, ann_id: int) -> Path:
    """Where graspnetAPI's evaluator reads a frame's grasps: ``dump_root/scene_XXXX/<camera>/NNNN.npy``."""
    return Path(dump_root) / scene_name(scene_id) / camera / f"{frame_name(ann_id)}.npy"


@dataclass(frozen=True)
class GraspNetLayout:
    """File paths of one dataset root and camera. Pure path arithmetic; touches no file."""

    root: Path
    camera: str = "realsense"

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))
        if not self.camera or "/" in self.camera:
            raise InputError(f"camera must be a plain folder name (e.g. 'realsense'), got {self.camera!r}")

    # ---------------------------------------------------------------- scene level
    @property
    def scenes_dir(self) -> Path:
        return self.root / "scenes"

    def scene_dir(self, scene_id: int) -> Path:
        return self.scenes_dir / scene_name(scene_id)

    def object_id_list(self, scene_id: int) -> Path:
        return self.scene_dir(scene_id) / "object_id_list.txt"

    def camera_dir(self, scene_id: int) -> Path:
        return self.scene_dir(scene_id) / self.camera

    def camera_file(self, scene_id: int, name: str) -> Path:
        """A file of one scene's camera folder (``camK.npy``, ``camera_poses.npy``, …)."""
        return self.camera_dir(scene_id) / name

    camk = partialmethod(camera_file, name="camK.npy")
    camera_poses = partialmethod(camera_file, name="camera_poses.npy")
    cam0_wrt_table = partialmethod(camera_file, name="cam0_wrt_table.npy")

    # ---------------------------------------------------------------- frame level
    def frame_file(self, scene_id: int, ann_id: int, kind: str) -> Path:
        """``kind`` in rgb, depth, label (png), meta (mat), annotations (xml)."""
        suffix = FRAME_KINDS.get(kind)
        if suffix is None:
            raise InputError(f"unknown frame file kind {kind!r}; known: {sorted(FRAME_KINDS)}")
        return self.camera_dir(scene_id) / kind / f"{frame_name(ann_id)}{suffix}"

    # One accessor per frame file kind: ``layout.rgb(scene_id, ann_id)`` is ``frame_file(…, "rgb")``.
    rgb = partialmethod(frame_file, kind="rgb")
    depth = partialmethod(frame_file, kind="depth")
    label = partialmethod(frame_file, kind="label")
    meta = partialmethod(frame_file, kind="meta")
    annotation = partialmethod(frame_file, kind="annotations")

    # ---------------------------------------------------------------- objects and labels
    def model_dir(self, obj_id: int) -> Path:
        return self.root / "models" / object_name(obj_id)

    def model_file(self, obj_id: int, name: str) -> Path:
        """A file of one object's model folder (``nontextured.ply``, ``textured.obj``, …)."""
        return self.model_dir(obj_id) / name

    model_ply = partialmethod(model_file, name="nontextured.ply")
    model_obj = partialmethod(model_file, name="textured.obj")
    model_sdf = partialmethod(model_file, name="textured.sdf")

    def grasp_label(self, obj_id: int) -> Path:
        return self.root / "grasp_label" / f"{object_name(obj_id)}_labels.npz"

    def collision_label(self, scene_id: int) -> Path:
        return self.root / "collision_label" / scene_name(scene_id) / "collision_labels.npz"

    @property
    def splits(self) -> Path:
        return self.root / SPLITS_FILE


FRAME_KINDS = {"rgb": ".png", "depth": ".png", "label": ".png", "meta": ".mat", "annotations": ".xml"}
"""Per-frame sub-folders of ``scenes/scene_XXXX/<camera>/`` and their file suffixes."""
