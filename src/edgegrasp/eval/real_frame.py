"""On-object share of predicted grasps on a real frame that has no ground-truth object meshes.

A real RealSense frame (GraspNet layout: ``color.png``, ``depth.png``, ``meta.mat``,
``workspace_mask.png``) cannot be scored with the AP metric, but one can still ask whether the
predicted grasps sit on the objects or on the table. The recipe:

1. back-project the depth inside the workspace mask (:meth:`RGBDFrame.point_cloud`), camera frame, metres;
2. fit the table plane by a seeded RANSAC (:func:`fit_plane_ransac`), its normal turned towards the camera;
3. object points = points more than :data:`OBJECT_MIN_HEIGHT_M` above that plane
   (:func:`points_above_plane`), minus an optional excluded image polygon (e.g. a robot's base plate,
   which is raised above the table but is no object);
4. a grasp is *on an object* when its centre (``GraspSet.translations``) lies within
   :data:`ON_OBJECT_RADIUS_M` of an object point (:func:`on_object`); a grasp whose centre projects into
   the excluded polygon is *on the base plate* (:func:`in_polygon`), reported separately.

:func:`segment_objects` does steps 1–3 for a frame, :func:`score_grasps` step 4 for its top-k grasps.
Used by ``benchmarks/bench_real_frame.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from scipy.spatial import cKDTree

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics, points_to_pixels
from edgegrasp.geometry.plane import (  # noqa: F401  (the plane fit's names, as before it moved)
    PLANE_INLIER_THRESHOLD_M,
    PLANE_RANSAC_ITERATIONS,
    PLANE_RANSAC_SEED,
    Plane,
    PlaneFit,
    fit_plane_ransac,
)
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.viz.overlay import draw_grasps

OBJECT_MIN_HEIGHT_M = 0.01
"""A point more than 1 cm above the table plane is an object point."""
ON_OBJECT_RADIUS_M = 0.015
"""A grasp centre within 1.5 cm of an object point is on an object."""
TOP_K = 20
"""Grasps scored per frame (the best by score)."""

Polygon = Sequence[tuple[float, float]]
"""Image polygon: ``(u, v)`` = (column, row) pixel vertices, in order."""
REALSENSE_EXAMPLE_BASE_PLATE: tuple[tuple[int, int], ...] = (
    (748, 0), (978, 0), (978, 720), (945, 720), (924, 618), (902, 242), (805, 228),
)
"""The robot's base plate at the upper right of the shared 1280×720 RealSense example frame
(``shared/data/realsense_example``), ``(u, v)`` pixels: raised 2–4 cm above the table, so it would
otherwise count as object. Drawn by eye on ``color.png`` and the height map: its left edge runs along the
plate's black rim, its lower edge along the top of the red cracker box and the depth shadow on the box's
right side, so that no box pixel is inside."""


def points_above_plane(points: np.ndarray, plane: Plane, min_height_m: float = OBJECT_MIN_HEIGHT_M
                       ) -> np.ndarray:
    """(N, 3) points, metres → (N,) bool: more than ``min_height_m`` above the plane (camera side)."""
    return plane.height(points) > min_height_m


def polygon_mask(polygon: Polygon | None, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: the pixels inside an image polygon (its outline included); all False for None."""
    height, width = shape
    if polygon is None:
        return np.zeros(shape, dtype=bool)
    vertices = [(float(u), float(v)) for u, v in polygon]
    if len(vertices) < 3:
        raise InputError(f"polygon: need at least 3 (u, v) vertices, got {len(vertices)}")
    image = Image.new("1", (width, height), 0)
    ImageDraw.Draw(image).polygon(vertices, fill=1, outline=1)
    return np.asarray(image, dtype=bool)


