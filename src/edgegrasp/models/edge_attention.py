"""Edge spatial encoding attention (paper IV.C, Eq. 4–6) and the summation used by the ablations.

* d_edge: for each pixel of the graspable region (Ĝ > S2), the distance in the image plane to the
  nearest pixel outside it, with the u axis divided by the image width and the v axis by the height
  (paper: "computed in pixel space and normalized by the image width and height"). Pixels outside the
  region get 0; the image border counts as an edge. It is the exact Euclidean distance transform on the
  model's device (scipy's on a CPU, an equal torch one elsewhere, only at the pixels the tokens read:
  :func:`edge_distance_at`); the block owns it: a fusion module gets F_ext and the region
  (:class:`ExternalFeatures`).
* Eq. 4: PE(d) = [sin(d·2^k·π), cos(d·2^k·π)], k = 0 … K−1 (K = 10).
* Eq. 5: F_d = MLP(concat(d, PE(d))).
* Eq. 6: F_fused = MLP(CrossAttention(F'_int, F'_ext, F_d)). The token sets are this project's choice
  (DESIGN §3; switch ``fusion.keys``): the query is F'_int + F_d of the point; keys/values are F_ext
  read on a small window of pixels around the point's pixel (nearest pixels), each plus its own F_d
  (``window``), or just F'_ext and F'_int at the point (``point``). The block is a pre-norm
  transformer layer: x = q + Attn(LN(q), LN(kv)); F_fused = x + MLP(LN(x)). It runs on the graspable
  points (Ĝ > S2, paper IV.C: F'_ext is "aligned based on the graspable map ... using the threshold
  S2"); the other points keep F'_int (they can never be seeds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from edgegrasp.models.config import FusionConfig
from edgegrasp.models.sampling import nearest_pixel_index, sample_pixels


@dataclass(frozen=True)
class ExternalFeatures:
    """What a fusion module reads from the image branch.

    Attributes:
        features: (B, C, H, W) F_ext over the network image.
        region: (B, H, W) bool graspable region (Ĝ > S2, or the teacher's region): ESEA's d_edge is the
            distance to its edge. The fused points are chosen separately (``point_mask``); under teacher
            forcing both come from the ground truth (see :meth:`EdgeGrasp.forward_seeds`).
    """

    features: torch.Tensor
    region: torch.Tensor


EDGE_DISTANCE_CHUNK = 1 << 22
"""Largest number of (query pixel, candidate column) pairs evaluated at once by :func:`edge_distance_at`."""


def _outside_distances(region: torch.Tensor, dim: int) -> torch.Tensor:
    """(B, H, W) int64: pixels along ``dim`` (1 = rows, 2 = columns) to the nearest non-region pixel,
    the ring just outside the image counting as non-region (0 outside the region)."""
    n = region.shape[dim]
    shape = [1, 1, 1]
    shape[dim] = n
    pos = torch.arange(n, device=region.device).view(shape)
    outside = ~region
    before = torch.where(outside, pos, -1).cummax(dim=dim).values  # last non-region at or before (−1: ring)
    after = torch.where(outside, pos, n).flip(dim).cummin(dim=dim).values.flip(dim)  # first at or after
    return torch.minimum(pos - before, after - pos)


def edge_distance_at(region: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """d_edge of the pixels ``index``, computed where the region lives (no host copy on an accelerator).

    On the CPU: scipy's exact distance transform of the whole map (:func:`edge_distance_map_scipy`, a
    few ms for 224×400), then the queried pixels; elsewhere :func:`edge_distance_at_torch`, which gives
    the same float32 values (``tests/models/test_model_edge_attention.py``) but is an order of magnitude
    slower than scipy on a CPU.

    Args:
        region: (B, H, W) bool graspable region (Ĝ > S2).
        index: (Q,) int64 flat indices ``b·H·W + v·W + u`` of the query pixels.
    Returns:
        (Q,) float32 normalised distances (0 outside the region).
    """
    if region.device.type == "cpu":
        return edge_distance_map_scipy(region).reshape(-1)[index]
    return edge_distance_at_torch(region, index)


def edge_distance_map_scipy(region: torch.Tensor) -> torch.Tensor:
    """(B, H, W) bool CPU region → (B, 1, H, W) float32 d_edge by :func:`scipy.ndimage.distance_transform_edt`
    (a non-region ring around the image makes the border an edge)."""
    from scipy.ndimage import distance_transform_edt  # exact O(HW) Euclidean distance transform

    b, h, w = region.shape
    padded = np.zeros((b, h + 2, w + 2), dtype=bool)
    padded[:, 1:-1, 1:-1] = region.detach().numpy()
    out = np.stack([distance_transform_edt(m, sampling=(1.0 / h, 1.0 / w))[1:-1, 1:-1] for m in padded])
    return torch.from_numpy(out.astype(np.float32)).unsqueeze(1)


def edge_distance_at_torch(region: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """:func:`edge_distance_at` in torch on the region's device: the exact Euclidean distance transform at
    the queried pixels, equal to the value of :func:`scipy.ndimage.distance_transform_edt`.

    Separable: with g(i, j') the rows from (i, j') to the nearest non-region pixel of column j',
    d²(i, j) = min over j' of ((j − j')/W)² + (g(i, j')/H)², each term in float64 as scipy forms it; the
    candidate columns are bounded by the distance to the nearest non-region pixel of the pixel's own row
    and column (no farther column can be nearer).

    Args:
        region: (B, H, W) bool graspable region (Ĝ > S2).
        index: (Q,) int64 flat indices ``b·H·W + v·W + u`` of the query pixels.
    Returns:
        (Q,) float32 normalised distances (0 outside the region).
    """
    _, h, w = region.shape
    rows = _outside_distances(region, 1).reshape(-1)  # (B·H·W,) g
    q_rows, q_cols = rows[index], _outside_distances(region, 2).reshape(-1)[index]
    sh = 1.0 / h
    own = q_rows.double() * sh
    best = own * own  # the pixel's own column
    inside = torch.nonzero(q_rows > 0)[:, 0]  # pixels outside the region are at 0
    if inside.numel() == 0:
        return best.sqrt().float()
    q_rows, q_cols, flat = q_rows[inside], q_cols[inside], index[inside]
    # a column farther than the nearest non-region pixel of the row (or of the column, rescaled) cannot
    # be nearer; one more column keeps the ties at that bound
    bound = torch.minimum(q_cols.double(), q_rows.double() * (w / h))
    reach = (torch.ceil(bound).long() + 1).clamp(max=w + 1)  # (Q',) candidate columns each side
    bucket = torch.ceil(torch.log2(reach.double())).long()  # queries of similar reach go together
    sub = best[inside]
    for k in torch.unique(bucket).tolist():
        sel = torch.nonzero(bucket == k)[:, 0]
        sub[sel] = _nearest_in_columns(rows, flat[sel], sub[sel], int(reach[sel].max()), h, w)
    best[inside] = sub
    return best.sqrt().float()


def _nearest_in_columns(
    rows: torch.Tensor, flat: torch.Tensor, best: torch.Tensor, reach: int, h: int, w: int
) -> torch.Tensor:
    """min(best, ((j − j')/W)² + (g(i, j')/H)²) over the columns j' ≠ j within ``reach`` of each query.

    Args:
        rows: (B·H·W,) int64 g of every pixel.  flat: (Q,) query pixels.  best: (Q,) float64 d² so far.
    """
    sh, sw = 1.0 / h, 1.0 / w
    col = flat % w
    row_start = flat - col  # flat index of column 0 of the query's row
    offsets = torch.cat([torch.arange(-reach, 0), torch.arange(1, reach + 1)]).to(flat.device)
    chunk = max(1, EDGE_DISTANCE_CHUNK // len(flat))
    for start in range(0, len(offsets), chunk):
        dj = offsets[start : start + chunk]  # (K,)
        cand = col.unsqueeze(1) + dj  # (Q, K) candidate columns
        in_image = (cand >= 0) & (cand < w)
        g = rows[row_start.unsqueeze(1) + cand.clamp(0, w - 1)].double() * sh
        g = torch.where(in_image, g, 0.0)  # the ring columns −1 and W are non-region
        du = dj.double() * sw
        d2 = torch.where(in_image | (cand == -1) | (cand == w), g * g + du * du, torch.inf)
        best = torch.minimum(best, d2.min(dim=1).values)
    return best


def edge_distance_map(region: torch.Tensor) -> torch.Tensor:
    """Normalised distance of every region pixel to the region's edge (:func:`edge_distance_at` of
    every pixel, on the region's device).

    Args:
        region: (B, H, W) bool graspable region (Ĝ > S2).
    Returns:
        (B, 1, H, W) float32: sqrt((Δu/W)² + (Δv/H)²) to the nearest non-region pixel (or the image
        border); 0 outside the region. Not differentiable (the region is a thresholded map).
    """
    b, h, w = region.shape
    index = torch.arange(b * h * w, device=region.device)
    return edge_distance_at(region, index).view(b, 1, h, w)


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
        """(...) distances → (..., channels). The MLP runs once per distinct value (nearest-pixel distances
        repeat a lot: a window shares most of its pixels with its neighbours')."""
        values, inverse = torch.unique(d, return_inverse=True)
        table = self.mlp(edge_positional_encoding(values, self.num_frequencies))  # (U, C)
        return torch.index_select(table, 0, inverse.reshape(-1)).reshape(*d.shape, -1)  # index_add backward


def window_offsets(size: int, stride_px: float) -> torch.Tensor:
    """(size², 2) pixel offsets (du, dv) of a size×size grid with ``stride_px`` spacing, centre first."""
    r = torch.arange(size, dtype=torch.float32) - (size - 1) / 2
    dv, du = torch.meshgrid(r, r, indexing="ij")
    offsets = torch.stack([du.reshape(-1), dv.reshape(-1)], dim=1) * stride_px
    order = torch.argsort(offsets.norm(dim=1), stable=True)
    return offsets[order]


def pack_rows(mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Indices of the selected points of each batch element, padded to the largest count.

    Args:
        mask: (B, N) bool.
    Returns:
        index: (B, P) int64, the selected points first (in index order), then other, unselected points;
            the indices of a row are distinct.
        valid: (B, P) bool, which entries are selected points.
    """
    counts = mask.sum(dim=1)
    p = int(counts.max()) if mask.numel() else 0
    index = torch.argsort((~mask).to(torch.int8), dim=1, stable=True)[:, :p]
    valid = torch.arange(p, device=mask.device) < counts.unsqueeze(1)
    return index, valid


def gather_rows(x: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """(B, N, ...) rows at (B, P) indices → (B, P, ...)."""
    rows = torch.arange(x.shape[0], device=x.device).unsqueeze(1)
    return x[rows, index]


def scatter_rows(
    base: torch.Tensor, index: torch.Tensor, valid: torch.Tensor, values: torch.Tensor
) -> torch.Tensor:
    """``base`` (B, N, C) with the rows ``index`` (B, P) replaced by ``values`` (B, P, C) where ``valid``."""
    src = torch.where(valid.unsqueeze(-1), values.to(base.dtype), gather_rows(base, index))
    return base.scatter(1, index.unsqueeze(-1).expand(-1, -1, base.shape[-1]), src)


class EdgeSpatialAttention(nn.Module):
    """ESEA: fuse F'_int and F_ext guided by the edge encoding F_d (Eq. 4–6), on the graspable points.

    Multi-head attention of one query per point over its K key tokens, written out with einsum (one
    query per point makes ``nn.MultiheadAttention``'s reshapes the dominant cost on a CPU).

    Args:
        channels: C of F'_int, F_ext and the output.
        cfg: fusion config (token set, window, heads, K).
    """

    def __init__(self, channels: int, cfg: FusionConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.num_heads = cfg.num_heads
        self.edge_encoder = EdgeDistanceEncoder(channels, cfg.pe_num_frequencies, cfg.mlp_ratio)
        self.norm_q = nn.LayerNorm(channels)
        self.norm_kv = nn.LayerNorm(channels)
        self.q, self.k, self.v = (nn.Linear(channels, channels) for _ in range(3))
        self.out = nn.Linear(channels, channels)
        self.norm_out = nn.LayerNorm(channels)
        self.mlp = nn.Sequential(
            nn.Linear(channels, channels * cfg.mlp_ratio),
            nn.GELU(),
            nn.Linear(channels * cfg.mlp_ratio, channels),
        )
        self.register_buffer(
            "offsets", window_offsets(cfg.window_size, cfg.window_stride_px), persistent=False
        )

    def attend(self, query: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """Pre-norm cross-attention block. query (B, P, C), tokens (B, P, K, C) → (B, P, C)."""
        kv = self.norm_kv(tokens)
        return self.attend_kv(query, self.k(kv), self.v(kv))

    def window_key_value(
        self, f_ext: torch.Tensor, pixel_dist: torch.Tensor, pixels: torch.Tensor, inverse: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Keys and values of the window tokens, computed once per distinct pixel.

        A token is F_ext + F_d at one nearest pixel, and LN, K and V act on each token alone, so a pixel
        that several windows share (most of them: the window stride is a few pixels) is projected
        once and the result gathered — the same numbers as projecting every (point, window) token.

        Args:
            f_ext: (B, C, H, W).
            pixel_dist: (U,) d_edge of the distinct pixels.
            pixels: (U,) their flat ids ``b·H·W + v·W + u`` (:meth:`window_pixels`).
            inverse: (B, P, K) the distinct pixel of every window token.
        Returns:
            key, value: (B, P, K, C).
        """
        b, c, h, w = f_ext.shape
        ext = f_ext.permute(0, 2, 3, 1).reshape(b * h * w, c).index_select(0, pixels)  # (U, C)
        kv = self.norm_kv(ext + self.edge_encoder(pixel_dist))
        flat = inverse.reshape(-1)
        key = self.k(kv).index_select(0, flat).view(*inverse.shape, c)
        value = self.v(kv).index_select(0, flat).view(*inverse.shape, c)
        return key, value

    def window_pixels(self, pix: torch.Tensor, height: int, width: int) -> torch.Tensor:
        """(B, P, K) flat ids ``b·H·W + v·W + u`` of the nearest pixel of every token position: the K
        window samples around each point (``keys='window'``; the point's own pixel first) or the point's
        pixel alone (``keys='point'``, K = 1)."""
        b = pix.shape[0]
        win = pix.unsqueeze(2)
        if self.cfg.keys == "window":
            win = win + self.offsets.to(pix.dtype)  # (B, P, K, 2); offset 0 first
        batch = torch.arange(b, device=pix.device).view(b, 1, 1)
        return batch * (height * width) + nearest_pixel_index(win, height, width)

    def attend_kv(self, query: torch.Tensor, key: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
        """The block from projected keys and values: query (B, P, C), key/value (B, P, K, C) → (B, P, C)."""
        b, p, k, c = key.shape
        h = self.num_heads
        d = c // h
        q = self.q(self.norm_q(query)).view(b, p, 1, h, d)
        key = key.reshape(b, p, k, h, d)  # (B, P, K, h, d): a view of the gathered tokens
        value = value.reshape(b, p, k, h, d)
        # softmax_K(q·k / √d) over the K tokens, then Σ_K w·v: broadcast products summed over the
        # contiguous axis, because einsum's batched matmul first copies both token tensors into its
        # (B·P·h, d, K) layout and multiplies K ≤ 9 columns at a time (the same numbers to ~1e-7, 2x faster)
        weights = (q * key).sum(dim=-1).mul_(d**-0.5).softmax(dim=2)  # (B, P, K, h)
        attended = (weights.unsqueeze(-1) * value).sum(dim=2).reshape(b, p, c)
        x = query + self.out(attended)
        return x + self.mlp(self.norm_out(x))

    def forward(
        self,
        f_int: torch.Tensor,
        ext: ExternalFeatures,
        pixels: torch.Tensor,
        point_mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Args:
            f_int: (B, N, C) F'_int per point.
            ext: F_ext over the network image and the graspable region whose d_edge this block computes
                (:func:`edge_distance_at`, only at the pixels its tokens read).
            pixels: (B, N, 2) float (u, v) of each point in the network image.
            point_mask: (B, N) bool graspable points (Ĝ > S2) to fuse; the others keep F'_int
                (None = every point).
        Returns:
            (B, N, C) F_fused.
        """
        if point_mask is None:
            point_mask = torch.ones(f_int.shape[:2], dtype=torch.bool, device=f_int.device)
        index, valid = pack_rows(point_mask)
        if index.shape[1] == 0:
            return f_int
        f_in, pix = gather_rows(f_int, index), gather_rows(pixels, index)  # (B, P, C), (B, P, 2)
        f_ext = ext.features
        ids = self.window_pixels(pix, f_ext.shape[2], f_ext.shape[3])  # (B, P, K)
        distinct, inverse = torch.unique(ids.reshape(-1), return_inverse=True)  # (U,), (B·P·K,)
        inverse = inverse.view(ids.shape)
        pixel_dist = edge_distance_at(ext.region, distinct)  # (U,) d_edge
        f_d = self.edge_encoder(pixel_dist[inverse[..., 0]])  # (B, P, C) at each point's own pixel
        query = f_in + f_d
        if self.cfg.keys == "window":
            fused = self.attend_kv(query, *self.window_key_value(f_ext, pixel_dist, distinct, inverse))
        else:
            tokens = torch.stack([sample_pixels(f_ext, pix) + f_d, query], dim=2)  # (B, P, 2, C)
            fused = self.attend(query, tokens)
        return scatter_rows(f_int, index, valid, fused)


class SumFusion(nn.Module):
    """Ablation without ESEA (Table II): F_fused = F'_int + F'_ext on the graspable points (F_ext sampled
    at each point's pixel); the other points keep F'_int. Same call as :class:`EdgeSpatialAttention`; the
    region in ``ext`` is not used."""

    def forward(self, f_int: torch.Tensor, ext: ExternalFeatures, pixels: torch.Tensor,
                point_mask: torch.Tensor | None = None) -> torch.Tensor:
        f_pts = sample_pixels(ext.features, pixels)
        return f_int + (f_pts if point_mask is None else f_pts * point_mask.unsqueeze(-1).to(f_pts.dtype))
