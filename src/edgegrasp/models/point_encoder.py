"""Internal edge net N_int (paper Eq. 2–3): quantise points, sparse 3D ResUNet, features back to points.

V = {q(x_i, y_i, z_i) | Ĝ(x_i, y_i, z_i) > S1} (Eq. 2) — the caller passes which points to voxelise
(the interior for EdgeGrasp, every point for GSNet); F_int = N_int(V) (Eq. 3) is a MinkUNet14-style
sparse ResUNet on spconv. F'_int: voxelised points read their voxel's feature (the inverse index of the
quantisation); every other point takes the inverse-distance weighted features of its nearest voxels,
which is how interior geometry reaches the incomplete edge (DESIGN §3).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from edgegrasp.models.config import PointEncoderConfig
from edgegrasp.models.sampling import knn
from edgegrasp.models.spconv_backend import spconv

NUM_LEVELS = 4
"""Stride-2 down-sampling stages of the UNet (tensor strides 1 → 16)."""
GRID_MULTIPLE = 2**NUM_LEVELS
"""The sparse grid's spatial shape is padded to a multiple of this so every level has ≥ 1 cell."""
IDW_EPS_M = 1e-8
"""Added to neighbour distances (metres) before inverting them for inverse-distance weights."""


@dataclass(frozen=True)
class Voxels:
    """Quantised points.

    Attributes:
        coords: (V, 4) int32 ``[batch, i, j, k]`` grid cells (non-negative, spconv's batch-first layout).
        centres: (V, 3) float32 cell centres, metres, in the input frame.
        point_to_voxel: (P,) int64 voxel of every input point (the quantisation's inverse index).
        spatial_shape: grid size per axis, padded to a multiple of :data:`GRID_MULTIPLE`.
        batch_size: B.
    """

    coords: torch.Tensor
    centres: torch.Tensor
    point_to_voxel: torch.Tensor
    spatial_shape: tuple[int, int, int]
    batch_size: int


