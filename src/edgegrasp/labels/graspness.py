"""Graspness labels (reference C; GSNet's ``generate_graspness.py`` and ``process_grasp_labels``).

Point-wise graspness, offline, per frame:

1. per object label point p, ``g(p)`` = share of its 300 × 12 × 4 = 14,400 (view, angle, depth)
   configurations with ``0 < μ ≤ 0.8`` and no scene collision (``collision_label``);
2. the label points go to the frame's camera with the object poses; every scene point of the masked
   cloud (depth > 0 and the GraspNet workspace mask) takes ``g`` of its nearest label point over all
   objects (a KD-tree, no distance cut-off);
3. min-max normalisation over the frame's masked points (no epsilon; a constant map becomes 0).

It is stored per pixel — ``(H, W) float32``, 0 outside the masked cloud — so that any sampling of
the cloud can look it up, at ``ROOT/graspness/scene_XXXX/<camera>/NNNN.npy`` (atomic writes; a frame
whose file exists is not recomputed, unless it is not a complete ``.npy`` map — truncated, garbage, an
interrupted copy — which is recomputed and replaced with a warning). Step 1 runs once per scene (it
reads the big label arrays) and is kept in memory for that scene's frames.

View-wise graspness, online, per seed point: share of the 12 × 4 (angle, depth) configurations of a
view with ``0 < μ ≤ 0.6`` and no collision, min-max normalised over the 300 views with ``+1e-5``.
"""

from __future__ import annotations

import io
import logging
from collections import OrderedDict
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.data.layout import frame_name, scene_name
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.geometry.camera import depth_to_points
from edgegrasp.geometry.rotations import apply_transform
from edgegrasp.geometry.workspace import workspace_mask_from_segmentation
from edgegrasp.runtime import Executor, Progress, run_items
from edgegrasp.utils.atomic import write_bytes_atomic
from edgegrasp.utils.npy import NPY_READ_ERRORS, read_npy

POINT_MU_THRESH = 0.8
"""Point-wise graspness counts configurations with 0 < μ ≤ this (GSNet ``fric_coef_thresh``)."""
VIEW_MU_THRESH = 0.6
"""View-wise graspness counts configurations with 0 < μ ≤ this (GSNet ``view_u_threshold``)."""
VIEW_NORM_EPS = 1e-5
"""Added to the (max − min) of the view-wise min-max normalisation (GSNet)."""
GRASPNESS_DIR = "graspness"
"""Cache folder under the dataset root: ``graspness/scene_XXXX/<camera>/NNNN.npy``."""
SCENE_CACHE_SIZE = 2
"""Scenes whose per-object point graspness stays in memory (small: (Np,) floats per object)."""

log = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------------------- pure
def _check_label_arrays(scores: np.ndarray, collision: np.ndarray, ndim: int, what: str) -> np.ndarray:
    s = np.asarray(scores)
    c = np.asarray(collision)
    if s.ndim != ndim or c.shape != s.shape or c.dtype != bool:
        raise InputError(
            f"{what}: expected scores and a bool collision array of the same {ndim}-D shape "
            f"(Np, 300, 12, 4), got {s.shape} {s.dtype} and {c.shape} {c.dtype}"
        )
    return s


def point_graspness(
    scores: np.ndarray, collision: np.ndarray, mu_thresh: float = POINT_MU_THRESH
) -> np.ndarray:
    """Share of each label point's configurations that grasp (0 < μ ≤ thresh) without scene collision.

    Args:
        scores: (Np, 300, 12, 4) minimum friction μ per configuration, −1 = no grasp.
        collision: (Np, 300, 12, 4) bool scene collision (``collision_label``).
        mu_thresh: largest μ counted.
    Returns:
        (Np,) float32 in [0, 1].
    """
    s = _check_label_arrays(scores, collision, 4, "point_graspness")
    good = (s > 0) & (s <= mu_thresh) & ~np.asarray(collision)
    return good.reshape(len(s), -1).mean(axis=1).astype(np.float32)


