"""Grasps drawn on the RGB image, coloured by score."""

from __future__ import annotations

from functools import cache
from importlib import resources

import numpy as np
from PIL import Image, ImageDraw

from edgegrasp.geometry.camera import CameraIntrinsics, points_to_pixels
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.viz.gripper_geometry import gripper_skeleton

SCORE_COLORMAP = "plasma"
"""Matplotlib colour map for scores (dark = low, bright = high), shipped as a lookup table in
``edgegrasp/assets/colormaps/`` (``scripts/make_colormap_lut.py``; plasma is CC0) so that drawing needs no
matplotlib import (~0.1 s of a ``predict`` run)."""
COLORMAP_PARTS = ("assets", "colormaps")  # matplotlib's plasma is CC0 (public domain): shippable as data
SKELETON_SEGMENTS = ((0, 1), (2, 3), (3, 4), (4, 5))
"""Point pairs of ``gripper_skeleton`` drawn as lines."""


@cache
def colormap_lut(name: str = SCORE_COLORMAP) -> np.ndarray:
    """(256, 3) float64 RGB table of a shipped colour map (matplotlib's entries), read once."""
    ref = resources.files("edgegrasp").joinpath(*COLORMAP_PARTS, f"{name}_rgb.npy")
    with resources.as_file(ref) as path:
        table = np.load(path)
    table.setflags(write=False)
    return table


def colormap_rgb(x: np.ndarray, name: str = SCORE_COLORMAP) -> np.ndarray:
    """Floats in [0, 1] → (..., 3) float64 RGB, exactly as matplotlib's ``Colormap.__call__`` indexes floats
    (``x * N``, 1 → N - 1, out of range → the end colours, truncation to int; NaN → black, its "bad" colour
    less alpha)."""
    lut = colormap_lut(name)
    n = len(lut)
    xa = np.array(x, dtype=np.float64) * n
    xa[xa == n] = n - 1
    bad = np.isnan(xa)
    with np.errstate(invalid="ignore"):
        index = np.clip(xa, 0, n - 1).astype(int)
    rgb = lut[np.where(bad, 0, index)]
    rgb[bad] = 0.0
    return rgb


def score_colors(scores: np.ndarray) -> np.ndarray:
    """(N,) scores → (N, 3) uint8 RGB colours, min-max normalised over the set."""
    s = np.asarray(scores, dtype=np.float64)
    if s.size == 0:
        return np.zeros((0, 3), np.uint8)
    span = s.max() - s.min()
    t = (s - s.min()) / span if span > 0 else np.ones_like(s)
    return (colormap_rgb(0.15 + 0.85 * t) * 255).astype(np.uint8)


def draw_grasps(
    rgb: np.ndarray,
    grasps: GraspSet,
    intrinsics: CameraIntrinsics,
    gripper: GripperSpec = GRASPNET_GRIPPER,
    line_width: int = 2,
    colors: np.ndarray | None = None,
) -> Image.Image:
    """Draw grasps (camera frame, metres) as gripper outlines projected onto the image.

    Args:
        rgb: (H, W, 3) uint8 image the intrinsics belong to.
        grasps: grasps in that camera's frame.
        colors: optional (N, 3) uint8 colours; default: by score (best drawn last, on top).
    Returns:
        A PIL RGB image.
    """
    intrinsics.check_image(np.asarray(rgb).shape, "rgb")
    image = Image.fromarray(np.asarray(rgb, dtype=np.uint8)).convert("RGB")
    if len(grasps) == 0:
        return image
    order = np.argsort(grasps.scores, kind="stable")  # worst first, best on top
    grasps = grasps[order]
    colors = score_colors(grasps.scores) if colors is None else np.asarray(colors, np.uint8)[order]
    skeleton = gripper_skeleton(grasps, gripper)  # (N, 6, 3)
    uv = points_to_pixels(skeleton.reshape(-1, 3), intrinsics).reshape(len(grasps), 6, 2)
    draw = ImageDraw.Draw(image)
    for pts, color in zip(uv, colors):
        if not np.isfinite(pts).all():
            continue  # part of the gripper is behind the camera
        for a, b in SKELETON_SEGMENTS:
            draw.line([tuple(pts[a]), tuple(pts[b])], fill=tuple(int(c) for c in color), width=line_width)
    return image
