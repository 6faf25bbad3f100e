"""The training task: seeds → matching → the views for stage 2 → grasps → losses (code anchors rule 5).

``GraspTask`` is an ``nn.Module`` around the model so that one ``DistributedDataParallel`` wrapper sees
the whole training step; the model itself never sees a label.
"""

from __future__ import annotations

import torch
from torch import nn

from edgegrasp.models.edgegrasp import EdgeGrasp
from edgegrasp.train.config import TrainConfig, ViewChoice
from edgegrasp.train.losses import (
    graspable_map_loss,
    graspness_loss,
    objectness_loss,
    score_loss,
    total_loss,
    view_loss,
    width_loss,
)
from edgegrasp.train.matching import labels_at_views, match_seeds, score_labels
from edgegrasp.train.samples import TrainBatch

NORM_EPS = 1e-8
"""Added to (max − min) when min-max normalising predicted view scores for sampling."""
DIAGNOSTICS = ("seeds_valid",)
"""Names of the diagnostics :meth:`GraspTask.forward` returns beside the losses (``with_diagnostics``):
``seeds_valid`` = seeds per frame that have a grasp label (mean over the batch). Logged as ``train/<name>``
like the loss terms, but not losses: nothing is backpropagated through them."""


def choose_views(
    view_logits: torch.Tensor,
    view_labels: torch.Tensor,
    mode: ViewChoice,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """The view each seed is grouped along in training.

    Args:
        view_logits: (B, M, V) predicted view scores.
        view_labels: (B, M, V) view-graspness labels.
        mode: ``sample`` — multinomial over the detached predictions min-max normalised per seed
            (GSNet); ``label`` — argmax of the label; ``predicted`` — argmax of the prediction.
        generator: random generator for ``sample``.
    Returns:
        (B, M) int64 view indices.
    """
    if mode == "label":
        return view_labels.argmax(dim=-1)
    if mode == "predicted":
        return view_logits.argmax(dim=-1)
    s = view_logits.detach().float()
    lo, hi = s.min(dim=-1, keepdim=True).values, s.max(dim=-1, keepdim=True).values
    weights = (s - lo) / (hi - lo + NORM_EPS) + NORM_EPS  # (B, M, V), never all zero
    b, m, v = weights.shape
    return torch.multinomial(weights.reshape(b * m, v), 1, generator=generator).reshape(b, m)


class GraspTask(nn.Module):
    """One training step's forward: the losses ``{"loss": total, <term>: value, ...}`` (unweighted terms)
    and, with ``with_diagnostics=True``, a second dict of detached diagnostics (:data:`DIAGNOSTICS`).

    Args:
        model: the network.
        cfg: training config (loss weights, labels, view choice).
    """

    def __init__(self, model: EdgeGrasp, cfg: TrainConfig) -> None:
        super().__init__()
        self.model = model
        self.cfg = cfg
        self.teacher_masks = False
        """Use the ground-truth object mask as the interior (Ĝ > S1) and graspable (Ĝ > S2) sets."""

    def forward(
        self, batch: TrainBatch, generator: torch.Generator | None = None, with_diagnostics: bool = False
    ) -> dict[str, torch.Tensor] | tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """The losses of ``batch``; ``(losses, diagnostics)`` when ``with_diagnostics``.

        Both are plain dicts of tensors (a tuple of them under ``DistributedDataParallel``, which finds
        the loss tensors in it); ``generator`` drives the ``sample`` view choice.
        """
        cfg, model = self.cfg, self.model
        heads = model.cfg.heads
        batch = batch.to(batch.inputs.points.device)  # grasp labels to tensors (no-op when already)
        teacher = region = None
        if self.teacher_masks:  # points and region from one ground truth: the objects (points, pixels)
            teacher = batch.objectness > 0  # (B, N)
            region = batch.graspable_mask[:, 0] > 0.5  # (B, H, W), the object mask at the network size
        seeds = model.forward_seeds(
            batch.inputs, interior_mask=teacher, graspable_mask=teacher, graspable_region=region
        )
        match = match_seeds(
            seeds.seed_xyz, batch.grasp_labels, model.view_rotations, heads.grid.num_angles, cfg.labels
        )
        valid = seeds.seed_valid & match.has_label
        views = choose_views(seeds.view_logits, match.view_graspness, cfg.loop.view_choice, generator)
        grasps = model.forward_grasps(seeds, views)
        friction, widths = labels_at_views(match, batch.grasp_labels, views, heads.grid.num_depths)
        scores = score_labels(friction, widths, valid, cfg.labels, heads.grid.max_width)
        beta = cfg.loss.smooth_l1_beta
        terms = {
            "objectness": objectness_loss(seeds.objectness_logits, batch.objectness),
            "graspness": graspness_loss(seeds.graspness, batch.graspness, batch.objectness, beta),
            "view": view_loss(seeds.view_logits, match.view_graspness, valid, beta),
            "score": score_loss(grasps.scores, scores, valid, beta),
            "width": width_loss(grasps.widths, widths, scores, valid, heads.width_scale, beta),
        }
        if seeds.graspable_logits is not None:
            terms["graspable_map"] = graspable_map_loss(seeds.graspable_logits, batch.graspable_mask)
        losses = {"loss": total_loss(terms, cfg.loss), **terms}
        if not with_diagnostics:
            return losses
        return losses, {"seeds_valid": valid.float().sum(dim=1).mean().detach()}
