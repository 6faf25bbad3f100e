"""Edge spatial encoding attention (paper IV.C, Eq. 4–6) and the summation used by the ablations.

* d_edge: for each pixel of the graspable region (Ĝ > S2), the distance in the image plane to the
  nearest pixel outside it, with the u axis divided by the image width and the v axis by the height
  (paper: "computed in pixel space and normalized by the image width and height"). Pixels outside the
  region get 0; the image border counts as an edge.
* Eq. 4: PE(d) = [sin(d·2^k·π), cos(d·2^k·π)], k = 0 … K−1 (K = 10).
* Eq. 5: F_d = MLP(concat(d, PE(d))).
* Eq. 6: F_fused = MLP(CrossAttention(F'_int, F'_ext, F_d)). The token sets are this project's choice
  (DESIGN §3; switch ``fusion.keys``): the query is F'_int + F_d of the point; keys/values are F_ext
  sampled on a small window around the point's pixel, each plus its own F_d (``window``), or just
  F'_ext and F'_int at the point (``point``). The block is a pre-norm transformer layer:
  x = q + Attn(LN(q), LN(kv)); F_fused = x + MLP(LN(x)).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from edgegrasp.models.config import FusionConfig
from edgegrasp.models.sampling import sample_pixels


def edge_distance_map(region: torch.Tensor) -> torch.Tensor:
    """Normalised distance of every region pixel to the region's edge.

    Args:
        region: (B, H, W) bool graspable region (Ĝ > S2).
    Returns:
        (B, 1, H, W) float32: sqrt((Δu/W)² + (Δv/H)²) to the nearest non-region pixel (or the image
        border); 0 outside the region. Not differentiable (the region is a thresholded map).
    """
    from scipy.ndimage import distance_transform_edt  # exact O(HW) Euclidean distance transform

    b, h, w = region.shape
    mask = region.detach().cpu().numpy()
    padded = np.zeros((b, h + 2, w + 2), dtype=bool)  # a background ring makes the border an edge
    padded[:, 1:-1, 1:-1] = mask
    out = np.stack([distance_transform_edt(m, sampling=(1.0 / h, 1.0 / w))[1:-1, 1:-1] for m in padded])
    return torch.from_numpy(out.astype(np.float32)).to(region.device).unsqueeze(1)


def edge_positional_encoding(d: torch.Tensor, num_frequencies: int) -> torch.Tensor:
    """Eq. 4 with the distance itself in front (the input of Eq. 5).

    Args:
        d: (...,) normalised edge distances.
        num_frequencies: K; frequencies 2^k·π for k = 0 … K−1.
    Returns:
        (..., 1 + 2K): [d, sin(d·2^0·π) … sin(d·2^(K−1)·π), cos(d·2^0·π) … cos(d·2^(K−1)·π)].
    """
    freqs = math.pi * 2.0 ** torch.arange(num_frequencies, device=d.device, dtype=d.dtype)  # (K,)
    angles = d.unsqueeze(-1) * freqs  # (..., K)
    return torch.cat([d.unsqueeze(-1), torch.sin(angles), torch.cos(angles)], dim=-1)


class EdgeDistanceEncoder(nn.Module):
    """Eq. 5: F_d = MLP([d, PE(d)]) → (..., channels)."""

    def __init__(self, channels: int, num_frequencies: int, mlp_ratio: int) -> None:
        super().__init__()
        self.num_frequencies = num_frequencies
        hidden = channels * mlp_ratio
        self.mlp = nn.Sequential(
            nn.Linear(1 + 2 * num_frequencies, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, channels)
        )

    def forward(self, d: torch.Tensor) -> torch.Tensor:
        return self.mlp(edge_positional_encoding(d, self.num_frequencies))


def window_offsets(size: int, stride_px: float) -> torch.Tensor:
    """(size², 2) pixel offsets (du, dv) of a size×size grid with ``stride_px`` spacing, centre first."""
    r = torch.arange(size, dtype=torch.float32) - (size - 1) / 2
    dv, du = torch.meshgrid(r, r, indexing="ij")
    offsets = torch.stack([du.reshape(-1), dv.reshape(-1)], dim=1) * stride_px
    order = torch.argsort(offsets.norm(dim=1), stable=True)
    return offsets[order]


class EdgeSpatialAttention(nn.Module):
    """ESEA: fuse F'_int and F_ext guided by the edge encoding F_d (Eq. 4–6).

    Args:
        channels: C of F'_int, F_ext and the output.
        cfg: fusion config (token set, window, heads, K).
    """

    def __init__(self, channels: int, cfg: FusionConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.edge_encoder = EdgeDistanceEncoder(channels, cfg.pe_num_frequencies, cfg.mlp_ratio)
        self.norm_q = nn.LayerNorm(channels)
        self.norm_kv = nn.LayerNorm(channels)
        self.attn = nn.MultiheadAttention(channels, cfg.num_heads, batch_first=True)
        self.norm_out = nn.LayerNorm(channels)
        self.mlp = nn.Sequential(
            nn.Linear(channels, channels * cfg.mlp_ratio),
            nn.GELU(),
            nn.Linear(channels * cfg.mlp_ratio, channels),
        )
        self.register_buffer(
            "offsets", window_offsets(cfg.window_size, cfg.window_stride_px), persistent=False
        )

    def forward(
        self, f_int: torch.Tensor, f_ext: torch.Tensor, edge_dist: torch.Tensor, pixels: torch.Tensor
    ) -> torch.Tensor:
        """Args:
            f_int: (B, N, C) F'_int per point.
            f_ext: (B, C, H, W) F_ext over the network image.
            edge_dist: (B, 1, H, W) d_edge map (:func:`edge_distance_map`).
            pixels: (B, N, 2) float (u, v) of each point in the network image.
        Returns:
            (B, N, C) F_fused.
        """
        b, n, c = f_int.shape
        d_point = sample_pixels(edge_dist, pixels)[..., 0]  # (B, N)
        f_d = self.edge_encoder(d_point)  # (B, N, C)
        query = f_int + f_d
        if self.cfg.keys == "window":
            win = pixels.unsqueeze(2) + self.offsets.to(pixels.dtype)  # (B, N, K, 2)
            tokens = sample_pixels(f_ext, win) + self.edge_encoder(sample_pixels(edge_dist, win)[..., 0])
        else:
            tokens = torch.stack([sample_pixels(f_ext, pixels) + f_d, query], dim=2)  # (B, N, 2, C)
        q = query.reshape(b * n, 1, c)
        kv = self.norm_kv(tokens.reshape(b * n, -1, c))  # (B·N, K, C)
        x = q + self.attn(self.norm_q(q), kv, kv, need_weights=False)[0]
        x = x + self.mlp(self.norm_out(x))
        return x.reshape(b, n, c)


class SumFusion(nn.Module):
    """Ablation without ESEA (Table II): F_fused = F'_int + F'_ext (F_ext sampled at each point's pixel)."""

    def forward(
        self, f_int: torch.Tensor, f_ext: torch.Tensor, edge_dist: torch.Tensor | None, pixels: torch.Tensor
    ) -> torch.Tensor:
        return f_int + sample_pixels(f_ext, pixels)
