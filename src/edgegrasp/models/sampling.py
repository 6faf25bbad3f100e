"""Sampling and neighbour search in pure torch (with a scipy KD-tree fast path on the CPU).

* :func:`farthest_point_sample` — GSNet's seed sampling (reference D.3), robust to fewer candidates
  than seeds and to none at all; float64 elementwise distances with lowest-index ties, so its picks are
  the same on every CPU (and those of :func:`farthest_point_sample_reference`, every point every pick).
* :func:`knn` — k nearest neighbours within each batch element.
* :func:`sample_pixels` — bilinear look-up of an image-shaped feature map at sub-pixel positions.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from edgegrasp.errors import InputError

KNN_CHUNK = 4096
"""Query rows per ``torch.cdist`` block in the pure-torch k-NN (bounds memory to chunk × refs)."""
FPS_SAME_POSITION_M2 = (0.5e-3) ** 2
"""Squared distance, m², below which an FPS pick is taken to repeat a chosen position (0.5 mm)."""
BATCH_SEPARATION_M = 1.0e4
"""Offset, metres, that puts batch elements far apart in one KD-tree (scenes are < 10 m across)."""


def _check_fps_inputs(xyz: torch.Tensor, candidates: torch.Tensor, num_samples: int) -> None:
    """Raise :class:`InputError` unless ``xyz`` is (B, N, 3), ``candidates`` (B, N) bool, M ≥ 0."""
    if xyz.ndim != 3 or xyz.shape[2] != 3:
        raise InputError(f"farthest_point_sample: xyz must be (B, N, 3), got {tuple(xyz.shape)}")
    if candidates.shape != xyz.shape[:2] or candidates.dtype != torch.bool:
        raise InputError(
            f"farthest_point_sample: candidates must be a (B, N) = {tuple(xyz.shape[:2])} bool tensor, got "
            f"{tuple(candidates.shape)} {candidates.dtype}"
        )
    if num_samples < 0:
        raise InputError(f"farthest_point_sample: num_samples must be ≥ 0, got {num_samples}")


def _squared_distances(points: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """(B, W, 3) float64 points, (B, 1, 3) float64 pick → (B, W) float64 squared distances.

    Written as three elementwise squares added in a fixed order (no matmul, no reduction kernel), so
    every CPU rounds every element the same way: the differences of float32 coordinates and their
    squares are exact in float64, and the two additions are IEEE-rounded in one order. This is what
    makes the picks the same on every machine (a BLAS ``baddbmm`` rounds by its kernel's blocking,
    which differs between AVX2 and AVX-512 and flipped a near-tie on another CPU).
    """
    d = points - p
    d = d * d
    return (d[..., 0] + d[..., 1]) + d[..., 2]


def farthest_point_sample(
    xyz: torch.Tensor, candidates: torch.Tensor, num_samples: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Farthest point sampling of ``num_samples`` points among the candidates of each batch element.

    Starts from the first candidate (as the CUDA op GSNet uses) and then repeatedly takes the candidate
    farthest from all points taken so far. When the candidates run out (fewer distinct candidate
    positions than ``num_samples``, or none), the remaining slots repeat an already chosen point (or
    point 0) and are marked invalid, so shapes stay fixed.

    The picks are the same on every CPU (and equal to :func:`farthest_point_sample_reference`'s, which
    works over all N points): distances are float64 and elementwise (:func:`_squared_distances`), and
    ties go to the lowest point index (the candidates are kept in ascending order, and ``torch.max``
    returns the first maximum). Only the candidates are kept in the running minimum (padded to the
    batch's largest count with point 0 at −1, which never wins over a candidate and is the reference's
    pick for a row without any).

    Args:
        xyz: (B, N, 3) float positions, metres.
        candidates: (B, N) bool, which points may be chosen.
        num_samples: M.
    Returns:
        indices: (B, M) int64 indices into N.
        valid: (B, M) bool; True for each distinct candidate position chosen (positions closer than
            sqrt(:data:`FPS_SAME_POSITION_M2`) to a chosen one count as the same).
    Raises:
        InputError: shapes or dtypes other than these.
    """
    _check_fps_inputs(xyz, candidates, num_samples)
    if xyz.device.type == "cpu":
        return _farthest_point_sample_numpy(xyz, candidates, num_samples)
    return _farthest_point_sample_torch(xyz, candidates, num_samples)


