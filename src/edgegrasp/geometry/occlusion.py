"""The space a single view cannot see behind what it sees: observed points pushed back along their rays.

A depth camera sees each object's front; its back and the part below a curved top's widest ring are
hidden. A collision check on the observed cloud alone takes that hidden bulk for free space, and a
finger that reaches past a visible edge lands in it. :func:`occluded_shell` stands in for it: every
observed point repeated ``step``, 2 ``step``, … up to ``depth`` further along its camera ray (the
"object thickness" prior of single-view grasp pipelines).
"""

from __future__ import annotations

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.geometry.downsample import voxel_downsample

OCCLUSION_STEP = 0.005
"""Spacing of the shell's layers along the rays, and the voxel its source points are thinned to, m."""


def occluded_shell(points: np.ndarray, depth: float, step: float = OCCLUSION_STEP) -> np.ndarray:
    """(K, 3) points behind (M, 3) camera-frame points (m; the camera at the origin): the points thinned
    to a ``step`` voxel, each moved ``step``, 2 ``step``, … ≤ ``depth`` (m) away from the camera along
    its ray; (0, 3) when ``depth`` < ``step`` or there are no points."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"occluded_shell: expected (M, 3) points, got {p.shape}")
    if not (np.isfinite(depth) and depth >= 0) or not (np.isfinite(step) and step > 0):
        raise InputError(f"occluded_shell: depth must be ≥ 0 m and step > 0 m, got {depth}, {step}")
    layers = np.arange(1, int(np.floor(depth / step + 1e-9)) + 1) * step  # (L,)
    if len(p) == 0 or len(layers) == 0:
        return np.zeros((0, 3))
    thin = voxel_downsample(p, step)
    rays = thin / np.linalg.norm(thin, axis=1, keepdims=True)  # (M', 3) unit, away from the camera
    return (thin[None] + layers[:, None, None] * rays[None]).reshape(-1, 3)