def view_graspness(
    scores: np.ndarray, collision: np.ndarray, mu_thresh: float = VIEW_MU_THRESH
) -> np.ndarray:
    """View-wise graspness: per (point, view) share of the (angle, depth) configurations that grasp.

    Args:
        scores: (Np, 300, 12, 4) μ per configuration, −1 = none.
        collision: (Np, 300, 12, 4) bool; colliding configurations do not count.
        mu_thresh: largest μ counted (GSNet: 0.6).
    Returns:
        (Np, 300) float32: min-max normalised over each point's views, ``(v − min) / (max − min + 1e-5)``.
    """
    s = _check_label_arrays(scores, collision, 4, "view_graspness")
    return view_graspness_of(view_grasps(s, mu_thresh) & ~np.asarray(collision))


def view_grasps(scores: np.ndarray, mu_thresh: float = VIEW_MU_THRESH) -> np.ndarray:
    """(Np, V, A, D) bool: the configurations that view graspness counts before collisions
    (0 < μ ≤ ``mu_thresh``)."""
    return (scores > 0) & (scores <= mu_thresh)


def view_graspness_of(good: np.ndarray) -> np.ndarray:
    """View graspness from the (Np, V, A, D) bool configurations that count (:func:`view_graspness`)."""
    share = good.reshape(good.shape[0], good.shape[1], -1).mean(axis=2)  # (Np, V)
    lo = share.min(axis=1, keepdims=True)
    hi = share.max(axis=1, keepdims=True)
    return ((share - lo) / (hi - lo + VIEW_NORM_EPS)).astype(np.float32)


