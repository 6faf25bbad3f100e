"""``RGBDFrame``: one camera frame (colour, metric depth, intrinsics, optional masks and segmentation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics, depth_to_points


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """One camera frame, validated on construction.

    Attributes:
        rgb: (H, W, 3) uint8 colour.
        depth: (H, W) float32 depth, metres, 0 = no reading (converted to float32 if another float).
        intrinsics: the camera of this image (its size must be W × H).
        mask: (H, W) bool workspace mask (None = everything); nonzero integers are accepted as True.
        label: (H, W) int32 segmentation as in GraspNet's label PNG: 0 background, k = object id k − 1.
        target: (H, W) bool pixels of the object(s) wanted (a detector's or a user's mask; None = any
            object): grasps are kept only where their seed point's pixel lies in it, while the network
            and the collision filter still see the whole workspace (``mask``), neighbours included.
    """

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    mask: np.ndarray | None = None
    label: np.ndarray | None = None
    target: np.ndarray | None = None

    def __post_init__(self) -> None:
        rgb = np.asarray(self.rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise InputError(f"RGBDFrame.rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
        depth = np.asarray(self.depth)
        if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
            raise InputError(
                f"RGBDFrame.depth: expected (H, W) float metres, got {depth.shape} {depth.dtype} "
                "(convert raw depth with geometry.camera.depth_to_metres)"
            )
        if depth.shape != rgb.shape[:2]:
            raise InputError(
                f"RGBDFrame: rgb is {rgb.shape[1]}x{rgb.shape[0]} (W x H) "
                f"but depth is {depth.shape[1]}x{depth.shape[0]}"
            )
        depth = depth.astype(np.float32, copy=False)
        if not np.isfinite(depth).all() or (depth < 0).any():
            raise InputError("RGBDFrame.depth: values must be finite and ≥ 0 (0 = no reading)")
        self.intrinsics.check_image(depth.shape, "RGBDFrame depth")
        object.__setattr__(self, "rgb", rgb)
        object.__setattr__(self, "depth", depth)
        for name in ("mask", "target"):
            value = getattr(self, name)
            if value is not None:
                mask = np.asarray(value)
                if mask.shape != depth.shape:
                    raise InputError(f"RGBDFrame.{name}: expected shape {depth.shape}, got {mask.shape}")
                object.__setattr__(self, name, mask if mask.dtype == bool else mask != 0)
        if self.label is not None:
            label = np.asarray(self.label)
            if label.shape != depth.shape or not np.issubdtype(label.dtype, np.integer):
                raise InputError(
                    f"RGBDFrame.label: expected an integer array of shape {depth.shape}, got {label.shape} "
                    f"{label.dtype}"
                )
            object.__setattr__(self, "label", label.astype(np.int32, copy=False))

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``."""
        return (int(self.depth.shape[0]), int(self.depth.shape[1]))

    def valid_mask(self) -> np.ndarray:
        """(H, W) bool: depth reading present and inside the workspace mask (if any)."""
        valid = self.depth > 0
        return valid if self.mask is None else valid & self.mask

    def target_mask(self) -> np.ndarray:
        """(H, W) bool: the valid pixels (:meth:`valid_mask`) in the target (all of them without one)."""
        valid = self.valid_mask()
        return valid if self.target is None else valid & self.target

    def on_target(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: each camera-frame point (N, 3), metres, projects into a :meth:`target_mask` pixel.

        A point back-projected from a pixel (the network's seeds are) projects back onto that pixel;
        points behind the camera or outside the image are off target.
        """
        p = np.asarray(points, np.float64).reshape(-1, 3)
        if self.target is None:
            return np.ones(len(p), bool)
        inside, k, (h, w) = self.target_mask(), self.intrinsics, self.shape
        z = p[:, 2]
        front = z > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            cols = np.rint(np.where(front, p[:, 0] * k.fx / z + k.cx, -1)).astype(np.int64)
            rows = np.rint(np.where(front, p[:, 1] * k.fy / z + k.cy, -1)).astype(np.int64)
        ok = front & (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
        out = np.zeros(len(p), bool)
        out[ok] = inside[rows[ok], cols[ok]]
        return out

    def point_map(self) -> np.ndarray:
        """(H, W, 3) float32 organised points, metres, camera frame; (0, 0, 0) where depth is 0.

        Computed once per frame and shared by :meth:`with_mask` copies (a read-only array: the workspace
        mask, the point sampling and the geometric channels all back-project the same depth).
        """
        cached = self.__dict__.get("_point_map")
        if cached is None:
            cached = depth_to_points(self.depth, self.intrinsics)
            cached.setflags(write=False)
            object.__setattr__(self, "_point_map", cached)
        return cached

    def valid_pixels(self) -> np.ndarray:
        """(N, 2) int64 ``(row, col)`` of the valid pixels, row-major order (the order of ``point_cloud``)."""
        return np.argwhere(self.valid_mask())

    def point_cloud(self) -> np.ndarray:
        """(N, 3) float32 points of the valid pixels (``valid_mask``), metres, camera frame, row-major."""
        return self.point_map()[self.valid_mask()]

    def target_cloud(self) -> np.ndarray:
        """(N, 3) float32 points of the target's valid pixels (:meth:`target_mask`), metres, camera frame."""
        return self.point_map()[self.target_mask()]

    def with_mask(self, mask: np.ndarray | None) -> RGBDFrame:
        """The same frame with another workspace mask (the same target)."""
        out = RGBDFrame(self.rgb, self.depth, self.intrinsics, mask, self.label, self.target)
        if "_point_map" in self.__dict__:  # same depth and camera: the same points
            object.__setattr__(out, "_point_map", self.__dict__["_point_map"])
        return out
