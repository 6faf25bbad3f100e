"""External edge net N_ext (paper Eq. 1): F_ext = N_ext(f1, f2, f3).

f1, f2, f3 are re-assembled from three intermediate ViT layers (DPT-style, an interpretation: the paper
gives only their sizes): a 1×1 projection to 192 / 384 / 768 channels and learnable upsampling from the
token stride (H/16) to H/4, H/8 and H/16. U2 and U3 (learnable upsampling) bring f2 and f3 to f1's size;
the three are concatenated, fused by a 3×3 conv, and a last learnable upsampling gives F_ext at the
network image size.

With ``channels_last_output`` set (``EdgeGrasp.prepare_for_inference`` sets it when F_ext only feeds the
window keys of ESEA, which gather (pixel, channel) rows), the last transposed convolution runs, on the
CPU without autograd, on channels-last input and F_ext comes back channels-last: oneDNN computes
the same numbers either way, but from NCHW it reorders its NHWC result back, which took ~50 of the
layer's ~65 ms on the small model (64 × 224 × 400), and the gather of rows is then contiguous. Off by
default: ``grid_sample`` (the sum fusion, point keys) rounds differently on a channels-last map, and
the backward of the convolution differs by float rounding.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from edgegrasp.models.layers import LearnedUpsample, conv_norm_act


def learned_upsample(module: LearnedUpsample, x: torch.Tensor, channels_last_output: bool) -> torch.Tensor:
    """``module(x)``; with ``channels_last_output``, on the CPU without autograd and for a module without
    a norm after its convolution, that convolution on channels-last input, returning a channels-last
    result (the same values; ~5× faster for F_ext's upsampling).

    Args:
        module: a :class:`LearnedUpsample`.
        x: (B, C, h, w).
        channels_last_output: allow the channels-last result.
    Returns:
        (B, C_out, h·factor, w·factor).
    """
    fast = channels_last_output and isinstance(module.post, nn.Identity)
    if not fast or x.device.type != "cpu" or torch.is_grad_enabled():
        return module(x)
    return module.up(x.contiguous(memory_format=torch.channels_last))


def _reassemble(in_ch: int, out_ch: int, factor: int) -> nn.Module:
    """1×1 projection, then ×factor learnable upsampling (none for factor 1)."""
    proj = nn.Conv2d(in_ch, out_ch, 1)
    return proj if factor == 1 else nn.Sequential(proj, LearnedUpsample(out_ch, out_ch, factor))


class ExternalEdgeNet(nn.Module):
    """Args:
    in_channels: D, channels of the intermediate token maps.
    f_channels: channels of f1, f2, f3 (paper 192, 384, 768).
    strides: strides of f1, f2, f3 (paper 4, 8, 16); the token maps come at ``strides[2]``.
    out_channels: channels of F_ext (paper 256).
    """

    def __init__(
        self, in_channels: int, f_channels: Sequence[int], strides: Sequence[int], out_channels: int
    ) -> None:
        super().__init__()
        c1, c2, c3 = f_channels
        s1, s2, s3 = strides
        self.reassemble = nn.ModuleList(
            [_reassemble(in_channels, c, s3 // s) for c, s in zip(f_channels, strides)]
        )
        self.u2 = LearnedUpsample(c2, c2, s2 // s1)
        self.u3 = LearnedUpsample(c3, c3, s3 // s1)
        self.fuse = conv_norm_act(c1 + c2 + c3, out_channels, kernel=3)
        self.upsample = LearnedUpsample(out_channels, out_channels, s1, activation=False)
        self.feature_info = [dict(module="upsample", num_chs=out_channels, reduction=1)]
        self.channels_last_output = False
        """Whether F_ext may come back channels-last in memory (module docstring; not saved)."""

    def forward(self, intermediates: Sequence[torch.Tensor]) -> torch.Tensor:
        """Args: three (B, D, H/16, W/16) token maps (shallow → deep).
        Returns: F_ext, (B, out_channels, H, W) (see ``channels_last_output`` for its memory layout).
        """
        f1, f2, f3 = (m(x) for m, x in zip(self.reassemble, intermediates))  # H/4, H/8, H/16
        fused = self.fuse(torch.cat([f1, self.u2(f2), self.u3(f3)], dim=1))  # (B, out, H/4, W/4)
        return learned_upsample(self.upsample, fused, self.channels_last_output)
