"""The network of pretraining: the full model's image encoder and Graspable Head (so both transfer
unchanged), plus a light boundary head; no point branch, no grasp heads."""

from __future__ import annotations

from dataclasses import replace

import torch
from torch import nn

from edgegrasp.models.config import EdgeGraspConfig
from edgegrasp.models.graspable_head import GraspableHead
from edgegrasp.models.image_encoder import build_image_encoder

BOUNDARY_HEAD_BLOCKS = 1
"""Residual blocks of the boundary head at the token stride (it is an auxiliary target: light)."""


class ImagePretrainNet(nn.Module):
    """Image encoder + dense heads on its last token map.

    Args:
        cfg: the full model's config: its ``image`` (the encoder, ViT or conv by ``image.kind``), ``input``
            (image size and channels), ``graspable`` (head shape) and ``external.strides`` (token and
            output strides) are used.
    """

    def __init__(self, cfg: EdgeGraspConfig) -> None:
        super().__init__()
        self.cfg = cfg
        token, out = cfg.external.strides[-1], cfg.external.strides[0]
        image_cfg = replace(cfg.image, pretrained=None, freeze=False)  # trained here, from scratch
        self.encoder = build_image_encoder(
            image_cfg, token, use_pretrained=False, in_channels=cfg.input.num_image_channels
        )
        d = self.encoder.feature_info[-1]["num_chs"]
        g = cfg.graspable
        self.graspable_head = GraspableHead(d, g.channels, g.num_blocks, token, out)
        self.boundary_head = GraspableHead(d, g.channels, BOUNDARY_HEAD_BLOCKS, token, out)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        """(B, C, H, W) network images → {"graspable", "boundary"}: (B, 1, H, W) logits."""
        last = self.encoder(image).last
        size = (image.shape[-2], image.shape[-1])
        return {"graspable": self.graspable_head(last, size), "boundary": self.boundary_head(last, size)}
