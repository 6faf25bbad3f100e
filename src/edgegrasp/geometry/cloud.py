"""Organized point clouds (H × W × 3, metres, camera frame: what a RealSense or a ROS ``PointCloud2``
with ``height > 1`` gives) → the depth image and the pinhole intrinsics they come from.

A pixel's point is ``(x, y, z) = ((u − cx) z / fx, (v − cy) z / fy, z)`` (:func:`depth_to_points`), so
``u = fx · x / z + cx`` and ``v = fy · y / z + cy``: two straight-line fits over the valid pixels recover
``fx, cx`` and ``fy, cy`` (:func:`intrinsics_from_cloud`). A cloud that is not in its camera's frame (it
was transformed to a robot base, or resampled) does not lie on such lines, and is refused.

Invalid points (no reading) are NaN (ROS) or all-zero (RealSense SDK); both become depth 0.
"""

from __future__ import annotations

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics

GRID_RESIDUAL_PX = 0.5
"""Largest RMS distance, pixels, between the grid's pixel coordinates and the points' pinhole projection:
a camera-frame organized cloud in float32 sits near 1e-4 px."""
MIN_FIT_PIXELS = 16
"""Fewest valid points that recover the intrinsics."""
FIT_SAMPLE = 200_000
"""Valid pixels used by the fit (evenly spread); more change the intrinsics by < 1e-6 px."""


def check_cloud(points: np.ndarray, what: str = "cloud") -> np.ndarray:
    """``points`` as (H, W, 3) float64, or :class:`InputError` (shape, dtype, infinite values)."""
    p = np.asarray(points)
    if p.ndim != 3 or p.shape[2] != 3:
        raise InputError(f"{what}: expected an organized (H, W, 3) point cloud in metres, got shape {p.shape}"
                         " (an unorganized (N, 3) cloud has no image grid; the model needs one)")
    if not np.issubdtype(p.dtype, np.floating) and not np.issubdtype(p.dtype, np.integer):
        raise InputError(f"{what}: expected real numbers, got dtype {p.dtype}")
    with np.errstate(invalid="ignore"):
        p = p.astype(np.float64)
    if np.isinf(p).any():
        n_inf = int(np.isinf(p).any(axis=2).sum())
        raise InputError(f"{what}: contains infinite coordinates ({n_inf} points); use NaN or 0 for 'no "
                         "reading'")
    return p


def cloud_valid(points: np.ndarray) -> np.ndarray:
    """(H, W) bool: points with a reading (finite, z > 0)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(points).all(axis=2) & (points[..., 2] > 0)


def cloud_depth(points: np.ndarray) -> np.ndarray:
    """(H, W) float32 depth, metres: each valid point's z, 0 elsewhere."""
    valid = cloud_valid(points)
    return np.where(valid, np.nan_to_num(points[..., 2]), 0.0).astype(np.float32)


def _sample(valid: np.ndarray) -> np.ndarray:
    idx = np.flatnonzero(valid)
    return idx if len(idx) <= FIT_SAMPLE else idx[np.linspace(0, len(idx) - 1, FIT_SAMPLE).astype(np.int64)]


def _fit_axis(ratio: np.ndarray, pixel: np.ndarray, axis: str) -> tuple[float, float]:
    """``pixel ≈ f · ratio + c`` by least squares → (f, c)."""
    if np.ptp(pixel) == 0 or np.ptp(ratio) == 0:
        raise InputError(f"cloud: every valid point lies in one image {axis}; its intrinsics cannot be "
                         "recovered (pass them)")
    design = np.stack([ratio, np.ones_like(ratio)], axis=1)
    (f, c), *_ = np.linalg.lstsq(design, pixel, rcond=None)
    return float(f), float(c)


def grid_residual_px(points: np.ndarray, intrinsics: CameraIntrinsics, valid: np.ndarray) -> float:
    """RMS distance, pixels, between the valid pixels and their points' projection with ``intrinsics``."""
    idx = _sample(valid)
    rows, cols = np.divmod(idx, points.shape[1])
    p = points.reshape(-1, 3)[idx]
    du = intrinsics.fx * p[:, 0] / p[:, 2] + intrinsics.cx - cols
    dv = intrinsics.fy * p[:, 1] / p[:, 2] + intrinsics.cy - rows
    return float(np.sqrt(np.mean(du * du + dv * dv)))


def intrinsics_from_cloud(points: np.ndarray) -> CameraIntrinsics:
    """The pinhole intrinsics of an organized camera-frame cloud, from its grid.

    Raises:
        InputError: too few valid points, all in one row or column, or points that are not a pinhole
            camera's (a cloud in another frame, or resampled): RMS residual above :data:`GRID_RESIDUAL_PX`.
    """
    p = check_cloud(points)
    valid = cloud_valid(p)
    if int(valid.sum()) < MIN_FIT_PIXELS:
        raise InputError(f"cloud: {int(valid.sum())} valid points (finite, z > 0); at least {MIN_FIT_PIXELS} "
                         "are needed to recover the intrinsics")
    idx = _sample(valid)
    rows, cols = np.divmod(idx, p.shape[1])
    q = p.reshape(-1, 3)[idx]
    fx, cx = _fit_axis(q[:, 0] / q[:, 2], cols.astype(np.float64), "column")
    fy, cy = _fit_axis(q[:, 1] / q[:, 2], rows.astype(np.float64), "row")
    if not (fx > 0 and fy > 0):
        raise InputError(f"cloud: its grid gives focal lengths fx = {fx:.4g}, fy = {fy:.4g} px; a camera-"
                         "frame cloud (x right, y down, z forward) gives positive ones: is it in another "
                         "frame?")
    k = CameraIntrinsics(fx, fy, cx, cy, width=int(p.shape[1]), height=int(p.shape[0]))
    check_cloud_grid(p, k, valid, recovered=True)
    return k


def check_cloud_grid(points: np.ndarray, intrinsics: CameraIntrinsics, valid: np.ndarray | None = None,
                     recovered: bool = False) -> None:
    """Raise :class:`InputError` where the cloud's points do not project onto their own pixels."""
    valid = cloud_valid(points) if valid is None else valid
    if not valid.any():
        return  # an empty cloud is refused later, with the predictor's message
    residual = grid_residual_px(points, intrinsics, valid)
    if residual > GRID_RESIDUAL_PX:
        source = "the pinhole fit of its grid" if recovered else "the given intrinsics"
        raise InputError(
            f"cloud: its points lie {residual:.2g} px (RMS) from their pixels under {source}; an organized "
            f"cloud in its camera's frame lies within {GRID_RESIDUAL_PX:g} px. Was it transformed to another "
            "frame (give it in the camera frame) or resampled?"
        )


def cloud_colours(colors: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray | None:
    """(H, W, 3) uint8 colours of a cloud: uint8 as they are, floats in [0, 1] scaled by 255; None stays
    None."""
    if colors is None:
        return None
    c = np.asarray(colors)
    if c.shape != (*shape, 3):
        raise InputError(f"cloud colours: expected shape {(*shape, 3)} (one RGB per point), got {c.shape}")
    if c.dtype == np.uint8:
        return c
    if np.issubdtype(c.dtype, np.floating):
        if not np.isfinite(c).all() or c.min() < 0 or c.max() > 1:
            raise InputError("cloud colours: float colours must be finite and in [0, 1] (or give uint8)")
        return np.round(c * 255).astype(np.uint8)
    raise InputError(f"cloud colours: expected uint8 or floats in [0, 1], got dtype {c.dtype}")
