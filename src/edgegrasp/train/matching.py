"""Training-time label assignment (GSNet's ``process_grasp_labels`` / ``match_grasp_view_and_label``,
reference B.3, C.2, C.3), done by the training task between the model's two stages.

1. Each seed takes the labels of its nearest posed label point (1-NN over the frame's objects).
2. Labels live in each object's own (view, angle) grid; they are re-indexed into the camera's grid.
   For camera view v at angle 0, the gripper frame in object coordinates is M = R_objᵀ · R_cam(v, 0);
   its approach picks the nearest object view (1-NN on the sphere, as GSNet), and the angle φ of its
   closing axis around that view gives the in-plane shift: camera angle bin a ↦ object bin
   round(φ/step + s·a) mod A, with s = det(R_obj) = ±1 (−1 after a mirror augmentation). GSNet keeps
   the angle bin unchanged; this shift makes the re-indexed grasp the same physical grasp up to the
   lattice resolution (``tests/train/test_train_matching.py``).
3. View-graspness labels come re-indexed the same way; score labels follow GSNet:
   s = log(μ_max/μ) / (log(μ_max/μ_min) + ε) over the batch's positive entries, 0 elsewhere and for
   label widths above the grid's ``max_width``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from edgegrasp.models.sampling import knn
from edgegrasp.train.config import LabelConfig
from edgegrasp.train.samples import TorchGraspLabels, unpack_depth_bits


@dataclass(frozen=True)
class ViewReindex:
    """Object label indices for every camera (view, angle).

    Attributes:
        view: (K, V) int64 object view of each camera view, per object.
        angle: (K, V, A) int64 object angle bin of each camera (view, angle bin), per object.
    """

    view: torch.Tensor
    angle: torch.Tensor


def reindex_views(rotations: torch.Tensor, view_rotations: torch.Tensor, num_angles: int) -> ViewReindex:
    """Camera → object label grid for objects with rotations ``rotations``.

    Args:
        rotations: (K, 3, 3) object → camera rotations (det ±1).
        view_rotations: (V, 3, 3) gripper frames of the template views at angle 0 (approach = −view).
        num_angles: A; angle bin a ↦ a·π/A.
    """
    r = rotations.float()
    m = torch.einsum("kji,vjl->kvil", r, view_rotations)  # (K, V, 3, 3) = Rᵀ · R_cam(v, 0)
    approach = m[..., :, 0]  # (K, V, 3) in object coordinates
    template_approach = view_rotations[:, :, 0]  # (V, 3)
    view = (approach @ template_approach.T).argmax(dim=-1)  # (K, V) nearest object view
    canonical = view_rotations[view]  # (K, V, 3, 3)
    closing = m[..., :, 1]
    phi = torch.atan2((closing * canonical[..., :, 2]).sum(-1), (closing * canonical[..., :, 1]).sum(-1))
    sign = torch.sign(torch.linalg.det(r)).view(-1, 1, 1)  # (K, 1, 1)
    step = math.pi / num_angles
    a = torch.arange(num_angles, device=r.device, dtype=r.dtype)
    angle = torch.round(phi.unsqueeze(-1) / step + sign * a).long() % num_angles  # (K, V, A)
    return ViewReindex(view=view, angle=angle)


@dataclass(frozen=True)
class SeedMatch:
    """Each seed's label point and its labels in the camera grid.

    Attributes:
        label_index: (B, M) int64 index of the matched label point in its frame's label set.
        has_label: (B, M) bool; False when the frame has no labels or the match is too far.
        view_graspness: (B, M, V) float32 view-graspness label per camera view.
        object_view: (B, M, V) int64 object view of each camera view for the matched point's object.
        object_angle: (B, M, V, A) int64 object angle bin of each camera (view, angle).
    """

    label_index: torch.Tensor
    has_label: torch.Tensor
    view_graspness: torch.Tensor
    object_view: torch.Tensor
    object_angle: torch.Tensor


def match_seeds(
    seed_xyz: torch.Tensor,
    labels: Sequence[TorchGraspLabels],
    view_rotations: torch.Tensor,
    num_angles: int,
    cfg: LabelConfig,
) -> SeedMatch:
    """Assign every seed its nearest label point (reference C.2).

    Args:
        seed_xyz: (B, M, 3) seeds, metres, camera frame.
        labels: per frame, its grasp labels (camera frame).
        view_rotations: (V, 3, 3) template gripper frames at angle 0.
        num_angles: A.
        cfg: label settings (optional distance cut-off).
    """
    b, m, _ = seed_xyz.shape
    v = view_rotations.shape[0]
    device = seed_xyz.device
    index = torch.zeros(b, m, dtype=torch.long, device=device)
    has = torch.zeros(b, m, dtype=torch.bool, device=device)
    vg = torch.zeros(b, m, v, device=device)
    over = torch.zeros(b, m, v, dtype=torch.long, device=device)
    oang = torch.zeros(b, m, v, num_angles, dtype=torch.long, device=device)
    zeros_m = torch.zeros(m, dtype=torch.long, device=device)
    for i, lab in enumerate(labels):  # frames have different label counts
        if len(lab.points) == 0:
            continue
        dist, nn = knn(
            seed_xyz[i].detach(),
            lab.points,
            1,
            zeros_m,
            torch.zeros(len(lab.points), dtype=torch.long, device=device),
        )
        nn = nn[:, 0].to(device)
        ok = torch.isfinite(dist[:, 0]).to(device)
        if cfg.match_max_distance is not None:
            ok &= dist[:, 0].to(device) <= cfg.match_max_distance
        reindex = reindex_views(lab.rotations, view_rotations, num_angles)
        obj = lab.object_index[nn]
        index[i], has[i] = nn, ok
        over[i], oang[i] = reindex.view[obj], reindex.angle[obj]
        vg[i] = lab.view_graspness[nn.unsqueeze(1), over[i]].float() * ok.unsqueeze(1)
    return SeedMatch(index, has, vg, over, oang)


def labels_at_views(
    match: SeedMatch, labels: Sequence[TorchGraspLabels], views: torch.Tensor, num_depths: int | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Friction and width labels of each seed's chosen camera view, in camera (angle, depth) bins.

    Args:
        match: from :func:`match_seeds`.
        labels: the same label sets.
        views: (B, M) int64 chosen camera view per seed.
        num_depths: D; None = that of the labels (then at least one frame must have labels).
    Returns:
        friction: (B, M, A, D) float32 μ (0 = no grasp or a scene collision).
        widths: (B, M, A, D) float32 metres.
    """
    _, m = views.shape
    a = match.object_angle.shape[-1]
    rows = torch.arange(m, device=views.device)
    if num_depths is None:
        shapes = [o.friction.shape[-1] for lab in labels for o in lab.objects]
        if not shapes:
            raise ValueError("labels_at_views: no frame has labels; give num_depths")
        num_depths = shapes[0]
    d = num_depths
    friction, widths = [], []
    for i, lab in enumerate(labels):
        mu = torch.zeros(m, a, d, device=views.device)
        w = torch.zeros(m, a, d, device=views.device)
        ov = match.object_view[i, rows, views[i]]  # (M,)
        oa = match.object_angle[i, rows, views[i]]  # (M, A)
        p = match.label_index[i]
        obj = lab.object_index[p] if len(lab.points) else p
        for k, arrays in enumerate(lab.objects):  # each object's labels are separate tensors
            sel = torch.nonzero(obj == k)[:, 0]
            if len(sel) == 0:
                continue
            local, sv, sa = (p[sel] - lab.first_point[k])[:, None], ov[sel, None], oa[sel]
            gathered = arrays.friction[local, sv, sa].float()  # (S, A, D)
            if arrays.collision_bits is not None:
                gathered = gathered * ~unpack_depth_bits(arrays.collision_bits[local, sv, sa], d)
            mu[sel] = gathered
            w[sel] = arrays.widths[local, sv, sa].float()
        keep = match.has_label[i].view(m, 1, 1)
        friction.append(mu * keep)
        widths.append(w * keep)
    return torch.stack(friction), torch.stack(widths)


def score_labels(
    friction: torch.Tensor, widths: torch.Tensor, valid: torch.Tensor, cfg: LabelConfig, max_width: float
) -> torch.Tensor:
    """GSNet's grasp score label (reference C.3).

    Args:
        friction: (B, M, A, D) μ of the chosen views (0 = no grasp).
        widths: (B, M, A, D) label widths, metres.
        valid: (B, M) bool seeds that count.
        cfg: ``score_log_eps``.
        max_width: label grasps wider than this score 0, metres: the heads' ``grid.max_width``.
    Returns:
        (B, M, A, D) float32 in [0, 1]: 1 for the batch's best μ, 0 for its worst and for non-grasps.
    """
    good = (friction > 0) & (widths <= max_width) & valid[..., None, None]
    if not good.any():
        return torch.zeros_like(friction)
    mu = friction[good]
    u_max, u_min = mu.max(), mu.min()
    safe = torch.where(good, friction, u_max)
    scores = torch.log(u_max / safe) / (torch.log(u_max / u_min) + cfg.score_log_eps)
    return torch.where(good, scores, torch.zeros_like(scores))
