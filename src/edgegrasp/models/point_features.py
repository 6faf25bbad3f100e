"""What each point brings to the voxels of N_int: the per-point input features (paper Table I rows).

One module per choice of ``point.input_features``, injected by :func:`edgegrasp.models.build.build_model`
(the network never switches on the name): ``ones`` (GSNet: a constant 3-channel feature), ``rgb`` (the
point's colour, "Graspness w. RGB"), ``rgb_cnn`` (colour plus the small CNN's features at the point's
pixel, "Graspness w. ResNet"). Each has ``out_channels`` and maps :class:`ModelInputs` to (B, N, C_in).
"""

from __future__ import annotations

import torch
from torch import nn

from edgegrasp.models.image_cnn import ImageCNN
from edgegrasp.models.inputs import ModelInputs
from edgegrasp.models.sampling import sample_pixels

ONES_FEATURE_CHANNELS = 3
"""GSNet feeds its sparse UNet a constant 3-channel feature of ones per voxel."""
RGB_CHANNELS = 3
"""Colour channels of a point."""


class OnesPointFeatures(nn.Module):
    """GSNet: a constant feature of ones per point (geometry only)."""

    out_channels = ONES_FEATURE_CHANNELS

    def forward(self, inputs: ModelInputs) -> torch.Tensor:
        return inputs.points.new_ones(*inputs.points.shape[:2], ONES_FEATURE_CHANNELS)


class RGBPointFeatures(nn.Module):
    """The point's RGB, 0–1."""

    out_channels = RGB_CHANNELS

    def forward(self, inputs: ModelInputs) -> torch.Tensor:
        return inputs.colors


class RGBCNNPointFeatures(nn.Module):
    """The point's RGB followed by the image CNN's features sampled (bilinearly) at its pixel.

    Args:
        cnn: the image CNN (its weights are this module's ``cnn.*``).
    """

    def __init__(self, cnn: ImageCNN) -> None:
        super().__init__()
        self.cnn = cnn
        self.out_channels = RGB_CHANNELS + cnn.feature_info[-1]["num_chs"]

    def forward(self, inputs: ModelInputs) -> torch.Tensor:
        cnn = self.cnn(inputs.image[:, :RGB_CHANNELS])  # RGB only, also with geometric channels
        return torch.cat([inputs.colors, sample_pixels(cnn, inputs.pixels, inputs.image_size)], dim=-1)
