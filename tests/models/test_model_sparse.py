"""spconv on the CPU: forward and gradients against dense conv3d; voxelisation; the sparse UNet."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from edgegrasp.models import spconv_backend
from edgegrasp.models.build import create_model
from edgegrasp.models.config import PointEncoderConfig
from edgegrasp.models.point_encoder import PointEncoder, SparseResUNet14, scatter_mean, voxelize
from edgegrasp.models.spconv_backend import NULL_STREAM, current_stream_or_null, install, spconv

GRID = 16
"""Side of the test volume; with ~1,500 occupied cells the CPU wheel's own gather/scatter kernels were
wrong on 2 threads, so this size catches a regression of the fix in ``spconv_backend``."""
THREADS = 2


@pytest.fixture(autouse=True)
def _two_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(THREADS)
    install()  # these tests drive spconv directly, not through the builder
    yield
    torch.set_num_threads(before)


def _sparse_grid(seed: int = 0, channels: int = 8):
    """Random occupied cells of a GRID³ volume, spconv coords [batch, i, j, k] and leaf features."""
    g = torch.Generator().manual_seed(seed)
    cells = torch.unique(torch.randint(0, GRID, (2000, 3), generator=g), dim=0)
    coords = torch.cat([torch.zeros(len(cells), 1, dtype=torch.long), cells], dim=1).int()
    feats = torch.randn(len(cells), channels, generator=g).requires_grad_(True)
    return cells, coords, feats


def _scatter(cells, feats):
    """Sparse features → dense (1, C, GRID, GRID, GRID) volume (zeros elsewhere), differentiable."""
    vol = torch.zeros(GRID, GRID, GRID, feats.shape[1]).index_put(
        (cells[:, 0], cells[:, 1], cells[:, 2]), feats
    )
    return vol.permute(3, 0, 1, 2)[None]


@pytest.mark.skipif(torch.cuda.is_available(), reason="the null stream is the CPU-only torch's")
def test_null_stream_on_cpu():
    assert current_stream_or_null() == NULL_STREAM


@pytest.mark.gpu
def test_current_stream_with_cuda():
    if not torch.cuda.is_available():
        pytest.skip("needs CUDA")
    assert current_stream_or_null() == torch.cuda.current_stream().cuda_stream


def test_install_is_idempotent_and_the_builder_installs():
    import spconv.pytorch.ops as spconv_ops

    install()
    install()
    assert spconv_backend.installed()
    wrapped = spconv_ops.SpconvOps
    assert isinstance(wrapped, spconv_backend._TorchGatherScatterOps)
    assert not isinstance(wrapped._ops, spconv_backend._TorchGatherScatterOps)  # wrapped once
    create_model("gsnet_tiny")
    assert spconv_ops.SpconvOps is wrapped and spconv_backend.installed()


def test_submanifold_conv_matches_dense_conv3d_forward_and_grad():
    cells, coords, feats = _sparse_grid()
    conv = spconv.SubMConv3d(8, 6, 3, bias=False, indice_key="t")
    weight = conv.weight.detach().clone()  # spconv layout (out, k, k, k, in)
    out = conv(spconv.SparseConvTensor(feats, coords, [GRID] * 3, 1)).features
    g_out = torch.randn_like(out)
    (out * g_out).sum().backward()
    feats_d = feats.detach().clone().requires_grad_(True)
    w_d = weight.permute(0, 4, 1, 2, 3).clone().requires_grad_(True)  # (out, in, k, k, k)
    dense = F.conv3d(_scatter(cells, feats_d), w_d, padding=1)[0]  # (6, D, H, W)
    dense_at = dense[:, cells[:, 0], cells[:, 1], cells[:, 2]].T  # submanifold: outputs at input sites
    assert torch.allclose(out, dense_at, atol=1e-4)
    (dense_at * g_out).sum().backward()
    assert torch.allclose(feats.grad, feats_d.grad, atol=1e-4)
    assert torch.allclose(conv.weight.grad, w_d.grad.permute(0, 2, 3, 4, 1), atol=1e-4)


def test_strided_sparse_conv_matches_dense_conv3d():
    cells, coords, feats = _sparse_grid(seed=3)
    conv = spconv.SparseConv3d(8, 4, 2, stride=2, bias=False, indice_key="d")
    sp = conv(spconv.SparseConvTensor(feats, coords, [GRID] * 3, 1))
    g = torch.randn_like(sp.features)
    (sp.features * g).sum().backward()
    feats_d = feats.detach().clone().requires_grad_(True)
    w_d = conv.weight.detach().permute(0, 4, 1, 2, 3).clone().requires_grad_(True)
    dense = F.conv3d(_scatter(cells, feats_d), w_d, stride=2)[0]
    idx = sp.indices[:, 1:].long()
    dense_at = dense[:, idx[:, 0], idx[:, 1], idx[:, 2]].T
    assert torch.allclose(sp.features, dense_at, atol=1e-4)
    (dense_at * g).sum().backward()
    assert torch.allclose(feats.grad, feats_d.grad, atol=1e-4)
    assert torch.allclose(conv.weight.grad, w_d.grad.permute(0, 2, 3, 4, 1), atol=1e-4)


def test_voxelize_inverse_index_and_centres():
    xyz = torch.tensor([[0.0011, 0.0, 0.5], [0.0049, 0.004, 0.501], [0.0061, 0.0, 0.5], [0.0011, 0.0, 0.5]])
    batch = torch.tensor([0, 0, 0, 1])
    vox = voxelize(xyz, batch, 0.005, 2)
    assert len(vox.coords) == 3  # points 0, 1 share a cell; point 3 is in another batch element
    p2v = vox.point_to_voxel
    assert p2v[0] == p2v[1] and p2v[0] != p2v[2] and p2v[3] != p2v[0]
    assert vox.coords[p2v[3], 0] == 1 and vox.coords[p2v[0], 0] == 0
    assert torch.allclose(vox.centres[p2v[0]], torch.tensor([0.0025, 0.0025, 0.5025]), atol=1e-6)
    assert all(s % 16 == 0 for s in vox.spatial_shape)
    assert torch.allclose(
        scatter_mean(torch.tensor([[1.0], [3.0], [5.0], [7.0]]), p2v, 3)[p2v[0]], torch.tensor([2.0])
    )


def test_unet_keeps_voxels_and_propagates_to_points():
    g = torch.Generator().manual_seed(0)
    xyz = torch.rand(2, 400, 3, generator=g) * 0.1 + torch.tensor([0.0, 0.0, 0.5])
    cfg = PointEncoderConfig(init_dim=4, planes=(4, 4, 8, 8, 8, 8, 8, 8), conv0_kernel=3)
    enc = PointEncoder(cfg, 3, 6)
    mask = torch.zeros(2, 400, dtype=torch.bool)
    mask[0, :200] = True  # batch element 1 voxelises nothing
    out = enc(xyz, torch.ones(2, 400, 3), mask)
    assert out.shape == (2, 400, 6) and torch.isfinite(out).all()
    assert torch.count_nonzero(out[1]) == 0
    assert torch.count_nonzero(out[0, 200:]) > 0  # non-voxelised points get their neighbours' features
    assert isinstance(enc.unet, SparseResUNet14) and enc.feature_info[0]["num_chs"] == 6


def test_importing_the_backend_patches_nothing():
    """The fixes are an explicit install(), not an import side effect (checked in a fresh interpreter)."""
    import subprocess
    import sys

    code = (
        "from edgegrasp.models import spconv_backend as b; before = b.installed(); b.install(); "
        "print(before, b.installed())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "True"]
