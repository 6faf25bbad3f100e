"""d_edge, the positional encoding of Eq. 4 and the attention block."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.ndimage import gaussian_filter

from edgegrasp.models.config import FusionConfig
from edgegrasp.models.edge_attention import (
    EdgeDistanceEncoder,
    EdgeSpatialAttention,
    ExternalFeatures,
    SumFusion,
    edge_distance_at,
    edge_distance_at_torch,
    edge_distance_map,
    edge_distance_map_scipy,
    edge_positional_encoding,
    gather_rows,
    pack_rows,
    scatter_rows,
    window_offsets,
)
from edgegrasp.models.sampling import gather_pixels, nearest_pixel_index


def test_edge_distance_is_normalised_by_width_and_height():
    h, w = 20, 40
    region = torch.zeros(1, h, w, dtype=torch.bool)
    region[0, 5:15, 10:30] = True  # rows 5..14, cols 10..29
    d = edge_distance_map(region)[0, 0]
    assert d.shape == (h, w) and d[0, 0] == 0 and d[4, 20] == 0  # outside the region
    # row 10, col 20: nearest outside pixel is row 4 or 15 (5 rows away) or col 9/30 (10–11 cols away)
    assert d[10, 20].item() == pytest.approx(min(5 / h, 10 / w))
    assert d[5, 20].item() == pytest.approx(1 / h)  # first row inside: one row from the edge
    assert d[10, 10].item() == pytest.approx(1 / w)  # first column inside: one column from the edge


def test_image_border_counts_as_an_edge():
    region = torch.ones(1, 8, 8, dtype=torch.bool)
    d = edge_distance_map(region)[0, 0]
    assert d[0, 3].item() == pytest.approx(1 / 8) and d[3, 3].item() == pytest.approx(4 / 8)


EDGE_DISTANCE_RTOL = 2.0**-23
"""One float32 step: both sides form the distance in float64 and round it to float32, but scipy picks the
nearest outside pixel in its own C code (compiled with or without fused multiply-adds by platform), so a
near-tie between two pixels may round to the neighbouring float32 on another CPU."""

def _regions(h: int, w: int, seed: int) -> list[torch.Tensor]:
    """Noise, blobs of several sizes, all-in and all-out regions (B = 2 each)."""
    rng = np.random.default_rng(seed)
    blobs = [gaussian_filter(rng.random((2, h, w)), sigma=s, axes=(1, 2)) > 0.5 for s in (1.0, 2.5, 6.0)]
    return [
        torch.from_numpy(r)
        for r in [rng.random((2, h, w)) > 0.3, rng.random((2, h, w)) > 0.9, *blobs]
        + [np.ones((2, h, w), bool), np.zeros((2, h, w), bool)]
    ]


@pytest.mark.parametrize(("h", "w"), [(8, 8), (20, 40), (64, 112), (17, 5), (1, 9), (224, 400)])
def test_torch_edge_distance_equals_scipy(h, w):
    """The accelerator's d_edge (torch) and the CPU's (scipy) are the same float32 numbers (bit for bit on
    the machine this was written on), up to :data:`EDGE_DISTANCE_RTOL` on any CPU."""
    for i, region in enumerate(_regions(h, w, seed=h * w)):
        every = torch.arange(region.numel())
        expected = edge_distance_map_scipy(region)
        torch.testing.assert_close(
            edge_distance_at_torch(region, every).view_as(expected), expected,
            rtol=EDGE_DISTANCE_RTOL, atol=0.0, msg=f"region {i}",
        )


def test_edge_distance_at_reads_the_queried_pixels():
    region = _regions(20, 40, seed=1)[2]
    index = torch.tensor([0, 5, 799, 800, 1599, 333, 333])
    full = edge_distance_map(region).reshape(-1)
    assert torch.equal(edge_distance_at(region, index), full[index])  # the same function
    torch.testing.assert_close(
        edge_distance_at_torch(region, index), full[index], rtol=EDGE_DISTANCE_RTOL, atol=0.0
    )


def test_positional_encoding_eq4_by_hand():
    d = torch.tensor([0.25])
    pe = edge_positional_encoding(d, 10)[0]
    assert pe.shape == (21,) and pe[0] == 0.25
    k = torch.arange(10, dtype=torch.float32)
    assert torch.allclose(pe[1:11], torch.sin(0.25 * 2**k * math.pi), atol=1e-6)
    assert torch.allclose(pe[11:], torch.cos(0.25 * 2**k * math.pi), atol=1e-6)
    assert pe[1].item() == pytest.approx(math.sin(math.pi / 4)) and pe[12].item() == pytest.approx(
        0.0, abs=1e-6
    )


def test_window_offsets_centre_first():
    off = window_offsets(3, 4.0)
    assert off.shape == (9, 2) and off[0].tolist() == [0.0, 0.0]
    assert sorted(map(tuple, off.tolist())) == sorted(
        (du, dv) for du in (-4.0, 0.0, 4.0) for dv in (-4.0, 0.0, 4.0)
    )


@pytest.mark.parametrize("keys", ["window", "point"])
def test_attention_shapes_and_gradients(keys):
    c, b, n, h, w = 8, 2, 30, 16, 24
    block = EdgeSpatialAttention(c, FusionConfig(keys=keys, num_heads=2, window_size=3, window_stride_px=2.0))
    f_int = torch.randn(b, n, c, requires_grad=True)
    f_ext = torch.randn(b, c, h, w, requires_grad=True)
    region = torch.rand(b, h, w) > 0.3
    pixels = torch.rand(b, n, 2) * torch.tensor([w - 1.0, h - 1.0])
    out = block(f_int, ExternalFeatures(f_ext, region), pixels)
    assert out.shape == (b, n, c) and torch.isfinite(out).all()
    out.square().sum().backward()
    assert f_int.grad.abs().sum() > 0 and f_ext.grad.abs().sum() > 0
    assert all(p.grad is not None for p in block.parameters())


def test_window_keys_per_distinct_pixel_equal_per_token_projection():
    """The per-pixel K/V shortcut gives the keys, values and output of projecting every window token
    (F_ext + F_d at its nearest pixel), gradients included; windows overlap and leave the image."""
    torch.manual_seed(0)
    c, b, n, h, w = 8, 2, 40, 10, 14
    cfg = FusionConfig(keys="window", num_heads=2, window_size=3, window_stride_px=2.0)
    block = EdgeSpatialAttention(c, cfg)
    f_ext = torch.randn(b, c, h, w, requires_grad=True)
    edge = edge_distance_map(torch.rand(b, h, w) > 0.3)
    pix = torch.rand(b, n, 2) * torch.tensor([w + 2.0, h + 2.0]) - 1.0  # some windows off the image
    win = pix.unsqueeze(2) + block.offsets
    ids = block.window_pixels(pix, h, w)
    batch = torch.arange(b).view(b, 1, 1) * (h * w)
    assert torch.equal(ids, batch + nearest_pixel_index(win, h, w))
    assert torch.equal(ids[..., 0] - batch[..., 0], nearest_pixel_index(pix, h, w))  # own pixel first
    distinct, inverse = torch.unique(ids.reshape(-1), return_inverse=True)
    key, value = block.window_key_value(f_ext, edge.reshape(-1)[distinct], distinct, inverse.view(ids.shape))
    tokens = gather_pixels(f_ext, win) + block.edge_encoder(gather_pixels(edge, win)[..., 0])
    kv = block.norm_kv(tokens)
    assert key.shape == value.shape == (b, n, 9, c)
    assert torch.allclose(key, block.k(kv), atol=1e-6) and torch.allclose(value, block.v(kv), atol=1e-6)
    query = torch.randn(b, n, c)
    fast, slow = block.attend_kv(query, key, value), block.attend(query, tokens)
    assert torch.allclose(fast, slow, atol=1e-6)
    (g_fast,) = torch.autograd.grad(fast.square().sum(), f_ext)
    (g_slow,) = torch.autograd.grad(slow.square().sum(), f_ext)
    assert torch.allclose(g_fast, g_slow, atol=1e-5)


def test_sum_fusion_adds_the_external_feature_at_the_pixel():
    f_int = torch.zeros(1, 1, 2)
    f_ext = torch.arange(2 * 3 * 4.0).reshape(1, 2, 3, 4)
    region = torch.zeros(1, 3, 4, dtype=torch.bool)  # the sum never looks at the region
    out = SumFusion()(f_int, ExternalFeatures(f_ext, region), torch.tensor([[[2.0, 1.0]]]))
    assert out[0, 0].tolist() == [6.0, 18.0]


def test_edge_encoder_per_distinct_value_equals_direct_mlp():
    enc = EdgeDistanceEncoder(8, 10, 2)
    d = torch.tensor([[0.1, 0.2, 0.1], [0.0, 0.2, 0.3]])
    direct = enc.mlp(edge_positional_encoding(d, 10))
    assert torch.allclose(enc(d), direct, atol=1e-6) and enc(d).shape == (2, 3, 8)


def test_pack_and_scatter_rows():
    mask = torch.tensor([[True, False, True, False], [False, False, False, True]])
    index, valid = pack_rows(mask)
    assert index[:, :1].tolist() == [[0], [3]] and index[0].tolist() == [0, 2]
    assert valid.tolist() == [[True, True], [True, False]]
    base = torch.zeros(2, 4, 1)
    out = scatter_rows(base, index, valid, torch.ones(2, 2, 1))
    assert out[..., 0].tolist() == [[1, 0, 1, 0], [0, 0, 0, 1]]
    assert torch.equal(gather_rows(out, index)[..., 0], torch.tensor([[1.0, 1.0], [1.0, 0.0]]))


def test_attention_block_is_scaled_dot_product_attention_by_definition():
    """attend_kv's weighting is softmax(q·kᵀ / √d) v per head over each point's K tokens: checked
    against torch's own scaled_dot_product_attention with one query per (point, head)."""
    import torch.nn.functional as F

    torch.manual_seed(3)
    c, heads, b, n, k = 32, 4, 2, 7, 9
    block = EdgeSpatialAttention(c, FusionConfig(num_heads=heads)).eval()
    query, key, value = torch.randn(b, n, c), torch.randn(b, n, k, c), torch.randn(b, n, k, c)
    with torch.no_grad():
        out = block.attend_kv(query, key, value)
        d = c // heads
        q = block.q(block.norm_q(query)).view(b * n, 1, heads, d).transpose(1, 2)  # (BN, h, 1, d)
        kk = key.reshape(b * n, k, heads, d).transpose(1, 2)  # (BN, h, K, d)
        vv = value.reshape(b * n, k, heads, d).transpose(1, 2)
        att = F.scaled_dot_product_attention(q, kk, vv).transpose(1, 2).reshape(b, n, c)
        x = query + block.out(att)
        want = x + block.mlp(block.norm_out(x))
    assert torch.allclose(out, want, atol=1e-5)
