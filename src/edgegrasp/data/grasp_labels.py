"""GraspNet grasp labels (reference A.6, A.7, B.3): per-object ``grasp_label/NNN_labels.npz``, per-scene
``collision_label/scene_XXXX/collision_labels.npz``, and their expansion into camera-frame grasps with
graspnetAPI's ``GraspNet.loadGrasp(format='6d')`` semantics.

Label grid per grasp point: :data:`~edgegrasp.grasp.grid.GRASPNET_GRID`, 300 approach views
(``approach = -views[v]``) × 12 in-plane angles × 4 depths; ``offsets[..., :]`` = [angle rad, depth m,
width m];
``scores`` = the minimum friction coefficient μ of a stable grasp (lower is better, ≤ 0 = not a grasp).
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from edgegrasp.errors import DatasetError, InputError
from edgegrasp.geometry.views import views_to_rotation
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.grid import GRASPNET_GRID
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER
from edgegrasp.utils.atomic import write_bytes_atomic

NUM_OFFSETS = 3
"""Per-entry offsets: [in-plane angle (rad), depth (m), width (m)]."""
LABEL_GRASP_HEIGHT = GRASPNET_GRIPPER.height
"""Finger height given to label grasps, m (graspnetAPI's ``GRASP_HEIGHT``, 0.02: the GraspNet gripper's)."""
SCORE_FROM_FRICTION_OFFSET = 1.1
"""Label grasp score = this − μ (graspnetAPI ``loadGrasp``): higher is better, μ = 0.1 scores 1.0."""
DEFAULT_FRICTION_THRESHOLD = 0.4
"""Largest μ kept by ``load_grasps`` (graspnetAPI ``fric_coef_thresh`` default)."""
LABEL_KEYS = ("points", "offsets", "scores", "collision")


@dataclass(frozen=True)
class ObjectGraspLabels:
    """One object's grasp labels, in the object's model frame.

    Attributes:
        points: (Np, 3) float32 grasp centres, metres, model frame.
        offsets: (Np, V, A, D, 3) float32 [angle rad, depth m, width m].
        scores: (Np, V, A, D) float32 minimum friction coefficient μ; ≤ 0 (−1) = not a grasp.
        collision: (Np, V, A, D) bool, the gripper hits the object itself.
    """

    points: np.ndarray
    offsets: np.ndarray
    scores: np.ndarray
    collision: np.ndarray

    def __post_init__(self) -> None:
        checked = check_grasp_label_arrays(self.points, self.offsets, self.scores, self.collision, "labels")
        for key, value in zip(LABEL_KEYS, checked):
            object.__setattr__(self, key, value)

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])


def check_grasp_label_arrays(
    points: np.ndarray, offsets: np.ndarray, scores: np.ndarray, collision: np.ndarray, source: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate label arrays and cast floats (float16 included) to float32 and collision to bool.

    Raises:
        InputError: a key has the wrong shape or dtype (the message names ``source`` and the key).
    """
    arrays = {"points": points, "offsets": offsets, "scores": scores, "collision": collision}
    for key, value in arrays.items():
        a = np.asarray(value)
        if not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
            raise InputError(f"{source}: key {key!r} must be numeric, got dtype {a.dtype}")
        arrays[key] = a
    np_ = arrays["points"].shape[0] if arrays["points"].ndim else -1
    expected = {
        "points": (np_, 3),
        "offsets": (np_, *GRASPNET_GRID.shape, NUM_OFFSETS),
        "scores": (np_, *GRASPNET_GRID.shape),
        "collision": (np_, *GRASPNET_GRID.shape),
    }
    for key, shape in expected.items():
        if arrays[key].shape != shape:
            raise InputError(
                f"{source}: key {key!r} must have shape {_shape_text(shape)} (Np = number of points), "
                f"got {arrays[key].shape}"
            )
    for key in ("points", "offsets", "scores"):
        if not np.issubdtype(arrays[key].dtype, np.floating):
            raise InputError(f"{source}: key {key!r} must be a float array, got dtype {arrays[key].dtype}")
        arrays[key] = arrays[key].astype(np.float32, copy=False)
    coll = arrays["collision"]
    if coll.dtype != bool:
        if not np.isin(coll, (0, 1)).all():
            raise InputError(f"{source}: key 'collision' must be boolean (0/1), got dtype {coll.dtype}")
        coll = coll.astype(bool)
    return arrays["points"], arrays["offsets"], arrays["scores"], coll


def _shape_text(shape: tuple[int, ...]) -> str:
    return "(" + ", ".join("Np" if i == 0 else str(s) for i, s in enumerate(shape)) + ")"


def _load_npz(path: Path, what: str) -> np.lib.npyio.NpzFile:
    if not path.is_file():
        raise DatasetError(f"{what} file not found: {path}")
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile) as exc:
        raise DatasetError(f"{path}: cannot be read as an .npz archive ({exc})") from exc


