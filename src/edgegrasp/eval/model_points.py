"""Point sets the evaluator tests grasps against: voxel-sampled model points and the table grid.

graspnetAPI's ``eval_scene`` reads each object's ``nontextured.ply`` vertices, down-samples them with
Open3D's ``voxel_down_sample(0.008)`` (one point per occupied voxel: the mean of the points in it) and
adds a regular grid of table points (reference E.1, A.5). Both are re-implemented here in numpy so
that the project needs no Open3D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edgegrasp.eval.protocol import MODEL_VOXEL_SIZE
from edgegrasp.geometry.downsample import voxel_downsample

TABLE_SIZE = (1.0, 1.0, 0.05)
"""Extent of the table point block along the table frame's x, y, z, metres (graspnetAPI eval_scene)."""
TABLE_OFFSET = (-0.5, -0.5, -0.05)
"""Minimum corner of the table block in the table frame, metres (its top face is the plane z = 0)."""
TABLE_GRID = 0.008
"""Nominal spacing of the table grid, metres: ``int(extent / grid)`` samples per axis, ends included."""


def voxel_sample_points(points: np.ndarray, voxel_size: float = MODEL_VOXEL_SIZE) -> np.ndarray:
    """graspnetAPI's ``voxel_sample_points``: one point per occupied 8 mm voxel, the mean of its points.

    Open3D's grid placement (half a voxel below the minimum corner), via
    :func:`edgegrasp.geometry.downsample.voxel_downsample`; equal to graspnetAPI's output up to row order.

    Args:
        points: (N, 3) float, metres, any frame (the ply vertices, model frame).
        voxel_size: voxel edge, metres.
    Returns:
        (M, 3) float64 voxel means, metres, same frame, rows sorted by voxel index.
    """
    return voxel_downsample(points, voxel_size)


def table_points(
    size: tuple[float, float, float] = TABLE_SIZE,
    offset: tuple[float, float, float] = TABLE_OFFSET,
    grid: float = TABLE_GRID,
) -> np.ndarray:
    """The evaluator's table: a block of grid points (graspnetAPI ``create_table_points``).

    Args:
        size: (lx, ly, lz) extent, metres.
        offset: minimum corner, metres, table frame.
        grid: nominal spacing, metres; each axis gets ``int(l / grid)`` evenly spaced samples over
            ``[0, l]`` (so the real spacing is slightly larger than ``grid``, as in graspnetAPI).
    Returns:
        (nx·ny·nz, 3) float64 points, metres, table frame (z up, top face at z = offset_z + lz).
    """
    return _grid_points(table_axes(size, offset, grid))


def table_axes(
    size: tuple[float, float, float] = TABLE_SIZE,
    offset: tuple[float, float, float] = TABLE_OFFSET,
    grid: float = TABLE_GRID,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample positions of :func:`table_points` along the table frame's x, y and z, metres."""
    return tuple(np.linspace(0.0, length, int(length / grid)) + o for length, o in zip(size, offset))


def _grid_points(axes: tuple[np.ndarray, ...]) -> np.ndarray:
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.reshape(-1) for m in mesh], axis=1)


@dataclass(frozen=True, eq=False)
class TableGrid:
    """The evaluator's table points, kept as a regular grid in the table frame and posed in a camera.

    Cropping it to a box only builds the grid cells near that box, instead of transforming all
    ~94,000 points every frame.

    Attributes:
        axes: sample positions along the table frame's x, y, z, metres.
        table_to_camera: (4, 4) float64 table frame → camera frame.
    """

    axes: tuple[np.ndarray, np.ndarray, np.ndarray]
    table_to_camera: np.ndarray

    @classmethod
    def graspnet(cls, table_to_camera: np.ndarray) -> TableGrid:
        """GraspNet's table (``TABLE_SIZE``, ``TABLE_OFFSET``, ``TABLE_GRID``) seen from a camera."""
        return cls(axes=table_axes(), table_to_camera=np.asarray(table_to_camera, dtype=np.float64))

    def points(self) -> np.ndarray:
        """(T, 3) float64 all table points, metres, camera frame."""
        return transform_points(_grid_points(self.axes), self.table_to_camera)

    def points_in_box(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(M, 3) camera-frame table points strictly inside the camera-frame box ``lo < p < hi``."""
        corners = np.stack(np.meshgrid(*zip(lo, hi), indexing="ij"), axis=-1).reshape(-1, 3)
        in_table = transform_points(corners, np.linalg.inv(self.table_to_camera))
        t_lo, t_hi = in_table.min(axis=0), in_table.max(axis=0)  # a superset of the box, table frame
        sub = tuple(a[(a >= l_) & (a <= h_)] for a, l_, h_ in zip(self.axes, t_lo, t_hi))
        if any(len(a) == 0 for a in sub):
            return np.zeros((0, 3))
        points = transform_points(_grid_points(sub), self.table_to_camera)
        return points[np.all((points > lo) & (points < hi), axis=1)]


def transform_points(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """Apply a rigid 4×4 transform to (N, 3) points: ``p' = R p + t`` (float64, metres)."""
    t = np.asarray(transform, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ t[:3, :3].T + t[:3, 3]
