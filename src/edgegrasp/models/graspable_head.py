"""Graspable Head (paper IV.B): last-layer DINOv2 tokens → graspable map Ĝ ∈ [0, 1] at image size.

Ĝ = Graspable Head(f_last). ResNet-style: a 1×1 projection and residual blocks at the token stride,
then learnable ×2 upsampling stages, each followed by a residual block, down to ``out_stride``; the
one-channel logits are then bilinearly resized to the network image. Supervised with the masks of all
graspable objects (paper V.A.2).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from edgegrasp.models.layers import LearnedUpsample, ResidualBlock2d

UPSAMPLE_STEP = 2
"""Scale of each learnable upsampling stage of the head."""


class GraspableHead(nn.Module):
    """Args:
    in_channels: D, token channels.
    channels: conv channels.
    num_blocks: residual blocks at the token stride.
    token_stride: stride of the input token map (16).
    out_stride: stride at which logits are predicted before the bilinear resize (4).
    """

    def __init__(
        self, in_channels: int, channels: int, num_blocks: int, token_stride: int, out_stride: int
    ) -> None:
        super().__init__()
        steps = round(math.log(token_stride / out_stride, UPSAMPLE_STEP))
        if UPSAMPLE_STEP**steps * out_stride != token_stride:
            raise ValueError(
                f"GraspableHead: token stride {token_stride} / out stride {out_stride} "
                f"is not a power of {UPSAMPLE_STEP}"
            )
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, channels, 1),
            *[ResidualBlock2d(channels, channels) for _ in range(num_blocks)],
        )
        self.up = nn.Sequential(
            *[
                nn.Sequential(
                    LearnedUpsample(channels, channels, UPSAMPLE_STEP), ResidualBlock2d(channels, channels)
                )
                for _ in range(steps)
            ]
        )
        self.out = nn.Conv2d(channels, 1, 1)

    def forward(self, last: torch.Tensor, image_size: tuple[int, int]) -> torch.Tensor:
        """Args:
            last: (B, D, H/s, W/s) last-layer token map.
            image_size: (H, W) of the network image.
        Returns:
            (B, 1, H, W) logits of Ĝ (Ĝ = sigmoid(logits)).
        """
        logits = self.out(self.up(self.stem(last)))  # (B, 1, H/out_stride, W/out_stride)
        return F.interpolate(logits, size=image_size, mode="bilinear", align_corners=False)