def read_grasp_labels(path: str | Path) -> ObjectGraspLabels:
    """Load ``grasp_label/NNN_labels.npz``; float16 arrays come back as float32.

    Raises:
        DatasetError: the file is missing, unreadable, lacks a key or a key has the wrong shape/dtype.
    """
    path = Path(path)
    with _load_npz(path, "grasp label") as npz:
        missing = [k for k in LABEL_KEYS if k not in npz.files]
        if missing:
            raise DatasetError(f"{path}: missing key(s) {missing}; a grasp label file has {list(LABEL_KEYS)}")
        try:
            arrays = check_grasp_label_arrays(*(npz[k] for k in LABEL_KEYS), source=str(path))
        except InputError as exc:
            raise DatasetError(str(exc)) from exc
    return ObjectGraspLabels(*arrays)


def write_grasp_labels(path: str | Path, labels: ObjectGraspLabels) -> Path:
    """Write ``NNN_labels.npz`` (compressed; float32 + bool) atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: getattr(labels, k) for k in LABEL_KEYS})
    return write_bytes_atomic(path, buf.getvalue())


def check_collision_array(array: np.ndarray, source: str) -> np.ndarray:
    """(Np, V, A, D) bool scene-collision mask of one object; raises ``InputError`` naming ``source``."""
    a = np.asarray(array)
    grid = GRASPNET_GRID.shape
    if a.ndim != 4 or a.shape[1:] != grid:
        raise InputError(f"{source}: must have shape (Np, {', '.join(map(str, grid))}), got {a.shape}")
    if a.dtype != bool:
        if not np.issubdtype(a.dtype, np.number) or not np.isin(a, (0, 1)).all():
            raise InputError(f"{source}: must be boolean (0/1), got dtype {a.dtype}")
        a = a.astype(bool)
    return a


def read_collision_labels(path: str | Path) -> list[np.ndarray]:
    """Load ``collision_labels.npz``: ``[arr_0, arr_1, ...]`` bool (Np_i, V, A, D), object_id_list order."""
    path = Path(path)
    with _load_npz(path, "collision label") as npz:
        n = len(npz.files)
        expected = [f"arr_{i}" for i in range(n)]
        if sorted(npz.files) != sorted(expected):
            raise DatasetError(f"{path}: keys must be arr_0 .. arr_{n - 1}, got {sorted(npz.files)}")
        try:
            return [check_collision_array(npz[k], f"{path} key {k!r}") for k in expected]
        except InputError as exc:
            raise DatasetError(str(exc)) from exc


def write_collision_labels(path: str | Path, arrays: list[np.ndarray]) -> Path:
    """Write ``collision_labels.npz`` (keys arr_0 .. arr_{n-1}, compressed, bool) atomically."""
    checked = [check_collision_array(a, f"collision array {i}") for i, a in enumerate(arrays)]
    buf = io.BytesIO()
    np.savez_compressed(buf, *checked)
    return write_bytes_atomic(path, buf.getvalue())


def label_grasps(
    labels: ObjectGraspLabels,
    scene_collision: np.ndarray | None,
    pose: np.ndarray,
    object_id: int,
    fric_coef_thresh: float = DEFAULT_FRICTION_THRESHOLD,
) -> GraspSet:
    """One object's label grasps in the camera frame (graspnetAPI ``loadGrasp(format='6d')``).

    Keeps the entries with ``0 < μ ≤ fric_coef_thresh`` that do not collide with the scene, in C order of
    (point, view, angle, depth). ``R = pose_R @ views_to_rotation(-views[v], angle)``,
    ``t = pose @ points[p]``, score ``1.1 − μ``, height ``LABEL_GRASP_HEIGHT``.

    Args:
        labels: the object's labels (model frame).
        scene_collision: (Np, V, A, D) bool scene collisions of this object, or None for none.
        pose: (4, 4) object → camera transform.
        object_id: stored in every grasp.
        fric_coef_thresh: largest μ kept.
    Returns:
        GraspSet in the camera frame, metres.
    """
    mu = labels.scores
    keep = (mu > 0) & (mu <= fric_coef_thresh)
    if scene_collision is not None:
        coll = np.asarray(scene_collision)
        if coll.shape != mu.shape:
            raise InputError(
                f"scene collision labels of object {object_id} have shape {coll.shape}, "
                f"but its grasp labels have {mu.shape}"
            )
        keep &= ~coll
    p_idx, v_idx, a_idx, d_idx = np.nonzero(keep)
    off = labels.offsets[p_idx, v_idx, a_idx, d_idx].astype(np.float64)  # (M, 3) angle, depth, width
    views = GRASPNET_GRID.views()
    rot_obj = views_to_rotation(-views[v_idx], off[:, 0])  # (M, 3, 3), model frame
    pose = np.asarray(pose, dtype=np.float64)
    rotations = np.einsum("ij,mjk->mik", pose[:3, :3], rot_obj)  # (M, 3, 3), camera frame
    translations = labels.points[p_idx].astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]  # (M, 3)
    m = p_idx.shape[0]
    return GraspSet(
        scores=SCORE_FROM_FRICTION_OFFSET - mu[p_idx, v_idx, a_idx, d_idx].astype(np.float64),
        widths=off[:, 2],
        heights=np.full(m, LABEL_GRASP_HEIGHT),
        depths=off[:, 1],
        rotations=rotations,
        translations=translations,
        object_ids=np.full(m, int(object_id), dtype=np.int64),
    )
