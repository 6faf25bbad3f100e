"""Jaw contacts found the way graspnetAPI's dex-net finds them: stepping along the line on an SDF grid.

When a dataset ships ``textured.sdf`` (GraspNet-1Billion does; so does ``edgegrasp synth``), the
official metric's contacts come from that grid, not from the exact surface, and differ from ray hits
in ways that change μ bins: a path that grazes the surface within the band counts as a contact, and a
path whose SDF is linear across the crossing (a flat face at the very end of the path) finds none.
This module reproduces that search, vectorised over jaws (re-implemented from dex-net's
``ParallelJawPtGrasp3D.find_contact`` and ``Sdf3D.find_zero_crossing_quadratic``):

* each jaw's path from ``start`` over ``reach`` is sampled at ``max(int(2·reach / voxel), 3)``
  evenly spaced points (dex-net's two samples per voxel over half the width);
* the SDF is read by trilinear interpolation of the grid (grid coordinates ``(p − origin) / voxel``);
* the contact is at the first sample ``i`` with ``|sdf| < voxel·√2/2`` whose three-sample window —
  ``(i−1, i, i+1)``, or ``(0, 1, 2)`` at the start and ``(n−3, n−2, n−1)`` at the end — gives a
  quadratic zero crossing (a root in [0, 10] grid units, else the parabola's vertex, within ±1 grid
  unit of the window's first sample; none when the quadratic term is below 1e-10), and, except at
  the end, whose next sample is not closer to the surface;
* the contact point must itself lie within the surface band, or the jaw has no contact.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import map_coordinates

from edgegrasp.data.sdf_file import SdfGrid

SURFACE_BAND_VOXELS = float(np.sqrt(2.0) / 2.0)
"""A point is on the surface when ``|sdf|`` is below this many voxels (dex-net ``Sdf3D.surface_thresh``)."""
MIN_PATH_SAMPLES = 3
"""dex-net samples each jaw's path at ``max(int(width / voxel), 3)`` points."""
QUADRATIC_EPS = 1e-10
"""dex-net gives up on a zero crossing when the fitted quadratic term is smaller than this."""
ROOT_RANGE = (0.0, 10.0)
"""Roots of the fitted quadratic that count, grid units from the window's first sample."""
CROSSING_WINDOW = 1.0
"""The accepted crossing lies within this many grid units of the window's first sample (dex-net ``eps``)."""


class SdfField:
    """A signed distance grid with dex-net's trilinear lookup (model frame, metres)."""

    def __init__(self, sdf: SdfGrid) -> None:
        self.values = np.asarray(sdf.values, dtype=np.float64)
        self.origin = np.asarray(sdf.origin, dtype=np.float64)
        self.voxel = float(sdf.voxel_size)
        self.band = SURFACE_BAND_VOXELS * self.voxel

    def signed(self, points: np.ndarray) -> np.ndarray:
        """(n,) signed distances, metres, of (n, 3) points; clamped at the grid border."""
        coords = (np.asarray(points, dtype=np.float64).reshape(-1, 3) - self.origin) / self.voxel
        return map_coordinates(self.values, coords.T, order=1, mode="nearest")

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(n,) unsigned distances, metres."""
        return np.abs(self.signed(points))


def _zero_crossings(y1: np.ndarray, y2: np.ndarray, y3: np.ndarray, h: np.ndarray) -> np.ndarray:
    """dex-net's quadratic zero crossing through samples at t = 0, h, 2h (grid units): t, or NaN."""
    w0 = (y3 - 2.0 * y2 + y1) / (2.0 * h**2)
    w1 = (y2 - y1) / h - w0 * h
    w2 = y1
    out = np.full(len(y1), np.nan)
    ok = np.abs(w0) >= QUADRATIC_EPS
    if not ok.any():
        return out
    a, b, c = w0[ok], w1[ok], w2[ok]
    companion = np.zeros((len(a), 2, 2))
    companion[:, 0, 0], companion[:, 0, 1], companion[:, 1, 0] = -b / a, -c / a, 1.0
    roots = np.linalg.eigvals(companion)  # numpy.roots' method, so the root order is dex-net's too
    valid = (np.imag(roots) == 0) & (np.real(roots) >= ROOT_RANGE[0]) & (np.real(roots) <= ROOT_RANGE[1])
    last = np.where(valid[:, 1], 1, 0)  # dex-net keeps the last valid root of the list
    t = np.where(valid.any(axis=1), np.real(roots[np.arange(len(a)), last]), -b / (2.0 * a))
    out[ok] = np.where(np.abs(t) <= CROSSING_WINDOW, t, np.nan)
    return out


def sdf_line_contacts(
    field: SdfField, starts: np.ndarray, directions: np.ndarray, reach: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """First contact of each jaw moving from ``starts`` along ``directions`` over ``reach``.

    Args:
        field: the object's SDF.
        starts: (n, 3) jaw start points, metres, model frame.
        directions: (n, 3) unit directions.
        reach: (n,) path lengths, metres.
    Returns:
        found (n,) bool and points (n, 3) float64 contact points (NaN where not found).
    """
    n = len(starts)
    found = np.zeros(n, dtype=bool)
    points = np.full((n, 3), np.nan)
    if n == 0:
        return found, points
    samples = np.maximum((2.0 * reach / field.voxel).astype(np.int64), MIN_PATH_SAMPLES)
    first = np.r_[0, np.cumsum(samples)[:-1]]
    jaw = np.repeat(np.arange(n), samples)
    index = np.arange(samples.sum()) - first[jaw]  # sample number within its jaw
    step = reach / (samples - 1)  # metres
    xyz = starts[jaw] + (index * step[jaw])[:, None] * directions[jaw]
    sdf = field.signed(xyz)
    last = samples[jaw] - 1
    # three-sample window and whether the next sample must not be closer (all but the last sample)
    lo = np.where(index == 0, 0, np.where(index == last, index - 2, index - 1)) + first[jaw]
    following = np.minimum(index + 1, last) + first[jaw]
    candidate = np.abs(sdf) < field.band
    candidate &= (index == last) | ~(np.abs(sdf[following]) < np.abs(sdf))
    cand = np.nonzero(candidate)[0]
    t = _zero_crossings(sdf[lo[cand]], sdf[lo[cand] + 1], sdf[lo[cand] + 2], step[jaw[cand]] / field.voxel)
    cand, t = cand[np.isfinite(t)], t[np.isfinite(t)]
    if len(cand) == 0:
        return found, points
    keep = np.r_[True, jaw[cand][1:] != jaw[cand][:-1]]  # the first accepted sample of each jaw
    cand, t = cand[keep], t[keep]
    owner = jaw[cand]
    contact = xyz[lo[cand]] + (t * field.voxel)[:, None] * directions[owner]
    on_surface = np.abs(field.signed(contact)) < field.band  # dex-net: no normal off the surface
    found[owner[on_surface]] = True
    points[owner[on_surface]] = contact[on_surface]
    return found, points