def voxelize(xyz: torch.Tensor, batch: torch.Tensor, voxel_size: float, batch_size: int) -> Voxels:
    """Quantise points to the nearest-cell grid ``floor(xyz / voxel_size)`` (Eq. 2's q).

    Args:
        xyz: (P, 3) float positions, metres (P ≥ 1).
        batch: (P,) int64 batch element of each point.
        voxel_size: cell side, metres.
        batch_size: B.
    """
    cell = torch.floor(xyz.detach() / voxel_size).long()  # (P, 3)
    origin = cell.min(dim=0).values
    grid = cell - origin
    size = grid.max(dim=0).values + 1
    shape = ((size + GRID_MULTIPLE - 1) // GRID_MULTIPLE) * GRID_MULTIPLE
    key = ((batch * shape[0] + grid[:, 0]) * shape[1] + grid[:, 1]) * shape[2] + grid[:, 2]
    unique_key, inverse = torch.unique(key, return_inverse=True)
    k = unique_key % shape[2]
    j = (unique_key // shape[2]) % shape[1]
    i = (unique_key // (shape[2] * shape[1])) % shape[0]
    b = unique_key // (shape[2] * shape[1] * shape[0])
    ijk = torch.stack([i, j, k], dim=1)
    centres = ((ijk + origin).float() + 0.5) * voxel_size
    coords = torch.cat([b[:, None], ijk], dim=1).int()
    return Voxels(coords, centres.to(xyz.dtype), inverse, tuple(int(s) for s in shape.tolist()), batch_size)


def scatter_mean(values: torch.Tensor, index: torch.Tensor, size: int) -> torch.Tensor:
    """Mean of the rows of ``values`` (P, C) that share an ``index`` (P,) → (size, C)."""
    total = values.new_zeros(size, values.shape[1]).index_add_(0, index, values)
    count = values.new_zeros(size).index_add_(0, index, torch.ones_like(index, dtype=values.dtype))
    return total / count.clamp(min=1).unsqueeze(1)


class VoxelBatchNorm(nn.BatchNorm1d):
    """BatchNorm over voxel features that also works when a level holds a single voxel.

    In training, batch statistics of one row are undefined (torch raises); such a call normalises with
    the running statistics instead and leaves them unchanged. That happens when only a handful of points
    are voxelised (e.g. early in training, when few points pass Ĝ > S1).
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.training and x.shape[0] <= 1:
            return nn.functional.batch_norm(
                x, self.running_mean, self.running_var, self.weight, self.bias, training=False, eps=self.eps
            )
        return super().forward(x)


class SparseBasicBlock(spconv.SparseModule):
    """ResNet basic block on a sparse tensor: two submanifold 3×3×3 convs and a shortcut."""

    def __init__(self, in_ch: int, out_ch: int, indice_key: str) -> None:
        super().__init__()
        self.conv1 = spconv.SubMConv3d(in_ch, out_ch, 3, bias=False, indice_key=indice_key)
        self.bn1 = VoxelBatchNorm(out_ch)
        self.conv2 = spconv.SubMConv3d(out_ch, out_ch, 3, bias=False, indice_key=indice_key)
        self.bn2 = VoxelBatchNorm(out_ch)
        self.shortcut = (
            nn.Identity()
            if in_ch == out_ch
            else nn.Sequential(nn.Linear(in_ch, out_ch, bias=False), VoxelBatchNorm(out_ch))
        )
        self.act = nn.ReLU(inplace=True)

    def forward(self, x):
        out = self.conv1(x)
        out = out.replace_feature(self.act(self.bn1(out.features)))
        out = self.conv2(out)
        return out.replace_feature(self.act(self.bn2(out.features) + self.shortcut(x.features)))


def _down(in_ch: int, out_ch: int, stride: int) -> spconv.SparseSequential:
    """Stride-2 sparse conv (kernel 2) from tensor stride ``stride`` to ``2·stride``, BN, ReLU."""
    return spconv.SparseSequential(
        spconv.SparseConv3d(in_ch, out_ch, 2, stride=2, bias=False, indice_key=f"down{stride}"),
        VoxelBatchNorm(out_ch),
        nn.ReLU(inplace=True),
    )


def _up(in_ch: int, out_ch: int, stride: int) -> spconv.SparseSequential:
    """Inverse of :func:`_down` from tensor stride ``2·stride`` back to ``stride`` (same indices)."""
    return spconv.SparseSequential(
        spconv.SparseInverseConv3d(in_ch, out_ch, 2, bias=False, indice_key=f"down{stride}"),
        VoxelBatchNorm(out_ch),
        nn.ReLU(inplace=True),
    )


def _cat(a, b):
    """Concatenate the features of two sparse tensors on the same indices (a U-Net skip)."""
    return a.replace_feature(torch.cat([a.features, b.features], dim=1))


class SparseResUNet14(nn.Module):
    """MinkUNet14-style sparse ResUNet (GSNet's backbone, reference D.2), one basic block per stage.

    Layer names encode the tensor stride: ``conv{i}p{s}s2`` goes from stride s to 2s, ``convtr{i}p{s}s2``
    from s back to s/2.

    Args:
        in_channels: per-voxel input channels.
        out_channels: channels of F_int.
        init_dim: channels of conv0.
        planes: channels of the 8 stages.
        conv0_kernel: kernel of conv0.
    """

    def __init__(
        self, in_channels: int, out_channels: int, init_dim: int, planes: Sequence[int], conv0_kernel: int
    ) -> None:
        super().__init__()
        p = list(planes)
        self.conv0p1s1 = spconv.SparseSequential(
            spconv.SubMConv3d(in_channels, init_dim, conv0_kernel, bias=False, indice_key="subm1_conv0"),
            VoxelBatchNorm(init_dim),
            nn.ReLU(inplace=True),
        )
        self.conv1p1s2, self.block1 = _down(init_dim, init_dim, 1), SparseBasicBlock(init_dim, p[0], "subm2")
        self.conv2p2s2, self.block2 = _down(p[0], p[0], 2), SparseBasicBlock(p[0], p[1], "subm4")
        self.conv3p4s2, self.block3 = _down(p[1], p[1], 4), SparseBasicBlock(p[1], p[2], "subm8")
        self.conv4p8s2, self.block4 = (
            _down(p[2], p[2], 8),
            SparseBasicBlock(p[2], p[3], "subm16"),
        )  # stride 16
        self.convtr4p16s2, self.block5 = _up(p[3], p[4], 8), SparseBasicBlock(p[4] + p[2], p[4], "subm8")
        self.convtr5p8s2, self.block6 = _up(p[4], p[5], 4), SparseBasicBlock(p[5] + p[1], p[5], "subm4")
        self.convtr6p4s2, self.block7 = _up(p[5], p[6], 2), SparseBasicBlock(p[6] + p[0], p[6], "subm2")
        self.convtr7p2s2, self.block8 = _up(p[6], p[7], 1), SparseBasicBlock(p[7] + init_dim, p[7], "subm1")
        self.final = nn.Linear(p[7], out_channels)
        self.feature_info = [dict(module="final", num_chs=out_channels, reduction=1)]

    def forward(self, x):
        """Sparse tensor with (V, in_channels) features → (V, out_channels) features on the same voxels."""
        s1 = self.conv0p1s1(x)  # tensor_stride=1
        s2 = self.block1(self.conv1p1s2(s1))  # tensor_stride=2
        s4 = self.block2(self.conv2p2s2(s2))  # tensor_stride=4
        s8 = self.block3(self.conv3p4s2(s4))  # tensor_stride=8
        s16 = self.block4(self.conv4p8s2(s8))  # tensor_stride=16
        u8 = self.block5(_cat(self.convtr4p16s2(s16), s8))
        u4 = self.block6(_cat(self.convtr5p8s2(u8), s4))
        u2 = self.block7(_cat(self.convtr6p4s2(u4), s2))
        u1 = self.block8(_cat(self.convtr7p2s2(u2), s1))
        return self.final(u1.features)


class PointEncoder(nn.Module):
    """Quantise the chosen points, run the sparse UNet, and give every point a feature (F'_int).

    Args:
        cfg: point encoder config.
        in_channels: per-point input channels.
        out_channels: channels of F_int.
    """

    def __init__(self, cfg: PointEncoderConfig, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.out_channels = out_channels
        self.unet = SparseResUNet14(in_channels, out_channels, cfg.init_dim, cfg.planes, cfg.conv0_kernel)
        self.feature_info = self.unet.feature_info

    def forward(self, xyz: torch.Tensor, features: torch.Tensor, voxel_mask: torch.Tensor) -> torch.Tensor:
        """Args:
            xyz: (B, N, 3) float points, metres, camera frame.
            features: (B, N, C_in) per-point input features.
            voxel_mask: (B, N) bool, the points to voxelise (the set of Eq. 2).
        Returns:
            (B, N, C) F'_int; zeros for a batch element with nothing voxelised.
        """
        b, n, _ = xyz.shape
        flat_xyz = xyz.reshape(b * n, 3)
        point_batch = torch.arange(b, device=xyz.device).repeat_interleave(n)
        chosen = torch.nonzero(voxel_mask.reshape(-1)).squeeze(1)
        if len(chosen) == 0:
            return xyz.new_zeros(b, n, self.out_channels) + 0.0 * self.unet.final.bias.sum()
        vox = voxelize(flat_xyz[chosen], point_batch[chosen], self.cfg.voxel_size, b)
        point_in = features.reshape(b * n, -1)[chosen].float()
        voxel_in = scatter_mean(point_in, vox.point_to_voxel, len(vox.coords))
        tensor = spconv.SparseConvTensor(voxel_in, vox.coords, list(vox.spatial_shape), b)
        with torch.autocast(device_type=xyz.device.type, enabled=False):  # sparse convs in float32 (as GSNet)
            voxel_out = self.unet(tensor)  # (V, C)
        dist, idx = knn(
            flat_xyz, vox.centres, self.cfg.propagation_neighbors, point_batch, vox.coords[:, 0].long()
        )  # (B·N, k)
        weight = torch.where(torch.isfinite(dist), 1.0 / (dist + IDW_EPS_M), torch.zeros_like(dist))
        weight = weight / weight.sum(dim=1, keepdim=True).clamp(min=torch.finfo(weight.dtype).tiny)
        spread = (voxel_out[idx] * weight.to(voxel_out.dtype).unsqueeze(-1)).sum(dim=1)  # (B·N, C)
        direct = voxel_out[vox.point_to_voxel]
        return spread.index_copy(0, chosen, direct).reshape(b, n, self.out_channels)