def in_polygon(points: np.ndarray, intrinsics: CameraIntrinsics, region: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame points, metres → (N,) bool: their projected pixel lies in ``region``.

    Args:
        points: (N, 3) metres, camera frame.
        intrinsics: the camera of ``region``.
        region: (H, W) bool pixel mask (e.g. :func:`polygon_mask`).
    Returns:
        (N,) bool; points projecting outside the image or behind the camera are False.
    """
    uv = points_to_pixels(np.asarray(points, dtype=np.float64).reshape(-1, 3), intrinsics)
    inside = np.isfinite(uv).all(axis=1)
    cols = np.rint(np.where(inside, uv[:, 0], -1)).astype(np.int64)
    rows = np.rint(np.where(inside, uv[:, 1], -1)).astype(np.int64)
    inside &= (cols >= 0) & (cols < region.shape[1]) & (rows >= 0) & (rows < region.shape[0])
    out = np.zeros(len(uv), dtype=bool)
    out[inside] = region[rows[inside], cols[inside]]
    return out


def object_distance(centres: np.ndarray, object_points: np.ndarray) -> np.ndarray:
    """(N, 3) grasp centres, metres → (N,) float64 distance to the nearest of (M, 3) object points, metres.

    No object points: all ``inf``.
    """
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    if len(c) == 0 or len(obj) == 0:
        return np.full(len(c), np.inf)
    distance, _ = cKDTree(obj).query(c)
    return np.asarray(distance, dtype=np.float64)


def on_object(centres: np.ndarray, object_points: np.ndarray, radius_m: float = ON_OBJECT_RADIUS_M
              ) -> np.ndarray:
    """(N, 3) grasp centres, metres → (N,) bool: within ``radius_m`` of some (M, 3) object point.

    No object points: all False.
    """
    return object_distance(centres, object_points) <= radius_m


def on_object_share(centres: np.ndarray, object_points: np.ndarray, radius_m: float = ON_OBJECT_RADIUS_M
                    ) -> float:
    """Share in [0, 1] of the (N, 3) grasp centres within ``radius_m`` of an object point; NaN for N = 0."""
    hits = on_object(centres, object_points, radius_m)
    return float(hits.mean()) if hits.size else float("nan")


@dataclass(frozen=True)
class ObjectSegmentation:
    """What counts as object in one frame.

    Attributes:
        plane: the fitted table plane (normal towards the camera).
        valid: (H, W) bool, depth reading inside the workspace mask.
        excluded: (H, W) bool, the excluded polygon (all False when there is none).
        height: (H, W) float32 height above the plane, metres (0 outside ``valid``).
        objects: (H, W) bool, valid, not excluded, more than ``min_height_m`` above the plane.
        object_points: (M, 3) float64 camera-frame points of ``objects``, metres.
        min_height_m: the object threshold used.
    """

    plane: Plane
    valid: np.ndarray
    excluded: np.ndarray
    height: np.ndarray
    objects: np.ndarray
    object_points: np.ndarray
    min_height_m: float

    @property
    def object_share(self) -> float:
        """Share of the valid, non-excluded pixels that are object pixels."""
        considered = int((self.valid & ~self.excluded).sum())
        return float(self.objects.sum()) / considered if considered else 0.0


def segment_objects(
    frame: RGBDFrame,
    exclude_polygon: Polygon | None = None,
    min_height_m: float = OBJECT_MIN_HEIGHT_M,
    iterations: int = PLANE_RANSAC_ITERATIONS,
    threshold_m: float = PLANE_INLIER_THRESHOLD_M,
    seed: int = PLANE_RANSAC_SEED,
) -> ObjectSegmentation:
    """Table plane and object points of a real frame (its ``mask`` is the workspace).

    The plane is fitted on the valid points outside the excluded polygon.

    Args:
        frame: the frame (depth in metres).
        exclude_polygon: optional ``(u, v)`` pixel polygon that is never object (e.g. a robot base plate).
        min_height_m: object threshold above the plane, metres.
        iterations, threshold_m, seed: RANSAC settings (:func:`fit_plane_ransac`).
    Raises:
        InputError: fewer than 3 valid points outside the polygon.
    """
    valid = frame.valid_mask()
    excluded = polygon_mask(exclude_polygon, frame.shape)
    considered = valid & ~excluded
    point_map = frame.point_map().astype(np.float64)
    points = point_map[considered]
    fit = fit_plane_ransac(points, iterations, threshold_m, seed)
    height = np.zeros(frame.shape, dtype=np.float32)
    height[valid] = fit.plane.height(point_map[valid])
    objects = np.zeros(frame.shape, dtype=bool)
    objects[considered] = points_above_plane(points, fit.plane, min_height_m)
    return ObjectSegmentation(fit.plane, valid, excluded, height, objects, point_map[objects], min_height_m)


@dataclass(frozen=True)
class GraspScore:
    """Top-k grasps of one frame against its :class:`ObjectSegmentation`.

    Attributes:
        grasps: the scored grasps (the best ``top_k`` by score, sorted).
        distance: (N,) float64 distance of each centre to the nearest object point, metres.
        on_object: (N,) bool, ``distance`` within the radius.
        on_plate: (N,) bool, centre projects into the excluded polygon.
    """

    grasps: GraspSet
    distance: np.ndarray
    on_object: np.ndarray
    on_plate: np.ndarray

    @property
    def on_object_share(self) -> float:
        """Share of the scored grasps on an object (NaN for no grasps)."""
        return float(self.on_object.mean()) if len(self.grasps) else float("nan")

    @property
    def median_score(self) -> float:
        return float(np.median(self.grasps.scores)) if len(self.grasps) else float("nan")


def score_grasps(
    grasps: GraspSet,
    segmentation: ObjectSegmentation,
    intrinsics: CameraIntrinsics,
    top_k: int | None = TOP_K,
    radius_m: float = ON_OBJECT_RADIUS_M,
    by_score: bool = True,
) -> GraspScore:
    """Classify the best ``top_k`` grasps (camera frame, metres) as on an object / on the base plate (by
    score, or the first ``top_k`` in their given order with ``by_score`` False: a selection's order)."""
    best = grasps.sort_by_score() if by_score else grasps
    if top_k is not None:
        best = best[:top_k]
    distance = object_distance(best.translations, segmentation.object_points)
    return GraspScore(
        grasps=best,
        distance=distance,
        on_object=distance <= radius_m,
        on_plate=in_polygon(best.translations, intrinsics, segmentation.excluded),
    )


# ---------------------------------------------------------------------------------------------- files
@dataclass(frozen=True)
class RealFrameFiles:
    """A frame folder in GraspNet layout (``mask`` None when it has no ``workspace_mask.png``)."""

    color: Path
    depth: Path
    meta: Path
    mask: Path | None
    depth_scale: float

    @classmethod
    def from_folder(cls, folder: str | Path) -> RealFrameFiles:
        """Files of ``folder``; ``depth_scale`` is ``factor_depth`` of ``meta.mat`` (default 1000).

        Raises:
            FileNotFoundError: ``color.png``, ``depth.png`` or ``meta.mat`` is missing.
        """
        from scipy.io import loadmat

        folder = Path(folder)
        paths = {name: folder / name for name in ("color.png", "depth.png", "meta.mat")}
        for path in paths.values():
            if not path.is_file():
                raise FileNotFoundError(f"real frame: {path} not found (expected GraspNet layout)")
        meta = loadmat(str(paths["meta.mat"]))
        scale = float(np.asarray(meta["factor_depth"]).reshape(-1)[0]) if "factor_depth" in meta else 1000.0
        mask = folder / "workspace_mask.png"
        return cls(paths["color.png"], paths["depth.png"], paths["meta.mat"],
                   mask if mask.is_file() else None, scale)

    def read(self) -> RGBDFrame:
        """The frame, depth in metres, workspace mask attached."""
        from edgegrasp.data.graspnet import read_frame

        return read_frame(self.color, self.depth, self.meta, self.mask, self.depth_scale)


# ---------------------------------------------------------------------------------------------- picture
OBJECT_TINT = (40, 220, 60)
"""Colour blended over object pixels."""
EXCLUDED_TINT = (230, 40, 200)
"""Colour blended over the excluded polygon."""
TINT_ALPHA = 0.45
"""Blend weight of those tints."""
OUTSIDE_DIM = 0.45
"""Brightness factor of the pixels outside the workspace (or without depth)."""


def tint_segmentation(rgb: np.ndarray, segmentation: ObjectSegmentation) -> np.ndarray:
    """(H, W, 3) uint8 image with object pixels tinted green, the excluded polygon magenta and the
    pixels outside the workspace dimmed."""
    out = np.asarray(rgb, dtype=np.float64).copy()
    out[~segmentation.valid & ~segmentation.excluded] *= OUTSIDE_DIM
    for region, colour in ((segmentation.objects, OBJECT_TINT), (segmentation.excluded, EXCLUDED_TINT)):
        out[region] = (1 - TINT_ALPHA) * out[region] + TINT_ALPHA * np.asarray(colour, dtype=np.float64)
    return np.clip(out, 0, 255).astype(np.uint8)
MARKER_RADIUS_PX = 5
"""Radius of the circle drawn at each grasp centre."""
ON_OBJECT_MARKER = (0, 255, 0)
OFF_OBJECT_MARKER = (255, 40, 40)
ON_PLATE_MARKER = (255, 0, 255)
POLYGON_OUTLINE = (255, 255, 255)


def draw_score(
    frame: RGBDFrame,
    segmentation: ObjectSegmentation,
    score: GraspScore,
    polygon: Polygon | None = None,
    line_width: int = 2,
    caption: str | None = None,
) -> Image.Image:
    """The frame with the segmentation tinted (:func:`tint_segmentation`), the excluded polygon outlined,
    the scored grasps drawn by :func:`edgegrasp.viz.overlay.draw_grasps` (coloured by score) and a circle
    at each grasp centre: green on an object, red off, magenta on the base plate."""
    image = draw_grasps(tint_segmentation(frame.rgb, segmentation), score.grasps, frame.intrinsics,
                        line_width=line_width)
    draw = ImageDraw.Draw(image)
    if polygon is not None:
        vertices = [(float(u), float(v)) for u, v in polygon]
        draw.line([*vertices, vertices[0]], fill=POLYGON_OUTLINE, width=line_width)
    uv = points_to_pixels(score.grasps.translations, frame.intrinsics)
    for (u, v), hit, plate in zip(uv, score.on_object, score.on_plate):
        if not np.isfinite([u, v]).all():
            continue
        colour = ON_PLATE_MARKER if plate else ON_OBJECT_MARKER if hit else OFF_OBJECT_MARKER
        r = MARKER_RADIUS_PX
        draw.ellipse([u - r, v - r, u + r, v + r], outline=colour, width=line_width)
    if caption:
        draw.rectangle([0, 0, 8 + 7 * len(caption), 18], fill=(0, 0, 0))
        draw.text((4, 3), caption, fill=(255, 255, 255))
    return image
