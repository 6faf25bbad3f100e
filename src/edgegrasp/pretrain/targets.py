"""The 2-D targets of pretraining, from a network-size object label image."""

from __future__ import annotations

import torch
import torch.nn.functional as F

BOUNDARY_DILATION_PX = 1
"""Boundary pixels are dilated by this many network-image pixels (a 1-px line is hard to hit)."""


def graspable_target(label: torch.Tensor) -> torch.Tensor:
    """(B, H, W) int object labels (0 = background) → (B, 1, H, W) float Ĝ target (the paper's
    graspable map label: every object pixel, as ``train.dataset`` supervises Ĝ)."""
    return (label > 0).float()[:, None]


def boundary_target(label: torch.Tensor) -> torch.Tensor:
    """(B, H, W) int labels → (B, 1, H, W) float 1 where a 4-neighbour has another label (object–object
    and object–background edges), dilated by :data:`BOUNDARY_DILATION_PX`."""
    lab = label.long()
    edge = torch.zeros_like(lab, dtype=torch.bool)
    dv = lab[:, 1:] != lab[:, :-1]
    du = lab[:, :, 1:] != lab[:, :, :-1]
    edge[:, 1:] |= dv
    edge[:, :-1] |= dv
    edge[:, :, 1:] |= du
    edge[:, :, :-1] |= du
    k = 2 * BOUNDARY_DILATION_PX + 1
    return F.max_pool2d(edge.float()[:, None], k, stride=1, padding=BOUNDARY_DILATION_PX)