def min_max(values: np.ndarray) -> np.ndarray:
    """(v − min) / (max − min) as float32; all zeros when the values are constant (or empty)."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return v.astype(np.float32)
    lo, hi = v.min(), v.max()
    if hi <= lo:
        return np.zeros(v.shape, dtype=np.float32)
    return ((v - lo) / (hi - lo)).astype(np.float32)


def transfer_to_points(
    label_points: np.ndarray, label_values: np.ndarray, query_points: np.ndarray
) -> np.ndarray:
    """Value of the nearest label point for every query point (1-NN, no distance cut-off).

    Args:
        label_points: (L, 3) metres, camera frame.
        label_values: (L,) values.
        query_points: (Q, 3) metres, same frame.
    Returns:
        (Q,) values (zeros when there are no label points).
    """
    if len(label_points) == 0:
        return np.zeros(len(query_points), dtype=np.float32)
    _, nearest = cKDTree(label_points).query(query_points, k=1)
    return np.asarray(label_values)[nearest]


# ---------------------------------------------------------------------------------------------- dataset
@dataclass(frozen=True, eq=False)
class SceneGraspness:
    """Per object of a scene, its label points (model frame) and their point graspness (before transfer).

    Attributes:
        object_ids: in ``object_id_list.txt`` order.
        points: per object (Np_i, 3) float32, metres, model frame.
        values: per object (Np_i,) float32 point graspness ``g``.
    """

    object_ids: tuple[int, ...]
    points: tuple[np.ndarray, ...]
    values: tuple[np.ndarray, ...]


def scene_graspness(
    dataset: GraspNetDataset, scene_id: int, mu_thresh: float = POINT_MU_THRESH
) -> SceneGraspness:
    """Point graspness of every object of a scene (reads each object's grasp labels once)."""
    obj_ids = dataset.object_ids(scene_id)
    collisions = dataset.collision_labels(scene_id)
    if len(collisions) != len(obj_ids):
        raise DatasetError(
            f"{dataset.layout.collision_label(scene_id)}: {len(collisions)} arrays for the {len(obj_ids)} "
            f"objects of {dataset.layout.object_id_list(scene_id)}"
        )
    points, values = [], []
    for obj_id, collision in zip(obj_ids, collisions):
        labels = dataset.grasp_labels(obj_id)
        if collision.shape != labels.scores.shape:
            raise DatasetError(
                f"scene {scene_id}: collision labels of object {obj_id} have shape {collision.shape}, "
                f"its grasp labels {labels.scores.shape}"
            )
        points.append(np.asarray(labels.points, dtype=np.float32))
        values.append(point_graspness(labels.scores, collision, mu_thresh))
    return SceneGraspness(tuple(obj_ids), tuple(points), tuple(values))


_SCENE_CACHE: OrderedDict[tuple[str, str, int], SceneGraspness] = OrderedDict()


def cached_scene_graspness(dataset: GraspNetDataset, scene_id: int) -> SceneGraspness:
    """:func:`scene_graspness`, kept for the last ``SCENE_CACHE_SIZE`` scenes (by root, camera, scene)."""
    key = (str(dataset.root), dataset.camera, int(scene_id))
    if key in _SCENE_CACHE:
        _SCENE_CACHE.move_to_end(key)
        return _SCENE_CACHE[key]
    value = scene_graspness(dataset, scene_id)
    _SCENE_CACHE[key] = value
    while len(_SCENE_CACHE) > SCENE_CACHE_SIZE:
        _SCENE_CACHE.popitem(last=False)
    return value


def compute_point_graspness_map(
    dataset: GraspNetDataset, scene_id: int, ann_id: int, scene: SceneGraspness | None = None
) -> np.ndarray:
    """Point-wise graspness of one frame as a per-pixel map (no cache).

    Args:
        dataset: the GraspNet-layout dataset (needs depth, label, meta, labels of the scene).
        scene_id, ann_id: the frame.
        scene: this scene's :func:`scene_graspness` (computed, and kept for the scene, when None).
    Returns:
        (H, W) float32 in [0, 1]; 0 outside the masked cloud (depth > 0 and the workspace mask).
    """
    if scene is None:
        scene = cached_scene_graspness(dataset, scene_id)
    frame = dataset.frame(scene_id, ann_id)
    points_map = depth_to_points(frame.depth, frame.intrinsics)  # (H, W, 3) camera frame
    cam_to_table = dataset.cam0_wrt_table(scene_id) @ dataset.camera_pose(scene_id, ann_id)
    mask = workspace_mask_from_segmentation(points_map, frame.label, cam_to_table)
    poses = dataset.object_poses(scene_id, ann_id)
    missing = [o for o in scene.object_ids if o not in poses]
    if missing:
        raise DatasetError(f"scene {scene_id} frame {ann_id}: no pose for object(s) {missing}")
    label_points = [apply_transform(poses[o], p) for o, p in zip(scene.object_ids, scene.points)]
    label_points = np.concatenate(label_points) if label_points else np.zeros((0, 3))
    label_values = np.concatenate(scene.values) if scene.values else np.zeros(0, np.float32)
    out = np.zeros(mask.shape, dtype=np.float32)
    out[mask] = min_max(transfer_to_points(label_points, label_values, points_map[mask]))
    return out


def graspness_path(root: str | Path, scene_id: int, camera: str, ann_id: int) -> Path:
    """``ROOT/graspness/scene_XXXX/<camera>/NNNN.npy``."""
    return Path(root) / GRASPNESS_DIR / scene_name(scene_id) / camera / f"{frame_name(ann_id)}.npy"


def read_graspness_map(path: str | Path, shape: tuple[int, int] | None = None) -> np.ndarray:
    """A cached (H, W) float32 map; DatasetError if unreadable or of the wrong shape."""
    path = Path(path)
    g = read_npy(path, DatasetError, "a graspness map")
    if g.ndim != 2 or (shape is not None and g.shape != tuple(shape)):
        raise DatasetError(
            f"{path}: expected an (H, W) graspness map{f' of shape {shape}' if shape else ''}, got {g.shape}"
        )
    return g.astype(np.float32, copy=False)


def is_complete_map(path: str | Path) -> bool:
    """Whether ``path`` is a whole 2-D ``.npy`` array: a valid header and as many bytes as it announces.

    Reads the header only (a resume checks every cached frame); a truncated or garbage file is False.
    """
    path = Path(path)
    try:
        with path.open("rb") as f:
            version = np.lib.format.read_magic(f)
            read_header = (
                np.lib.format.read_array_header_1_0
                if version == (1, 0)
                else np.lib.format.read_array_header_2_0
            )
            shape, _, dtype = read_header(f)
            data_start = f.tell()
    except NPY_READ_ERRORS:
        return False
    if len(shape) != 2 or dtype.hasobject:
        return False
    return path.stat().st_size == data_start + int(np.prod(shape)) * dtype.itemsize


def _cached(path: Path) -> bool:
    """A cache file that can be used; an unusable one is reported (and will be recomputed)."""
    if not path.is_file():
        return False
    if is_complete_map(path):
        return True
    log.warning("%s: corrupt or truncated graspness map; recomputing it", path)
    return False


def write_graspness_map(path: str | Path, graspness: np.ndarray) -> Path:
    """Save an (H, W) float32 map atomically."""
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(graspness, dtype=np.float32))
    return write_bytes_atomic(path, buffer.getvalue())


