"""Small ResNet-style image CNN of the ``gsnet_resnet`` baseline (paper Table I, "Graspness w. ResNet").

Its per-pixel features are sampled at each point's pixel and appended to the point's RGB before
voxelisation, so the sparse UNet sees "the point cloud supplemented with RGB features extracted by a
ResNet" (paper V.B). A stand-in for torchvision's ResNet, which this project may not depend on.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from edgegrasp.models.layers import ResidualBlock2d, conv_norm_act

STAGE_STRIDE = 2
"""Down-sampling of each stage."""


class ImageCNN(nn.Module):
    """Args:
        channels: channels of the stride-2 stages.
        out_channels: output feature channels.

    ``feature_info``: the single output map's channels and stride.
    """

    def __init__(self, channels: Sequence[int], out_channels: int) -> None:
        super().__init__()
        stages: list[nn.Module] = []
        prev = 3
        for c in channels:
            stages += [
                nn.Conv2d(prev, c, 3, stride=STAGE_STRIDE, padding=1, bias=False),
                ResidualBlock2d(c, c),
            ]
            prev = c
        self.body = nn.Sequential(*stages)
        self.head = conv_norm_act(prev, out_channels, kernel=1)
        self.feature_info = [
            dict(module="head", num_chs=out_channels, reduction=STAGE_STRIDE ** len(channels))
        ]

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) normalised image → (B, out_channels, H/stride, W/stride)."""
        return self.head(self.body(image))
