"""Extra depth noise for pretraining: the geometric channels of a corpus view recomputed from its depth
with RealSense-like noise added, so that the encoder meets surfaces as rough as a real camera's.

Why: the synthetic depth noise (``synth.depth_noise``) leaves the normals of the network image much
smoother than a real D435's. On the shared real frame the median angle between a normal and its 5 × 5
neighbourhood's mean is 18° on the table and 10° on objects, against 4° on both in the synthetic test
splits (docs/pretrain.md), and Ĝ there is decided by the geometric channels. A fixed, larger noise
would tune the corpus to one camera; a per-image level drawn from zero to about twice the real one
teaches the encoder the whole range (the test splits stay as they are).

The noise is added to the network-size depth that every shard stores (``depth``, ``intrinsics``):
``σ(z) = s · z²`` (stereo noise grows with the square of the depth) with ``s`` drawn uniformly in
``[0, max_scale]`` per image, a share ``correlated_fraction`` of its variance spatially correlated (a
unit-variance grid every ``cell`` px, bilinearly upsampled: the block-matching ripple that survives the
area resize to the network image) and the rest white. The normals and the relative depth are recomputed
(:func:`edgegrasp.models.inputs.geometry_channels`); the height above the dominant plane keeps the
view's plane (recovered exactly from the stored channel by least squares: inside the clip range it is
``n · p + d`` of the clean points) and moves with the noisy points, since a RANSAC re-fit per image would
cost 14 × the rest (0.066 s against 0.005 s at 224 × 400) and moves the plane by far less than the noise.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
import torch.nn.functional as F

from edgegrasp.geometry.camera import CameraIntrinsics, depth_to_points
from edgegrasp.models.config import GEOMETRY_CHANNELS, IMAGE_CHANNEL_SETS, InputConfig
from edgegrasp.models.inputs import clip_plane_channel, geometry_channels
from edgegrasp.utils.config import check_fields

PLANE_FIT_PIXELS = 4096
"""Pixels (at most) the view's plane is recovered from."""
MIN_PLANE_FIT_PIXELS = 4
"""Fewer unclipped plane-channel pixels than this: the stored plane channel is kept as it is."""


@dataclass(frozen=True)
class DepthNoise:
    """The extra noise (see the module docstring).

    Attributes:
        probability: share of the training images that get it (the others stay as rendered).
        max_scale: largest ``s`` of ``σ(z) = s · z²``, metres of σ at 1 m (0.006: 1.2 mm at 0.45 m).
        cell: correlation length of the correlated part, network-image px.
        correlated_fraction: share of the variance that is correlated.
    """

    probability: float = 0.5
    max_scale: float = 0.006
    cell: int = 4
    correlated_fraction: float = 0.5

    def __post_init__(self) -> None:
        check_fields(self, "pretrain.depth_noise", "max_scale", ge=0)
        check_fields(self, "pretrain.depth_noise", "cell", gt=0)
        check_fields(self, "pretrain.depth_noise", "probability", "correlated_fraction", ge=0, le=1)

    @property
    def enabled(self) -> bool:
        return self.probability > 0 and self.max_scale > 0


def depth_noise_field(depth: np.ndarray, scale: float, noise: DepthNoise,
                      rng: np.random.Generator) -> np.ndarray:
    """(H, W) depth, metres (0 = none) → (H, W) float32 noise to add, metres (0 where there is no depth)."""
    h, w = depth.shape
    white = rng.standard_normal((h, w))
    grid = rng.standard_normal((h // noise.cell + 2, w // noise.cell + 2))
    coarse = F.interpolate(torch.from_numpy(grid)[None, None], scale_factor=noise.cell, mode="bilinear",
                           align_corners=True)[0, 0, :h, :w].numpy()
    coarse = coarse / max(float(coarse.std()), 1e-12)
    f = noise.correlated_fraction
    unit = np.sqrt(1.0 - f) * white + np.sqrt(f) * coarse
    return np.where(depth > 0, scale * depth.astype(np.float64) ** 2 * unit, 0.0).astype(np.float32)


def recover_plane(points: np.ndarray, height: np.ndarray, valid: np.ndarray, inputs: InputConfig,
                  rng: np.random.Generator) -> np.ndarray | None:
    """(H, W, 3) clean points, (H, W) stored plane channel (height / scale, clipped) → ``(a, b, c, d)``
    with height = a·x + b·y + c·z + d, metres; None when too few pixels lie inside the clip range."""
    low, high = (v / inputs.depth_channel_scale for v in inputs.plane_height_range)
    inside = np.flatnonzero((valid & (height > low) & (height < high)).ravel())
    if inside.size < MIN_PLANE_FIT_PIXELS:
        return None
    if inside.size > PLANE_FIT_PIXELS:
        inside = rng.choice(inside, PLANE_FIT_PIXELS, replace=False)
    p = points.reshape(-1, 3)[inside].astype(np.float64)
    a = np.concatenate([p, np.ones((len(p), 1))], axis=1)
    h = height.ravel()[inside].astype(np.float64) * inputs.depth_channel_scale
    coef, *_ = np.linalg.lstsq(a, h, rcond=None)
    return coef


def noisy_geometry(depth: np.ndarray, intrinsics: np.ndarray, geometry: np.ndarray, inputs: InputConfig,
                   noise: DepthNoise, rng: np.random.Generator) -> np.ndarray:
    """One view's geometric channels with extra depth noise.

    Args:
        depth: (H, W) float32 network-size depth, metres (a shard's ``depth``).
        intrinsics: (4,) fx, fy, cx, cy of the network image (a shard's ``intrinsics``).
        geometry: (K, H, W) the view's stored geometric channels of ``inputs.image_channels`` (K = 4 or
            5; the plane channel clipped as :func:`shard_images` gives it).
        inputs: the input config the channels are made for.
        noise: the noise; its level ``s`` is drawn here from ``rng``.
    Returns:
        (K, H, W) float32 channels of the noisy depth.
    """
    h, w = depth.shape
    k = IMAGE_CHANNEL_SETS[inputs.image_channels]
    cam = CameraIntrinsics(*(float(v) for v in intrinsics), width=w, height=h)
    scale = float(rng.uniform(0.0, noise.max_scale))
    noisy = depth + depth_noise_field(depth, scale, noise, rng)
    valid = depth > 0
    noisy = np.where(valid, np.maximum(noisy, np.float32(1e-4)), 0.0).astype(np.float32)
    out = geometry_channels(noisy, cam, replace(inputs, image_channels="rgb_geometry"))
    if k <= GEOMETRY_CHANNELS:
        return out[:k]
    plane = geometry[GEOMETRY_CHANNELS].astype(np.float32)
    coef = recover_plane(depth_to_points(depth, cam), plane, valid, inputs, rng)
    if coef is not None:
        p = depth_to_points(noisy, cam).astype(np.float64)
        moved = (p @ coef[:3] + coef[3]) / inputs.depth_channel_scale
        plane = clip_plane_channel(np.where(valid, moved, 0.0).astype(np.float32), inputs)
    return np.concatenate([out, plane[None]], axis=0).astype(np.float32)