def point_graspness_map(
    dataset: GraspNetDataset, scene_id: int, ann_id: int, use_cache: bool = True
) -> np.ndarray:
    """Point-wise graspness of one frame, (H, W) float32, read from / written to the cache.

    Args:
        dataset: the dataset; the cache lives under its root.
        scene_id, ann_id: the frame.
        use_cache: read the cached map when present and write it when computed.
    Returns:
        (H, W) float32 in [0, 1], 0 outside the masked cloud.
    """
    path = graspness_path(dataset.root, scene_id, dataset.camera, ann_id)
    if use_cache and _cached(path):
        try:
            return read_graspness_map(path)
        except DatasetError as exc:
            log.warning("%s; recomputing it", exc)
    graspness = compute_point_graspness_map(dataset, scene_id, ann_id)
    if use_cache:
        write_graspness_map(path, graspness)
    return graspness


# ---------------------------------------------------------------------------------------------- job
@dataclass(frozen=True)
class GraspnessJobResult:
    """Frames written and frames skipped (already cached) by :func:`generate_graspness`."""

    written: int
    skipped: int


def _scene_job(root: str, camera: str, overwrite: bool, scene_id: int) -> GraspnessJobResult:
    """Write the missing graspness maps of one scene (labels read once); frames already done are skipped."""
    dataset = GraspNetDataset(root, camera, label_cache_size=1, collision_cache_size=1)
    frames = dataset.ann_ids(scene_id)
    todo = [a for a in frames if overwrite or not _cached(graspness_path(root, scene_id, camera, a))]
    skipped = len(frames) - len(todo)
    if not todo:
        return GraspnessJobResult(0, skipped)
    scene = scene_graspness(dataset, scene_id)
    for ann_id in todo:
        graspness = compute_point_graspness_map(dataset, scene_id, ann_id, scene)
        write_graspness_map(graspness_path(root, scene_id, camera, ann_id), graspness)
    return GraspnessJobResult(len(todo), skipped)


def generate_graspness(
    dataset: GraspNetDataset,
    scene_ids: list[int],
    workers: int = 1,
    overwrite: bool = False,
    progress: bool = True,
    executor: str | Executor = "local",
) -> GraspnessJobResult:
    """Cache the point graspness of every frame of ``scene_ids`` (a tqdm bar over frames, a step per
    scene done).

    Args:
        dataset: the dataset (its root receives ``graspness/``).
        scene_ids: scenes to process.
        workers: processes, one scene per task (1 = in this process).
        overwrite: recompute frames that already have a map.
        progress: show the bar.
        executor: ``"local"``, ``"ray"`` or an ``edgegrasp.runtime.Executor`` (a Ray task per scene).
    Returns:
        Frames written and skipped.
    """
    root, camera = str(dataset.root), dataset.camera
    total = sum(len(dataset.ann_ids(s)) for s in scene_ids)
    bar = Progress("graspness", "frame", total=total, steps=lambda r: r.written + r.skipped, enabled=progress)
    results = run_items(partial(_scene_job, root, camera, overwrite), scene_ids, workers=workers,
                        label=lambda s: f"scene {s}", progress=bar, executor=executor)
    return GraspnessJobResult(sum(r.written for r in results), sum(r.skipped for r in results))
