"""Convolutional image encoder (``image.kind: conv``): the ViT's alternative for pretraining on CPUs.

Issue 21 asks for the image encoder that learns more per CPU-second, the ``small`` ViT or a convolutional
one; this is the convolutional one, with the ViT's interface so that everything above it (Graspable Head,
external edge net, pretraining, the image-encoder checkpoint) takes either.

* **Stages**: ``len(image.conv_widths)`` stride-2 stages, each a 3×3 stride-2 conv → GroupNorm → ReLU and
  then its ``image.conv_blocks`` count of ResNet basic blocks
  (:class:`~edgegrasp.models.layers.ResidualBlock2d`) at its width (by default none in the first stage,
  as a ResNet's stem has none: a block there costs 40 % of a step for 1 % of the parameters). They take
  the network image itself (all of its channels: RGB, geometry, plane) to the token stride
  s = 2^stages (four stages: 16, 224 × 400 → 14 × 25) without the ViT's resize to the patch grid.
* **Outputs** (:class:`~edgegrasp.models.image_encoder.ImageFeatures`): for each ``image.intermediate_layers``
  entry k (1-based *stages* here, as they are blocks for the ViT), stage k's output average-pooled to
  stride s (exact: the factor is a power of two) and projected to D = ``image.hidden_size`` by a 1×1 conv
  and GroupNorm (the ViT's tokens are layer-normed); ``last`` is the last stage's, through the same
  projection as an intermediate of that stage (as the ViT's last layer is its last intermediate).
* **Frozen** (``image.frozen``): no parameter requires a gradient, the forward runs without one, and the
  module stays in eval mode, as :class:`~edgegrasp.models.image_encoder.Dinov2Encoder` does.

Pretraining (``pretrain/model.py``) trains the stages and the last stage's projection through ``last``;
the projections of earlier stages get no gradient there and keep their seeded initialisation (saved in
the checkpoint). A frozen full model therefore sees those stages through a fixed random 1×1 map to D
channels, full rank where the stage is no wider than D, which the learnt external edge net above it
then reads.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from edgegrasp.errors import InputError
from edgegrasp.models.config import ImageEncoderConfig, InputConfig
from edgegrasp.models.image_checkpoint import (
    check_compatible,
    encoder_state,
    is_image_checkpoint,
    read_image_checkpoint,
)
from edgegrasp.models.image_encoder import ImageEncoder, ImageFeatures
from edgegrasp.models.layers import ResidualBlock2d, group_norm

STAGE_STRIDE = 2
"""Down-sampling of each stage."""


def conv_stage(in_ch: int, out_ch: int, blocks: int) -> nn.Sequential:
    """3×3 stride-2 conv → GroupNorm → ReLU, then ``blocks`` residual blocks."""
    down = nn.Sequential(
        nn.Conv2d(in_ch, out_ch, 3, stride=STAGE_STRIDE, padding=1, bias=False),
        group_norm(out_ch),
        nn.ReLU(inplace=True),
    )
    return nn.Sequential(down, *(ResidualBlock2d(out_ch, out_ch) for _ in range(blocks)))


class ConvEncoder(ImageEncoder):
    """Stride-2 conv stages → intermediate and last maps of D channels at stride ``token_stride``.

    Args:
        cfg: image encoder config (``kind: conv``).
        token_stride: network-image pixels per output cell; must be 2^len(``cfg.conv_widths``).
        use_pretrained: load ``cfg.pretrained`` (an ``edgegrasp pretrain`` checkpoint of a conv encoder);
            False builds it randomly initialised (a checkpoint will overwrite the weights).
        in_channels: channels of the network image.
        inputs: the model's input config, checked against the checkpoint's.

    ``feature_info``: one dict per output map with ``num_chs``, ``reduction`` and ``module``, as the ViT's.

    Raises:
        InputError: the stages do not reach ``token_stride``; ``cfg.pretrained`` is not an image-encoder
            checkpoint, or one that does not fit (another kind, architecture or input).
    """

    layer_prefix = "stage"

    def _build(self, use_pretrained: bool, in_channels: int, inputs: InputConfig | None) -> None:
        cfg, token_stride = self.cfg, self.token_stride
        if STAGE_STRIDE ** len(cfg.conv_widths) != token_stride:
            raise InputError(
                f"conv image encoder: {len(cfg.conv_widths)} stride-2 stages (image.conv_widths) do not "
                f"reach the token stride {token_stride}"
            )
        widths = (in_channels, *cfg.conv_widths)
        self.stages = nn.ModuleList(
            conv_stage(a, b, n) for a, b, n in zip(widths[:-1], widths[1:], cfg.conv_blocks)
        )
        last = len(cfg.conv_widths)
        projected = sorted({*cfg.intermediate_layers, last})
        self.projections = nn.ModuleDict(
            {
                str(k): nn.Sequential(nn.Conv2d(widths[k], cfg.hidden_size, 1, bias=False),
                                      group_norm(cfg.hidden_size))
                for k in projected
            }
        )
        if cfg.pretrained and use_pretrained:
            self._load(cfg, inputs)
        if cfg.frozen:
            self.requires_grad_(False)

    def _load(self, cfg: ImageEncoderConfig, inputs: InputConfig | None) -> None:
        if not is_image_checkpoint(cfg.pretrained):
            raise InputError(
                f"image.pretrained={cfg.pretrained!r}: image.kind='conv' takes an `edgegrasp pretrain` "
                "image-encoder checkpoint (a .pt file or edgegrasp:NAME), not a DINOv2 name or folder"
            )
        payload = read_image_checkpoint(cfg.pretrained)
        if inputs is not None:
            check_compatible(payload, cfg, inputs, cfg.pretrained)
        self.load_state_dict(encoder_state(payload), strict=True)

    def checkpoint_state(self) -> dict[str, torch.Tensor]:
        """What an image-encoder checkpoint stores of this encoder (under ``conv``): every weight."""
        return self.state_dict()

    def train(self, mode: bool = True) -> ConvEncoder:
        super().train(mode and not self.cfg.frozen)  # a frozen encoder stays in inference mode
        return self

    def forward(self, image: torch.Tensor) -> ImageFeatures:
        """Args: image (B, C, H, W) float, normalised RGB (+ geometry), H, W multiples of ``token_stride``."""
        self.token_grid(image)
        s = self.token_stride
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.cfg.frozen):
            maps: dict[int, torch.Tensor] = {}
            x = image
            for k, stage in enumerate(self.stages, start=1):
                x = stage(x)
                if str(k) in self.projections:
                    factor = s // STAGE_STRIDE**k
                    pooled = F.avg_pool2d(x, factor) if factor > 1 else x
                    maps[k] = self.projections[str(k)](pooled)
        inter = tuple(maps[k] for k in self.cfg.intermediate_layers)
        return ImageFeatures(intermediates=inter, last=maps[len(self.stages)], stride=s)
