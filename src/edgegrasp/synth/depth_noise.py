"""RealSense-like depth noise for rendered z-depth (on by default in ``edgegrasp synth``).

Applied in this order to a clean (H, W) depth map in metres (0 = no reading):

1. **stereo shadow**: a pixel the second imager (``baseline`` m along camera +x) cannot see is
   invalid. A pixel at column u and depth z appears at ``u − fx·b/z`` in the other view; it is hidden
   when some pixel to its right lands at or left of it there (one running minimum per row). This is
   the invalid band on the left of objects that a D435 shows;
2. **edge dropout**: pixels within ``edge_radius`` px of a depth jump larger than ``edge_jump`` m are
   dropped with probability ``edge_drop_prob``;
3. **grazing dropout**: pixels whose surface is seen at more than ``grazing_deg`` from its normal
   (normal from the depth gradient) are dropped;
4. **axial noise**: ``σ(z) = σ_d · z² / (f_IR · b)`` (disparity noise ``σ_d`` px), half white and half
   spatially correlated (a ``correlated_cell`` px grid, bilinearly upsampled), like block matching;
5. **speckle holes**: seeds with probability ``speckle_prob`` grown into blobs of
   ``speckle_radius`` px; then quantisation to ``quantum`` m (1 mm, the uint16 PNG unit);
6. **dark and shiny surfaces** (only when the rendered colour image is given, as ``--appearance
   random`` does): stereo matching fails on surfaces too dark to carry the projector's pattern and on
   specular highlights. Pixels darker than ``dark_luminance`` and brighter than ``shiny_luminance``
   are dropped in blobs (a coarse random field at ``dropout_cell`` px thresholded at
   ``dark_drop_prob`` / ``shiny_drop_prob``), like the holes a D435 shows on black plastic and metal;
7. **shiny materials** (when the renderer gives a per-pixel ``depth_drop`` share: shiny metal
   fixtures, ``synth.fixtures.FixtureLook.depth_drop``): pixels where the same blob field is below
   that share are dropped, whatever their brightness (a D435's patchy holes on polished or brushed
   metal). Shares the field of step 6, so it draws no extra random numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image
from scipy import ndimage

from edgegrasp.geometry.camera import CameraIntrinsics


@dataclass(frozen=True)
class DepthNoiseConfig:
    """Noise model constants (D435-like at 1280×720; pixel quantities scale with the image width).

    Attributes:
        enabled: apply noise at all.
        baseline: stereo baseline, m (D435: 50 mm).
        ir_focal: focal length of the IR imagers, px at 1280 wide (disparity noise reference).
        disparity_sigma: sub-pixel disparity noise σ_d, px.
        correlated_fraction: share of the axial noise variance that is spatially correlated.
        correlated_cell: correlation length of that part, px.
        edge_jump: depth discontinuity that triggers edge dropout, m.
        edge_radius: dilation of discontinuities, px.
        edge_drop_prob: drop probability near a discontinuity.
        grazing_deg: incidence angle beyond which a pixel is dropped, degrees.
        speckle_prob: per-pixel probability of a speckle hole seed.
        speckle_radius: (min, max) radius of the holes, px.
        quantum: depth quantisation, m.
        reference_width: image width the pixel constants are given for.
        dark_luminance: colour luminance (0–1) below which a surface counts as dark.
        dark_drop_prob: share of dark pixels without a reading.
        shiny_luminance: luminance above which a pixel counts as a specular highlight.
        shiny_drop_prob: share of highlight pixels without a reading.
        dropout_cell: size of the blobs of dark / shiny dropout, px.
    """

    enabled: bool = True
    baseline: float = 0.05
    ir_focal: float = 640.0
    disparity_sigma: float = 0.08
    correlated_fraction: float = 0.5
    correlated_cell: int = 8
    edge_jump: float = 0.01
    edge_radius: int = 2
    edge_drop_prob: float = 0.5
    grazing_deg: float = 80.0
    speckle_prob: float = 5e-4
    speckle_radius: tuple[int, int] = (1, 2)
    quantum: float = 0.001
    reference_width: int = 1280
    dark_luminance: float = 0.08
    dark_drop_prob: float = 0.6
    shiny_luminance: float = 0.97
    shiny_drop_prob: float = 0.7
    dropout_cell: int = 6


def stereo_shadow(depth: np.ndarray, fx: float, baseline: float) -> np.ndarray:
    """(H, W) bool: pixels that the second imager (at +baseline along x) cannot see.

    Args:
        depth: (H, W) float z-depth, m, 0 = none.
        fx: focal length, px.
        baseline: m.
    """
    valid = depth > 0
    shifted = np.where(
        valid, np.arange(depth.shape[1])[None, :] - fx * baseline / np.where(valid, depth, 1.0), np.inf
    )
    # smallest landing column among the pixels to the right (exclusive), per row
    right_min = np.minimum.accumulate(shifted[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate([right_min[:, 1:], np.full((depth.shape[0], 1), np.inf)], axis=1)
    return valid & (right_min <= shifted)


def grazing_mask(depth: np.ndarray, intrinsics: CameraIntrinsics, max_deg: float) -> np.ndarray:
    """(H, W) bool: pixels seen at more than ``max_deg`` from the surface normal.

    The normal is the cross product of the point map's central differences along u and v; the
    incidence angle is between it and the viewing ray (float32, component-wise for speed).
    """
    z = depth.astype(np.float32)
    v, u = np.indices(z.shape, dtype=np.float32)
    x = (u - np.float32(intrinsics.cx)) * z / np.float32(intrinsics.fx)
    y = (v - np.float32(intrinsics.cy)) * z / np.float32(intrinsics.fy)

    def diff(a: np.ndarray, axis: int) -> np.ndarray:
        out = np.zeros_like(a)
        if axis == 1:
            out[:, 1:-1] = a[:, 2:] - a[:, :-2]
        else:
            out[1:-1] = a[2:] - a[:-2]
        return out

    ux, uy, uz = diff(x, 1), diff(y, 1), diff(z, 1)
    vx, vy, vz = diff(x, 0), diff(y, 0), diff(z, 0)
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    dot = np.abs(nx * x + ny * y + nz * z)
    norm = np.sqrt((nx * nx + ny * ny + nz * nz) * (x * x + y * y + z * z))
    return (z > 0) & (norm > 0) & (dot < np.float32(np.cos(np.deg2rad(max_deg))) * norm)


def _depth_jumps(z: np.ndarray, edge_jump: float) -> np.ndarray:
    """(H, W) bool: both pixels of every horizontal or vertical neighbour pair whose depths differ by more
    than ``edge_jump`` m (step 2's edges)."""
    jump = np.zeros(z.shape, bool)
    dz_u = np.abs(np.diff(z, axis=1)) > edge_jump
    dz_v = np.abs(np.diff(z, axis=0)) > edge_jump
    jump[:, 1:] |= dz_u
    jump[:, :-1] |= dz_u
    jump[1:, :] |= dz_v
    jump[:-1, :] |= dz_v
    return jump


def _axial_noise(z: np.ndarray, rng: np.random.Generator, config: DepthNoiseConfig, px: float) -> np.ndarray:
    """Step 4: the axial depth error, m, ``σ(z)`` times half white and half cell-correlated normal noise."""
    h, w = z.shape
    ir_focal = config.ir_focal * px
    sigma = config.disparity_sigma * z**2 / (ir_focal * config.baseline)
    white = rng.standard_normal(z.shape) * np.sqrt(1 - config.correlated_fraction)
    cell = max(1, int(round(config.correlated_cell * px)))
    coarse = rng.standard_normal((h // cell + 2, w // cell + 2))
    correlated = ndimage.zoom(coarse, cell, order=1)[:h, :w] * np.sqrt(config.correlated_fraction)
    return sigma * (white + correlated)


def _speckle_holes(shape: tuple[int, int], rng: np.random.Generator, config: DepthNoiseConfig, px: float
                   ) -> np.ndarray:
    """Step 5: (H, W) bool holes, seeds grown into blobs of ``speckle_radius`` px."""
    seeds = rng.random(shape) < config.speckle_prob
    lo, hi = config.speckle_radius
    holes = np.zeros(shape, bool)
    for r in range(lo, hi + 1):  # a few radii; each a vectorised dilation of a share of the seeds
        share = seeds & (rng.integers(lo, hi + 1, shape) == r)
        r_px = max(1, int(round(r * px)))
        holes |= ndimage.binary_dilation(share, iterations=r_px)
    return holes


def add_depth_noise(
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    rng: np.random.Generator,
    config: DepthNoiseConfig = DepthNoiseConfig(),
    rgb: np.ndarray | None = None,
    depth_drop: np.ndarray | None = None,
) -> np.ndarray:
    """Noisy copy of a clean depth map.

    Args:
        depth: (H, W) float z-depth, m, 0 = none.
        intrinsics: its camera.
        rng: noise source.
        config: constants.
        rgb: (H, W, 3) uint8 colour image of the same view; enables step 6 (dark / shiny dropout).
        depth_drop: (H, W) float share of depth lost per pixel to its material (``RenderedView.
            depth_drop``); enables step 7.
    Returns:
        (H, W) float32 noisy depth, m, 0 = no reading, quantised to ``config.quantum``.
    """
    z = np.asarray(depth, np.float64).copy()
    if not config.enabled:
        return z.astype(np.float32)
    px = z.shape[1] / config.reference_width  # pixel constants scale with the image width
    invalid = stereo_shadow(z, intrinsics.fx, config.baseline)
    radius = max(1, int(round(config.edge_radius * px)))
    near_edge = ndimage.binary_dilation(_depth_jumps(z, config.edge_jump), iterations=radius)
    invalid |= near_edge & (rng.random(z.shape) < config.edge_drop_prob)
    invalid |= grazing_mask(z, intrinsics, config.grazing_deg)
    z = z + _axial_noise(z, rng, config, px)
    invalid |= _speckle_holes(z.shape, rng, config, px)
    if rgb is not None or depth_drop is not None:
        invalid |= surface_dropout(rgb, rng, config, px, depth_drop=depth_drop, shape=z.shape)

    z = np.round(z / config.quantum) * config.quantum
    z[invalid | (np.asarray(depth) <= 0)] = 0.0
    return np.clip(z, 0.0, None).astype(np.float32)


def surface_dropout(
    rgb: np.ndarray | None,
    rng: np.random.Generator,
    config: DepthNoiseConfig,
    px: float,
    depth_drop: np.ndarray | None = None,
    shape: tuple[int, int] | None = None,
) -> np.ndarray:
    """(H, W) bool: dark or highlight pixels (steps 6, from ``rgb`` (H, W, 3) uint8) and pixels of shiny
    materials (step 7, ``depth_drop`` (H, W) share in 0–1) whose depth is lost. ``shape`` (H, W) is
    needed only without ``rgb``."""
    h, w = rgb.shape[:2] if rgb is not None else (shape if shape is not None else depth_drop.shape)
    cell = max(1, int(round(config.dropout_cell * px)))
    coarse = rng.random((h // cell + 2, w // cell + 2), dtype=np.float32)
    size = (coarse.shape[1] * cell, coarse.shape[0] * cell)  # bilinear upsampling by Pillow (fast, C)
    field = np.asarray(Image.fromarray(coarse, mode="F").resize(size, Image.Resampling.BILINEAR))[:h, :w]
    out = np.zeros((h, w), bool)
    if rgb is not None:
        # Rec. 601 luminance in 0-255 (Pillow's "L" conversion, in C: R·299/1000 + G·587/1000 + B·114/1000)
        luma = np.asarray(Image.fromarray(np.ascontiguousarray(rgb, np.uint8), mode="RGB").convert("L"))
        out |= (luma < config.dark_luminance * 255.0) & (field < config.dark_drop_prob)
        out |= (luma > config.shiny_luminance * 255.0) & (field < config.shiny_drop_prob)
    if depth_drop is not None:
        out |= field < depth_drop
    return out
