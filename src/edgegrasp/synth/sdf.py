"""Signed distance grids of watertight meshes, dex-net style, for ``models/NNN/textured.sdf``.

graspnetAPI's evaluator closes the jaws on this grid and takes contact normals from its gradient, so
the grid must be accurate near the surface; far from it a voxel-accurate distance is enough.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree

from edgegrasp.errors import InputError

SDF_DIM = 100
"""Voxels along the longest extent (dex-net's SDFGen setting: voxel = longest extent / 100)."""
SDF_PADDING = 5
"""Padding voxels on each side of the bounding box."""
EXACT_BAND_VOXELS = 2.0
"""Voxels within this many voxel edges of the surface get the exact point-to-triangle distance."""
SURFACE_SAMPLE_SPACING = 1.0 / 3.0
"""Spacing of the surface samples that find the band, in voxel edges."""
BAND_CANDIDATES = 8
"""Nearest surface samples whose triangles are tried for a band voxel's exact distance."""
SDF_NOISE_M = 1e-5
"""Gaussian noise added to the grid values, m. dex-net's contact finder (``find_zero_crossing_quadratic``)
finds no contact where the SDF is exactly linear along the closing line, as an exact distance is next
to a flat face; 10 µm of noise (far below the voxel size) avoids that (graspnetapi_oracle note)."""


@dataclass(frozen=True)
class SignedDistanceGrid:
    """A signed distance grid, negative inside.

    Attributes:
        values: (nx, ny, nz) float32 signed distance, m; point (i, j, k) is ``origin + voxel_size·(i, j, k)``.
        origin: (3,) float64 position of voxel (0, 0, 0), m, model frame.
        voxel_size: voxel edge, m.
    """

    values: np.ndarray
    origin: np.ndarray
    voxel_size: float


def surface_distance(
    mesh: trimesh.Trimesh, points: np.ndarray, spacing: float = 5e-4, seed: int = 0
) -> np.ndarray:
    """(N,) float64 distance of points to a mesh's surface, m, for points within a few ``spacing`` of it.

    Exact point-to-triangle distance over the triangles of the ``BAND_CANDIDATES`` surface samples
    (``spacing`` m apart) nearest to each point; far from the surface it can overestimate. Hand-written
    because trimesh's exact ``proximity.closest_point`` needs rtree and is 5x slower here.
    """
    n_samples = int(np.ceil(mesh.area / spacing**2))
    samples, face = trimesh.sample.sample_surface(mesh, n_samples, seed=seed)
    return _distance_via_samples(mesh, np.asarray(points, np.float64).reshape(-1, 3), samples, face)


def _distance_via_samples(
    mesh: trimesh.Trimesh, points: np.ndarray, samples: np.ndarray, sample_face: np.ndarray
) -> np.ndarray:
    """Exact distance to the triangles of the nearest samples (the closest triangle is among them)."""
    _, nearest = cKDTree(samples).query(points, k=BAND_CANDIDATES)
    dist = np.full(len(points), np.inf)
    for k in range(BAND_CANDIDATES):
        closest = trimesh.triangles.closest_point(mesh.triangles[sample_face[nearest[:, k]]], points)
        dist = np.minimum(dist, np.linalg.norm(closest - points, axis=1))
    return dist


def signed_distance_grid(
    mesh: trimesh.Trimesh, dim: int = SDF_DIM, padding: int = SDF_PADDING, seed: int = 0
) -> SignedDistanceGrid:
    """Signed distance grid of a watertight mesh.

    Voxels in a shell of about ``EXACT_BAND_VOXELS`` around the surface get the exact distance to the
    triangles and ray-parity containment for the sign; the rest get a Euclidean distance transform to
    the surface voxels (voxel-accurate) and the sign of their connected region (outside = touches the
    grid border).

    Args:
        mesh: watertight triangle mesh, metres, model frame.
        dim: voxels along the longest extent.
        padding: voxels added on each side.
        seed: seeds the surface sampling used to find the band.
    Returns:
        ``SignedDistanceGrid`` covering the mesh's bounds plus the padding.
    """
    if not mesh.is_watertight:
        raise InputError("signed_distance_grid: the mesh is not watertight (inside is undefined)")
    voxel = float(mesh.extents.max()) / dim
    shape = tuple(int(n) for n in np.ceil(mesh.extents / voxel).astype(int) + 2 * padding + 1)
    origin = mesh.bounds[0] - padding * voxel

    # voxels holding surface samples, and a shell around them that contains the exact band
    n_samples = int(np.ceil(mesh.area / (SURFACE_SAMPLE_SPACING * voxel) ** 2))
    samples, sample_face = trimesh.sample.sample_surface(mesh, n_samples, seed=seed)
    occupied = np.zeros(shape, bool)
    cell = np.clip(np.round((samples - origin) / voxel).astype(np.int64), 0, np.array(shape) - 1)
    occupied[tuple(cell.T)] = True
    shell = ndimage.binary_dilation(occupied, iterations=int(np.ceil(EXACT_BAND_VOXELS)) + 1)
    shell_idx = np.argwhere(shell)
    shell_pts = origin + voxel * shell_idx  # (S, 3) m

    dist = _distance_via_samples(mesh, shell_pts, samples, sample_face)
    inside_shell = mesh.contains(shell_pts)

    # elsewhere: voxel-accurate distance transform, sign from the connected region outside the shell
    far = ndimage.distance_transform_edt(~occupied) * voxel
    regions, _ = ndimage.label(~shell)
    border = np.unique(
        np.concatenate(
            [regions[[0, -1]].ravel(), regions[:, [0, -1]].ravel(), regions[:, :, [0, -1]].ravel()]
        )
    )
    inside = ~shell & ~np.isin(regions, border[border > 0])
    values = np.where(inside, -far, far)
    values[tuple(shell_idx.T)] = np.where(inside_shell, -dist, dist)
    values = values + np.random.default_rng(seed).normal(0.0, SDF_NOISE_M, shape)
    values = values.astype(np.float32)
    return SignedDistanceGrid(values, np.asarray(origin, np.float64), voxel)
