"""Small reusable layers: 2D residual blocks, learnable upsampling, point-wise MLPs.

2D layers use GroupNorm so that they behave the same for a batch of 1 (CPU training) and of 4 (paper),
and in train and eval mode; the sparse 3D UNet keeps MinkUNet's BatchNorm.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

MAX_NORM_GROUPS = 8
"""GroupNorm groups (fewer when the channel count is not divisible)."""


def group_norm(channels: int) -> nn.GroupNorm:
    """GroupNorm with up to :data:`MAX_NORM_GROUPS` groups that divide ``channels``."""
    groups = next(g for g in range(min(MAX_NORM_GROUPS, channels), 0, -1) if channels % g == 0)
    return nn.GroupNorm(groups, channels)


def conv_norm_act(in_ch: int, out_ch: int, kernel: int = 3) -> nn.Sequential:
    """Conv2d (same padding, no bias) → GroupNorm → ReLU."""
    return nn.Sequential(
        nn.Conv2d(in_ch, out_ch, kernel, padding=kernel // 2, bias=False),
        group_norm(out_ch),
        nn.ReLU(inplace=True),
    )


class ResidualBlock2d(nn.Module):
    """ResNet basic block: two 3×3 convs with a (1×1-projected when needed) identity shortcut."""

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__()
        self.conv1 = conv_norm_act(in_ch, out_ch)
        self.conv2 = nn.Sequential(nn.Conv2d(out_ch, out_ch, 3, padding=1, bias=False), group_norm(out_ch))
        self.shortcut = (
            nn.Identity()
            if in_ch == out_ch
            else nn.Sequential(nn.Conv2d(in_ch, out_ch, 1, bias=False), group_norm(out_ch))
        )
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.conv2(self.conv1(x)) + self.shortcut(x))


class LearnedUpsample(nn.Module):
    """Learnable ×factor upsampling: a transposed conv with kernel = stride = factor.

    Args:
        in_ch, out_ch: channels.
        factor: integer scale (≥ 2).
        activation: follow with GroupNorm + ReLU (False for an output layer).
    """

    def __init__(self, in_ch: int, out_ch: int, factor: int, activation: bool = True) -> None:
        super().__init__()
        if factor < 2:
            raise ValueError(f"LearnedUpsample: factor must be ≥ 2, got {factor}")
        self.up = nn.ConvTranspose2d(in_ch, out_ch, factor, stride=factor, bias=not activation)
        self.post = nn.Sequential(group_norm(out_ch), nn.ReLU(inplace=True)) if activation else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.post(self.up(x))


def point_mlp(channels: Sequence[int], last_activation: bool = False) -> nn.Sequential:
    """Shared MLP over (B, C, N) tensors: 1×1 Conv1d layers with ReLU between them.

    Args:
        channels: [in, hidden..., out].
        last_activation: also apply ReLU after the last layer.
    """
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(channels[:-1], channels[1:])):
        layers.append(nn.Conv1d(a, b, 1))
        if i < len(channels) - 2 or last_activation:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)
