"""What the network eats: one RGB-D frame → sampled points with pixels + the normalised image.

:func:`prepare_frame` is shared by training and inference, so both see exactly the same inputs:
points of the valid pixels (depth > 0 and inside the workspace mask) are sampled to N (without
replacement when there are enough, else all of them plus random repeats, as GSNet does); the image is
resized to the network size (antialiased bilinear) and normalised; each point keeps its pixel, mapped
into the resized image with the pixel-centre convention of ``CameraIntrinsics.scaled``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
import torch
import torch.nn.functional as F

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import depth_to_points
from edgegrasp.models.config import InputConfig

RGB_MAX = 255.0
"""uint8 colours are divided by this to get 0–1."""
NORMAL_X_CHANNEL = 3
"""Index of the normal's x component in an ``rgb_geometry`` network image (negated by a mirror)."""
MIN_VALID_SHARE = 0.5
"""A network-image pixel has depth when at least this share of the source pixels under it have one."""


@dataclass(frozen=True)
class ModelInputs:
    """A batch of network inputs (torch tensors on one device).

    Attributes:
        points: (B, N, 3) float32 points, metres, camera frame.
        pixels: (B, N, 2) float32 ``(u, v)`` = (column, row) of each point in the network image.
        colors: (B, N, 3) float32 RGB of each point, 0–1.
        image: (B, C, H, W) float32 normalised network image (C = 3, or 7 with geometric channels).
    """

    points: torch.Tensor
    pixels: torch.Tensor
    colors: torch.Tensor
    image: torch.Tensor

    @property
    def batch_size(self) -> int:
        return int(self.points.shape[0])

    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W) of the network image."""
        return int(self.image.shape[2]), int(self.image.shape[3])

    def to(self, device: torch.device | str) -> ModelInputs:
        return replace(self, **{f.name: getattr(self, f.name).to(device) for f in fields(self)})


@dataclass(frozen=True)
class PreparedFrame:
    """One frame's inputs as numpy arrays, plus where each point came from.

    Attributes:
        points: (N, 3) float32, metres, camera frame.
        pixels: (N, 2) float32 ``(u, v)`` in the network image.
        colors: (N, 3) float32 RGB, 0–1.
        image: (C, H, W) float32 normalised network image (C = 3, or 7 with geometric channels).
        source_pixels: (N, 2) int64 ``(row, col)`` of each point in the original frame.
    """

    points: np.ndarray
    pixels: np.ndarray
    colors: np.ndarray
    image: np.ndarray
    source_pixels: np.ndarray


def sample_indices(count: int, num: int, rng: np.random.Generator) -> np.ndarray:
    """``num`` indices into ``count`` items: a random subset, or all plus random repeats when short."""
    if count <= 0:
        raise InputError("cannot sample points from an empty point cloud")
    if count >= num:
        return rng.choice(count, num, replace=False)
    return np.concatenate([np.arange(count), rng.choice(count, num - count, replace=True)])


def normalise_image(rgb: np.ndarray, cfg: InputConfig) -> np.ndarray:
    """(H0, W0, 3) uint8 → (3, H, W) float32: antialiased bilinear resize, 0–1, minus mean, over std."""
    image = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float() / RGB_MAX
    image = F.interpolate(
        image, size=(cfg.image_height, cfg.image_width), mode="bilinear", align_corners=False, antialias=True
    )[0]
    mean = torch.tensor(cfg.image_mean).view(3, 1, 1)
    std = torch.tensor(cfg.image_std).view(3, 1, 1)
    return ((image - mean) / std).numpy()


def network_depth(depth: np.ndarray, cfg: InputConfig) -> np.ndarray:
    """(H0, W0) depth in metres (0 = none) → (H, W) float32 depth of the network image: the mean over
    each network pixel's valid source pixels (area resize of z·valid and of valid); 0 where fewer than
    :data:`MIN_VALID_SHARE` of them have a reading."""
    h, w = cfg.image_height, cfg.image_width
    z0 = torch.from_numpy(np.ascontiguousarray(depth, np.float32))[None, None]
    valid0 = (z0 > 0).float()
    area = dict(size=(h, w), mode="area")
    share = F.interpolate(valid0, **area)[0, 0].numpy()
    zsum = F.interpolate(z0 * valid0, **area)[0, 0].numpy()
    valid = share >= MIN_VALID_SHARE
    return np.where(valid, zsum / np.maximum(share, 1e-6), 0.0).astype(np.float32)


def geometry_channels(z: np.ndarray, intrinsics, cfg: InputConfig) -> np.ndarray:
    """(H, W) network-size depth (:func:`network_depth`) and the network image's intrinsics → the
    geometric channels of ``cfg.image_channels`` (4 or 5, H, W) float32:

    * 0–2: the unit surface normal (camera frame, facing the camera), from the cross product of central
      differences along u and v; 0 where the pixel or a neighbour has no depth;
    * 3: (z − median z) / ``cfg.depth_channel_scale``, 0 where there is no depth;
    * 4 (``rgb_geometry_plane``): the height above the dominant plane (seeded RANSAC over the valid
      pixels, :func:`edgegrasp.geometry.plane.fit_plane_ransac`; positive towards the camera) /
      ``cfg.depth_channel_scale``, 0 where there is no depth or fewer than 3 points.

    Independent of the image's colours, so the image branch can tell a flat table from what lies on it
    whatever the table looks like.
    """
    valid = z > 0
    pts = depth_to_points(z, intrinsics)  # (H, W, 3) float32
    du = np.zeros_like(pts)
    dv = np.zeros_like(pts)
    du[:, 1:-1] = pts[:, 2:] - pts[:, :-2]
    dv[1:-1] = pts[2:] - pts[:-2]
    ok = valid.copy()
    ok[:, 1:-1] &= valid[:, 2:] & valid[:, :-2]
    ok[1:-1] &= valid[2:] & valid[:-2]
    ok[[0, -1], :] = False
    ok[:, [0, -1]] = False
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    ok &= norm[..., 0] > 0
    n = np.where(ok[..., None], n / np.maximum(norm, 1e-12), 0.0)
    n = np.where((np.sum(n * pts, axis=-1, keepdims=True) > 0), -n, n)  # face the camera
    med = float(np.median(z[valid])) if valid.any() else 0.0
    rel = np.where(valid, (z - med) / cfg.depth_channel_scale, 0.0)
    channels = [n.transpose(2, 0, 1), rel[None]]
    if cfg.image_channels == "rgb_geometry_plane":
        channels.append(plane_height(pts, valid, cfg)[None])
    return np.concatenate(channels, axis=0).astype(np.float32)


def plane_height(points: np.ndarray, valid: np.ndarray, cfg: InputConfig) -> np.ndarray:
    """(H, W, 3) points and (H, W) validity → (H, W) height above the dominant plane / scale (0 where
    invalid, or everywhere when fewer than 3 valid points)."""
    from edgegrasp.geometry.plane import MIN_PLANE_POINTS, fit_plane_ransac

    out = np.zeros(valid.shape, np.float32)
    if valid.sum() < MIN_PLANE_POINTS:
        return out
    plane = fit_plane_ransac(points[valid]).plane
    out[valid] = plane.height(points[valid]) / cfg.depth_channel_scale
    return out


def geometry_image(depth: np.ndarray, intrinsics, cfg: InputConfig) -> np.ndarray:
    """(H0, W0) depth in metres (0 = none) and its camera → the geometric channels of the network image
    (:func:`geometry_channels` of :func:`network_depth`, with the intrinsics scaled to the network size)."""
    h, w = cfg.image_height, cfg.image_width
    return geometry_channels(network_depth(depth, cfg), intrinsics.scaled(w, h), cfg)


def network_rgb(rgb: np.ndarray, cfg: InputConfig) -> np.ndarray:
    """(H0, W0, 3) uint8 → (3, H, W) float32 0–1, antialiased bilinear resize (before normalisation)."""
    image = torch.from_numpy(np.array(rgb, copy=True)).permute(2, 0, 1)[None].float() / RGB_MAX
    return F.interpolate(
        image, size=(cfg.image_height, cfg.image_width), mode="bilinear", align_corners=False, antialias=True
    )[0].numpy()


def normalise_rgb(rgb01: np.ndarray, cfg: InputConfig) -> np.ndarray:
    """(3, H, W) 0–1 colours → minus mean, over std (float32)."""
    mean = np.asarray(cfg.image_mean, np.float32).reshape(3, 1, 1)
    std = np.asarray(cfg.image_std, np.float32).reshape(3, 1, 1)
    return ((rgb01 - mean) / std).astype(np.float32)


def network_image(frame, cfg: InputConfig) -> np.ndarray:
    """The network image of a frame: (3, H, W) normalised RGB, plus the geometric channels of
    :func:`geometry_image` for ``rgb_geometry`` / ``rgb_geometry_plane``."""
    image = normalise_image(frame.rgb, cfg)
    if cfg.image_channels != "rgb":
        image = np.concatenate([image, geometry_image(frame.depth, frame.intrinsics, cfg)], axis=0)
    return image


def source_to_network_pixels(
    rows_cols: np.ndarray, source_size: tuple[int, int], cfg: InputConfig
) -> np.ndarray:
    """(N, 2) ``(row, col)`` in the original (H0, W0) image → (N, 2) float32 ``(u, v)`` in the network one."""
    h0, w0 = source_size
    u = (rows_cols[:, 1] + 0.5) * (cfg.image_width / w0) - 0.5
    v = (rows_cols[:, 0] + 0.5) * (cfg.image_height / h0) - 0.5
    return np.stack([u, v], axis=1).astype(np.float32)


def prepare_frame(frame, cfg: InputConfig, rng: np.random.Generator,
                  image: np.ndarray | None = None) -> PreparedFrame:
    """An ``RGBDFrame`` → the network inputs of that frame.

    Args:
        frame: ``edgegrasp.data.frame.RGBDFrame`` (its ``mask`` is the workspace; None = everything).
        cfg: input config (N, network image size, normalisation).
        rng: random generator for the point sampling.
        image: the frame's :func:`network_image`, where the caller has computed it already (the
            predictor does, in a second thread); None computes it here.
    Raises:
        InputError: no pixel has depth inside the workspace.
    """
    valid = frame.valid_mask()
    rows_cols = np.argwhere(valid)
    if len(rows_cols) == 0:
        raise InputError("frame has no depth reading inside the workspace mask; nothing to grasp")
    pick = sample_indices(len(rows_cols), cfg.num_points, rng)
    rows_cols = rows_cols[pick]
    points = frame.point_map()[rows_cols[:, 0], rows_cols[:, 1]]
    colors = frame.rgb[rows_cols[:, 0], rows_cols[:, 1]].astype(np.float32) / RGB_MAX
    return PreparedFrame(
        points=points.astype(np.float32),
        pixels=source_to_network_pixels(rows_cols, frame.shape, cfg),
        colors=colors,
        image=network_image(frame, cfg) if image is None else image,
        source_pixels=rows_cols.astype(np.int64),
    )


def collate_inputs(frames: Sequence[PreparedFrame]) -> ModelInputs:
    """Stack prepared frames (same N and image size) into a batch."""
    if not frames:
        raise InputError("collate_inputs: empty batch")

    def stack(name: str) -> torch.Tensor:
        return torch.from_numpy(np.stack([getattr(f, name) for f in frames])).float()

    return ModelInputs(
        points=stack("points"), pixels=stack("pixels"), colors=stack("colors"), image=stack("image")
    )
