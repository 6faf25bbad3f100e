"""Training augmentation (GSNet ``augment_data``): mirror and rotate points, poses and labels together.

What happens to each part of a sample, with L = Rx(θ) · (diag(−1, 1, 1) if mirrored else I):

* points, label points and object rotations: multiplied by L (camera frame);
* image: when mirrored it is flipped left–right (with geometric channels, the normal's x negated), the
  graspable mask too, and every point's pixel
  becomes u' = W − 1 − u, so each point still looks at the pixel it came from. The rotation about the
  camera x axis is *not* applied to the image (that would need a re-rendering): points keep their
  pixels, so image features and point geometry stay paired point by point;
* point colours, objectness and graspness labels: unchanged (they belong to the points).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from edgegrasp.models.inputs import NORMAL_X_CHANNEL
from edgegrasp.train.config import AugmentConfig
from edgegrasp.train.samples import TrainSample

MIRROR_X = np.diag([-1.0, 1.0, 1.0])
"""Mirror through the camera's YZ plane (x → −x)."""


def rotation_x(angle_rad: float) -> np.ndarray:
    """(3, 3) rotation about the camera x axis."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def sample_transform(cfg: AugmentConfig, rng: np.random.Generator) -> tuple[np.ndarray, bool]:
    """Draw (L (3, 3), mirrored) for one sample."""
    mirrored = bool(rng.random() < cfg.flip_probability)
    angle = np.deg2rad(rng.uniform(-cfg.max_rotation_deg, cfg.max_rotation_deg))
    return rotation_x(angle) @ (MIRROR_X if mirrored else np.eye(3)), mirrored


def apply_transform(sample: TrainSample, linear: np.ndarray, mirrored: bool) -> TrainSample:
    """Apply L to a sample; ``mirrored`` must say whether L contains the mirror (det L = −1)."""
    if mirrored != (np.linalg.det(linear) < 0):
        raise ValueError("apply_transform: 'mirrored' disagrees with the determinant of the transform")
    inputs = sample.inputs
    points = (inputs.points @ linear.T.astype(np.float32)).astype(np.float32)
    image, pixels, mask = inputs.image, inputs.pixels, sample.graspable_mask
    if mirrored:
        width = image.shape[2]
        image = np.ascontiguousarray(image[:, :, ::-1])
        if image.shape[0] > NORMAL_X_CHANNEL:  # geometric channels: the mirrored normal's x flips
            image[NORMAL_X_CHANNEL] *= -1
        mask = np.ascontiguousarray(mask[:, ::-1])
        pixels = pixels.copy()
        pixels[:, 0] = width - 1 - pixels[:, 0]
    return replace(
        sample,
        inputs=replace(inputs, points=points, image=image, pixels=pixels),
        graspable_mask=mask,
        grasp_labels=sample.grasp_labels.rotated(linear),
    )


def augment_sample(sample: TrainSample, cfg: AugmentConfig, rng: np.random.Generator) -> TrainSample:
    """A randomly mirrored and rotated copy of ``sample`` (unchanged when augmentation is off)."""
    if not cfg.enabled:
        return sample
    linear, mirrored = sample_transform(cfg, rng)
    return apply_transform(sample, linear, mirrored)
