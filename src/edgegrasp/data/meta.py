"""``meta/NNNN.mat`` of a GraspNet frame (reference A.3), read and written with ``scipy.io``.

Keys: ``poses`` float32 (3, 4, N) object → this camera, in ``cls_indexes`` order; ``cls_indexes`` (1, N)
1-based object ids (as in the label PNG); ``intrinsic_matrix`` (3, 3); ``factor_depth`` (1, 1) depth
units per metre (1000: millimetres).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.io

from edgegrasp.errors import DatasetError, InputError
from edgegrasp.utils.atomic import write_bytes_atomic
from edgegrasp.utils.matfile import load_mat

GRASPNET_FACTOR_DEPTH = 1000.0
"""GraspNet's depth units per metre: depth PNGs hold millimetres."""
META_KEYS = ("poses", "cls_indexes", "intrinsic_matrix", "factor_depth")
RIGID_TOL = 1e-4
"""Largest accepted |RᵀR − I| entry of a pose's rotation (float32 storage sits near 1e-7)."""


@dataclass(frozen=True)
class FrameMeta:
    """Contents of one ``meta/NNNN.mat``.

    Attributes:
        object_ids: (N,) int64 0-based object ids, in file order.
        poses: (N, 4, 4) float64 object → this camera transforms, metres.
        intrinsic_matrix: (3, 3) float64 K, pixels.
        factor_depth: depth units per metre (1000 = millimetres).
    """

    object_ids: np.ndarray
    poses: np.ndarray
    intrinsic_matrix: np.ndarray
    factor_depth: float

    def pose_dict(self) -> dict[int, np.ndarray]:
        """``{object id: (4, 4) object → camera}`` in file order."""
        return {int(i): p for i, p in zip(self.object_ids, self.poses)}


def read_meta(path: str | Path) -> FrameMeta:
    """Read a GraspNet ``meta/NNNN.mat``; raises ``DatasetError`` naming the file and the bad key."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"meta file not found: {path}")
    raw = _loadmat(path)
    missing = [k for k in META_KEYS if k not in raw]
    if missing:
        raise DatasetError(f"{path}: missing key(s) {missing}; a GraspNet meta file has {list(META_KEYS)}")
    poses = np.asarray(raw["poses"], dtype=np.float64)
    if poses.shape == (3, 4):  # MATLAB drops the trailing singleton axis of a one-object scene
        poses = poses[:, :, None]
    cls = np.asarray(raw["cls_indexes"]).reshape(-1)
    if poses.ndim != 3 or poses.shape[:2] != (3, 4) or poses.shape[2] != cls.shape[0]:
        raise DatasetError(
            f"{path}: key 'poses' must have shape (3, 4, N) with N = len(cls_indexes) = {cls.shape[0]}, "
            f"got {poses.shape}"
        )
    if cls.size and (
        not np.issubdtype(cls.dtype, np.number) or np.any(cls != np.round(cls)) or cls.min() < 1
    ):
        raise DatasetError(
            f"{path}: key 'cls_indexes' must hold 1-based integer object ids, got {cls.tolist()}"
        )
    k = np.asarray(raw["intrinsic_matrix"], dtype=np.float64)
    if k.shape != (3, 3):
        raise DatasetError(f"{path}: key 'intrinsic_matrix' must be (3, 3), got {k.shape}")
    factor = _factor_depth(raw["factor_depth"], path)
    n = poses.shape[2]
    mats = np.tile(np.eye(4), (n, 1, 1))
    mats[:, :3, :] = np.moveaxis(poses, 2, 0)
    return FrameMeta(
        object_ids=np.round(cls).astype(np.int64) - 1,
        poses=mats,
        intrinsic_matrix=k,
        factor_depth=factor,
    )


def _loadmat(path: Path, keys: list[str] | None = None) -> dict:
    return load_mat(path, keys, DatasetError)


def _factor_depth(value: object, path: Path) -> float:
    factor = np.asarray(value).reshape(-1)
    if (
        factor.shape != (1,)
        or not np.issubdtype(factor.dtype, np.number)
        or np.iscomplexobj(factor)
        or not (np.isfinite(factor[0]) and factor[0] > 0)
    ):
        raise DatasetError(
            f"{path}: key 'factor_depth' must be one positive number (depth units per metre), "
            f"got {factor.tolist()}"
        )
    return float(factor[0])


def read_factor_depth(path: str | Path) -> float | None:
    """``factor_depth`` (depth units per metre) of a ``.mat`` file; None when it has no such key.

    Raises:
        DatasetError: the file is missing or unreadable, or the value is not one positive number.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"meta file not found: {path}")
    raw = _loadmat(path, ["factor_depth"])
    return _factor_depth(raw["factor_depth"], path) if "factor_depth" in raw else None


