"""GSNet heads (paper IV.D "following the process in [16]"; reference D.3), all MLPs.

* :class:`GraspablePointHead` — objectness (2 logits) and graspness (regressed) per point.
* :class:`ApproachHead` — 300-view scores per seed, plus a residual added to the seed features.
* :class:`CylinderGroup` — for each seed, the seeds inside a cylinder along its approach direction
  (radius 0.05 m, height −0.02 … 0.04 m, 16 samples), in the gripper frame, through a shared MLP and a
  max-pool. Pure torch: the first 16 seeds in index order inside the cylinder, padded with the first
  hit (the CUDA op's rule), among the seeds themselves (as GSNet groups).
* :class:`ScoreWidthHead` — score and width for 12 in-plane angles × 4 depths.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from edgegrasp.models.layers import group_norm, point_mlp

OBJECTNESS_CLASSES = 2
"""Objectness logits per point: background, object."""


class GraspablePointHead(nn.Module):
    """(B, C, N) features → objectness logits (B, 2, N) and graspness (B, N)."""

    def __init__(self, channels: int, hidden: int) -> None:
        super().__init__()
        self.mlp = point_mlp([channels, hidden, OBJECTNESS_CLASSES + 1])

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.mlp(features)
        return out[:, :OBJECTNESS_CLASSES], out[:, OBJECTNESS_CLASSES]


class ApproachHead(nn.Module):
    """(B, C, M) seed features → view logits (B, M, V) and residual-updated seed features (B, C, M)."""

    def __init__(self, channels: int, num_views: int) -> None:
        super().__init__()
        self.res = nn.Sequential(nn.Conv1d(channels, channels, 1), nn.ReLU(inplace=True))
        self.view = nn.Conv1d(channels, num_views, 1)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        res = self.res(features)
        return self.view(res).transpose(1, 2), features + res


def cylinder_query(
    centres: torch.Tensor,
    rotations: torch.Tensor,
    valid: torch.Tensor,
    radius: float,
    hmin: float,
    hmax: float,
    num_samples: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Which seeds fall inside each seed's gripper cylinder.

    Membership in the gripper frame of centre m: with l = (p − c_m)·R_m (x = approach), require
    l_y² + l_z² < r² and hmin < l_x < hmax. Invalid seeds never join another seed's group.

    Args:
        centres: (B, M, 3) seed positions, metres.
        rotations: (B, M, 3, 3) gripper frames (columns: approach, closing, height).
        valid: (B, M) bool seeds that may be grouped.
        radius, hmin, hmax: cylinder, metres.
        num_samples: S.
    Returns:
        index: (B, M, S) int64, the first S members in index order, padded with the first member (every
            seed is a member of its own cylinder).
        local: (B, M, S, 3) members' coordinates in the gripper frame, metres.
    """
    b, m, _ = centres.shape
    rel = centres.unsqueeze(1) - centres.unsqueeze(2)  # (B, M centre, M other, 3)
    local = torch.einsum("bmki,bmij->bmkj", rel, rotations)  # (p − c)·R
    inside = (
        (local[..., 1] ** 2 + local[..., 2] ** 2 < radius**2)
        & (local[..., 0] > hmin)
        & (local[..., 0] < hmax)
    )
    eye = torch.eye(m, dtype=torch.bool, device=centres.device)
    inside = (inside & valid.unsqueeze(1)) | eye  # (B, M, M)
    order = torch.arange(m, device=centres.device)
    key = torch.where(inside, order, order + m)  # members sort first, in index order
    s = min(num_samples, m)
    first = key.topk(s, dim=2, largest=False).values  # (B, M, S) ascending
    count = inside.sum(dim=2, keepdim=True)  # (B, M, 1) ≥ 1
    slot = torch.arange(s, device=centres.device)
    index = torch.where(slot < count, first, first[..., :1])
    if s < num_samples:  # fewer seeds than samples: repeat the first member
        index = torch.cat([index, index[..., :1].expand(b, m, num_samples - s)], dim=2)
    local = torch.gather(local, 2, index.unsqueeze(-1).expand(b, m, num_samples, 3))
    return index, local


class CylinderGroup(nn.Module):
    """GSNet's CloudCrop on the seeds: grouped (normalised local xyz ⊕ features) → shared MLP → max-pool.

    Args:
        channels: C, seed feature channels.
        out_channels: shared-MLP channels (the last one is the output).
        radius, hmin, hmax, num_samples: cylinder (metres) and S.
    """

    def __init__(
        self,
        channels: int,
        out_channels: Sequence[int],
        radius: float,
        hmin: float,
        hmax: float,
        num_samples: int,
    ) -> None:
        super().__init__()
        self.radius, self.hmin, self.hmax, self.num_samples = radius, hmin, hmax, num_samples
        layers: list[nn.Module] = []
        prev = channels + 3
        for c in out_channels:
            layers += [nn.Conv2d(prev, c, 1, bias=False), group_norm(c), nn.ReLU(inplace=True)]
            prev = c
        self.mlp = nn.Sequential(*layers)
        self.out_channels = prev

    def forward(
        self, xyz: torch.Tensor, features: torch.Tensor, rotations: torch.Tensor, valid: torch.Tensor
    ) -> torch.Tensor:
        """Args:
            xyz: (B, M, 3) seeds, metres.  features: (B, C, M).  rotations: (B, M, 3, 3).  valid: (B, M).
        Returns:
            (B, out_channels, M) grouped features.
        """
        b = features.shape[0]
        index, local = cylinder_query(
            xyz, rotations, valid, self.radius, self.hmin, self.hmax, self.num_samples
        )
        rows = torch.arange(b, device=features.device).view(b, 1, 1)
        grouped = features.transpose(1, 2)[rows, index]  # (B, M, S, C); backward scatters into (B, M, C) only
        x = torch.cat([local / self.radius, grouped], dim=3).permute(0, 3, 1, 2)  # (B, 3 + C, M, S)
        return self.mlp(x).max(dim=3).values


class ScoreWidthHead(nn.Module):
    """(B, C, M) grouped features → scores and width predictions, each (B, M, A, D)."""

    def __init__(self, channels: int, num_angles: int, num_depths: int) -> None:
        super().__init__()
        self.num_angles, self.num_depths = num_angles, num_depths
        self.mlp = point_mlp([channels, channels, 2 * num_angles * num_depths])

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, _, m = features.shape
        out = self.mlp(features).reshape(b, 2, self.num_angles, self.num_depths, m)
        out = out.permute(0, 1, 4, 2, 3)  # (B, 2, M, A, D)
        return out[:, 0], out[:, 1]