def _farthest_point_sample_numpy(
    xyz: torch.Tensor, candidates: torch.Tensor, num_samples: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`farthest_point_sample` on the CPU: the same picks, bit for bit, in a numpy loop.

    FPS is a loop of M dependent picks over a few thousand candidates, so its cost is the per-operation
    overhead, which numpy's in-place ufuncs keep about 3x below torch's (26 → 9 ms for the shared
    frame's 1024 seeds). The arithmetic is :func:`_squared_distances`' (float64, the three squares added
    in one order) and ``np.argmax`` takes the first maximum, as ``torch.max`` does.
    """
    b, n, _ = xyz.shape
    indices = np.zeros((b, num_samples), np.int64)
    valid = np.zeros((b, num_samples), bool)
    points = xyz.detach().numpy().astype(np.float64)
    chosen = candidates.numpy()
    for row in range(b):
        order = np.flatnonzero(chosen[row])  # ascending: ties go to the lowest point index
        if order.size == 0 or num_samples == 0:
            continue  # point 0, invalid: the reference's picks for a row without candidates
        x, y, z = (np.ascontiguousarray(points[row, order, k]) for k in range(3))
        dist = np.full(order.size, np.inf)
        d, e = np.empty_like(dist), np.empty_like(dist)
        far = np.zeros(num_samples, np.int64)
        picked = np.zeros(num_samples)
        for i in range(num_samples):  # inherent to FPS: each pick depends on the previous ones
            j = int(np.argmax(dist))
            far[i], picked[i] = j, dist[j]
            np.subtract(x, x[j], out=d)
            np.multiply(d, d, out=d)
            np.subtract(y, y[j], out=e)
            np.multiply(e, e, out=e)
            np.add(d, e, out=d)
            np.subtract(z, z[j], out=e)
            np.multiply(e, e, out=e)
            np.add(d, e, out=d)
            np.minimum(dist, d, out=dist)
        indices[row] = order[far]
        valid[row] = picked > FPS_SAME_POSITION_M2
    return torch.from_numpy(indices), torch.from_numpy(valid)


def _farthest_point_sample_torch(
    xyz: torch.Tensor, candidates: torch.Tensor, num_samples: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`farthest_point_sample` in torch ops, for tensors on an accelerator (the same picks)."""
    b, n, _ = xyz.shape
    device = xyz.device
    counts = candidates.sum(dim=1)
    width = max(int(counts.max()), 1) if b and n else max(n, 1)
    if n == 0:
        return (torch.zeros(b, num_samples, dtype=torch.long, device=device),
                torch.zeros(b, num_samples, dtype=torch.bool, device=device))
    # (B, W) candidate indices in ascending order, then point 0 as padding
    slot = torch.arange(width, device=device)
    is_candidate = slot < counts.unsqueeze(1)  # (B, W)
    order = torch.sort((~candidates).to(torch.uint8), dim=1, stable=True).indices[:, :width]
    order = torch.where(is_candidate, order, torch.zeros_like(order))
    rows = torch.arange(b, device=device)
    pts = xyz.detach().double()[rows[:, None], order]  # (B, W, 3)
    dist = torch.where(
        is_candidate,
        torch.full((b, width), float("inf"), dtype=torch.float64, device=device),
        torch.full((b, width), -1.0, dtype=torch.float64, device=device),
    )
    far = torch.zeros(num_samples, b, dtype=torch.long, device=device)  # (M, B): one contiguous row a pick
    picked = torch.zeros(num_samples, b, dtype=torch.float64, device=device)
    for i in range(num_samples):  # inherent to FPS: each pick depends on the previous ones
        torch.max(dist, dim=1, out=(picked[i], far[i]))  # (B,) slots among the candidates
        p = pts[rows, far[i]].unsqueeze(1)  # (B, 1, 3)
        torch.minimum(dist, _squared_distances(pts, p), out=dist)
    indices = torch.gather(order, 1, far.T)
    return indices, picked.T > FPS_SAME_POSITION_M2


def farthest_point_sample_reference(
    xyz: torch.Tensor, candidates: torch.Tensor, num_samples: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Farthest point sampling over all N points per pick, the textbook form: the definition that
    :func:`farthest_point_sample` reproduces bit for bit (the reference of its tests and benchmark).

    Same arguments, returns and distances (:func:`_squared_distances`) as :func:`farthest_point_sample`;
    non-candidates sit at −1 in the running minimum, which never changes its maximum.
    """
    _check_fps_inputs(xyz, candidates, num_samples)
    b, n, _ = xyz.shape
    device = xyz.device
    x = xyz.detach().double()
    dist = torch.where(
        candidates,
        torch.full((b, n), float("inf"), dtype=torch.float64, device=device),
        torch.full((b, n), -1.0, dtype=torch.float64, device=device),
    )
    indices = torch.zeros(b, num_samples, dtype=torch.long, device=device)
    picked = torch.zeros(b, num_samples, dtype=torch.float64, device=device)
    rows = torch.arange(b, device=device)
    for i in range(num_samples):
        far_dist, far = dist.max(dim=1)  # (B,), (B,): the first maximum
        indices[:, i] = far
        picked[:, i] = far_dist
        torch.minimum(dist, _squared_distances(x, x[rows, far].unsqueeze(1)), out=dist)
    return indices, picked > FPS_SAME_POSITION_M2


def _knn_scipy(
    query: torch.Tensor, ref: torch.Tensor, k: int, query_batch: torch.Tensor, ref_batch: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    from scipy.spatial import cKDTree  # exact KD-tree: ~50x faster than brute force on a CPU

    q = query.detach().double().numpy().copy()
    r = ref.detach().double().numpy().copy()
    q[:, 0] += query_batch.numpy() * BATCH_SEPARATION_M
    r[:, 0] += ref_batch.numpy() * BATCH_SEPARATION_M
    dist, idx = cKDTree(r).query(q, k=k)
    dist, idx = np.asarray(dist).reshape(len(q), k), np.asarray(idx).reshape(len(q), k)
    missing = (idx >= len(r)) | (dist > BATCH_SEPARATION_M / 2)
    dist[missing] = np.inf
    idx[missing] = 0
    return torch.from_numpy(dist).float(), torch.from_numpy(idx).long()


def knn_torch(
    query: torch.Tensor, ref: torch.Tensor, k: int, query_batch: torch.Tensor, ref_batch: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pure-torch reference of :func:`knn` (blocked ``cdist``); used off the CPU and in parity tests."""
    dist = torch.full((len(query), k), float("inf"), device=query.device)
    idx = torch.zeros(len(query), k, dtype=torch.long, device=query.device)
    for b in torch.unique(query_batch).tolist():  # one block per batch element (B is small)
        q_rows = torch.nonzero(query_batch == b).squeeze(1)
        r_rows = torch.nonzero(ref_batch == b).squeeze(1)
        if len(r_rows) == 0:
            continue
        kk = min(k, len(r_rows))
        for start in range(0, len(q_rows), KNN_CHUNK):
            rows = q_rows[start : start + KNN_CHUNK]
            d = torch.cdist(
                query[rows].float(),
                ref[r_rows].float(),  # (chunk, R_b); exact, no matmul trick
                compute_mode="donot_use_mm_for_euclid_dist",
            )
            top_d, top_i = d.topk(kk, dim=1, largest=False)
            dist[rows, :kk] = top_d
            idx[rows, :kk] = r_rows[top_i]
    return dist, idx


def knn(
    query: torch.Tensor, ref: torch.Tensor, k: int, query_batch: torch.Tensor, ref_batch: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """k nearest reference points of each query point, within the same batch element.

    Args:
        query: (Q, 3) float positions, metres.
        ref: (R, 3) float positions, metres.
        k: neighbours per query.
        query_batch: (Q,) int64 batch element of each query.
        ref_batch: (R,) int64 batch element of each reference point.
    Returns:
        dist: (Q, k) float32 Euclidean distances, metres, ascending; ``inf`` where the batch element has
            fewer than k reference points.
        idx: (Q, k) int64 indices into ``ref`` (0 where ``dist`` is ``inf``).
    No gradient flows through the search; gather features with ``idx`` to keep one.
    """
    if query.device.type == "cpu":
        return _knn_scipy(query, ref, k, query_batch, ref_batch)
    return knn_torch(query, ref, k, query_batch, ref_batch)


def pixels_to_grid(pixels: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Pixel coordinates ``(u, v)`` (pixel centres at integers) → ``grid_sample`` coordinates in [−1, 1]."""
    scale = pixels.new_tensor([2.0 / width, 2.0 / height])
    return (pixels + 0.5) * scale - 1.0


def sample_pixels(
    features: torch.Tensor,
    pixels: torch.Tensor,
    image_size: tuple[int, int] | None = None,
    mode: str = "bilinear",
) -> torch.Tensor:
    """Look up a feature map at sub-pixel positions of the network image.

    Args:
        features: (B, C, h, w) map covering the whole network image (any stride).
        pixels: (B, ..., 2) float ``(u, v)`` = (column, row) in network-image pixels.
        image_size: (H, W) of the network image; ``None`` when the map is at full resolution.
        mode: ``bilinear`` or ``nearest``.
    Returns:
        (B, ..., C) features; positions outside the image take the border value.
    """
    b, c, h, w = features.shape
    height, width = image_size or (h, w)
    lead = pixels.shape[1:-1]
    grid = pixels_to_grid(pixels.reshape(b, -1, 1, 2).to(features.dtype), height, width)  # (B, P, 1, 2)
    out = F.grid_sample(features, grid, mode=mode, padding_mode="border", align_corners=False)  # (B, C, P, 1)
    return out[..., 0].transpose(1, 2).reshape(b, *lead, c)


def nearest_pixel_index(pixels: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """(..., 2) float ``(u, v)`` → (...) int64 row-major index ``v · width + u`` of the nearest pixel,
    clamped to the image."""
    u = pixels[..., 0].round().clamp(0, width - 1).long()
    v = pixels[..., 1].round().clamp(0, height - 1).long()
    return v * width + u


def gather_pixels(features: torch.Tensor, pixels: torch.Tensor) -> torch.Tensor:
    """Nearest-pixel look-up of a full-resolution map (a plain gather: cheaper than ``grid_sample``,
    forward and backward, when many positions are read).

    Args:
        features: (B, C, H, W) map at the network image resolution.
        pixels: (B, ..., 2) float ``(u, v)``; rounded to the nearest pixel and clamped to the image.
    Returns:
        (B, ..., C) features.
    """
    b, c, h, w = features.shape
    lead = pixels.shape[1:-1]
    flat = nearest_pixel_index(pixels, h, w).reshape(b, 1, -1)  # (B, 1, P)
    out = torch.gather(features.reshape(b, c, h * w), 2, flat.expand(b, c, flat.shape[2]))  # (B, C, P)
    return out.transpose(1, 2).reshape(b, *lead, c)