DEPTH_SCALE_RTOL = 1e-6
"""Relative difference below which a given depth scale and a meta file's ``factor_depth`` agree."""


def resolve_depth_scale(
    depth_scale: float | None, intrinsics_source: object, default: float = GRASPNET_FACTOR_DEPTH
) -> float:
    """The depth units per metre of a frame: the given ``depth_scale``, else the ``factor_depth`` of a
    ``.mat`` intrinsics file, else ``default``.

    Args:
        depth_scale: what the caller gave (None = not given).
        intrinsics_source: the intrinsics argument; only a ``.mat`` path is read (for ``factor_depth``).
        default: the scale when neither says (1000 = millimetres).
    Raises:
        InputError: ``depth_scale`` is not a positive number, or differs from the meta file's.
        DatasetError: the ``.mat`` file is unreadable or its ``factor_depth`` is malformed.
    """
    if depth_scale is not None and not (np.isfinite(depth_scale) and depth_scale > 0):
        raise InputError(f"depth_scale must be a positive number of depth units per metre, got {depth_scale}")
    factor = None
    if isinstance(intrinsics_source, (str, Path)) and Path(intrinsics_source).suffix.lower() == ".mat":
        factor = read_factor_depth(intrinsics_source)
    if depth_scale is None:
        return default if factor is None else factor
    if factor is not None and abs(depth_scale - factor) > DEPTH_SCALE_RTOL * factor:
        raise InputError(
            f"depth_scale {depth_scale:g} differs from factor_depth {factor:g} in {intrinsics_source}; give "
            "no depth scale to use the meta file's, or the matching one"
        )
    return float(depth_scale)


def check_rigid(transform: np.ndarray, what: str) -> np.ndarray:
    """Return ``transform`` as (4, 4) float64 after checking it is a rigid transform."""
    t = np.asarray(transform, dtype=np.float64)
    if t.shape != (4, 4):
        raise InputError(f"{what}: expected a (4, 4) transform, got shape {t.shape}")
    r = t[:3, :3]
    if (
        not np.isfinite(t).all()
        or np.abs(r.T @ r - np.eye(3)).max() > RIGID_TOL
        or abs(np.linalg.det(r) - 1.0) > RIGID_TOL
        or not np.allclose(t[3], [0, 0, 0, 1])
    ):
        raise InputError(f"{what}: not a rigid transform (orthonormal rotation, last row [0, 0, 0, 1])")
    return t


def write_meta(
    path: str | Path,
    poses: dict[int, np.ndarray],
    intrinsic_matrix: np.ndarray,
    factor_depth: float = GRASPNET_FACTOR_DEPTH,
) -> Path:
    """Write ``meta/NNNN.mat`` atomically.

    Args:
        poses: ``{0-based object id: (4, 4) object → this camera}``; file order = dict order.
        intrinsic_matrix: (3, 3) K.
        factor_depth: depth units per metre.
    """
    ids = [int(i) for i in poses]
    mats = [check_rigid(poses[i], f"pose of object {i}") for i in poses]
    k = np.asarray(intrinsic_matrix, dtype=np.float64)
    if k.shape != (3, 3):
        raise InputError(f"intrinsic_matrix: expected (3, 3), got {k.shape}")
    if not factor_depth > 0:
        raise InputError(f"factor_depth must be positive, got {factor_depth}")
    stacked = np.stack([m[:3, :] for m in mats], axis=-1) if mats else np.zeros((3, 4, 0))
    content = {
        "poses": stacked.astype(np.float32),  # (3, 4, N)
        "cls_indexes": (np.asarray(ids, dtype=np.int64) + 1).reshape(1, -1),  # (1, N), 1-based
        "intrinsic_matrix": k,
        "factor_depth": np.array([[float(factor_depth)]]),
    }
    buf = io.BytesIO()
    scipy.io.savemat(buf, content)
    return write_bytes_atomic(path, buf.getvalue())
