"""Loss terms, one function each (paper Eq. 7 + objectness + graspable map; reference D.5).

All regression terms are smooth-L1 (paper IV.E). Means run over the entries that carry a label, and
a term with no such entry is 0 (with a gradient path, so DDP sees every parameter used).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from edgegrasp.train.config import LossConfig


def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``values`` where ``mask`` (broadcast) is True; 0 · sum when nothing is selected."""
    mask = mask.expand_as(values)
    count = mask.sum().to(values.dtype)
    # torch.where, not values * mask: a non-finite value outside the mask must not leak in (inf · 0 = NaN)
    return torch.where(mask, values, torch.zeros_like(values)).sum() / count.clamp(min=1.0)


def objectness_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of (B, 2, N) logits against (B, N) int64 labels (0 background, 1 object)."""
    return F.cross_entropy(logits, labels)


def graspness_loss(
    pred: torch.Tensor, label: torch.Tensor, objectness: torch.Tensor, beta: float
) -> torch.Tensor:
    """L_graspness: smooth-L1 of (B, N) point graspness on object points only (GSNet)."""
    return masked_mean(F.smooth_l1_loss(pred, label, reduction="none", beta=beta), objectness > 0)


def view_loss(pred: torch.Tensor, label: torch.Tensor, valid: torch.Tensor, beta: float) -> torch.Tensor:
    """L_view: smooth-L1 of (B, M, V) view scores against view graspness, over valid seeds."""
    return masked_mean(F.smooth_l1_loss(pred, label, reduction="none", beta=beta), valid[..., None])


def score_loss(pred: torch.Tensor, label: torch.Tensor, valid: torch.Tensor, beta: float) -> torch.Tensor:
    """L_pos: smooth-L1 of (B, M, A, D) grasp scores over all bins of the chosen view, valid seeds."""
    return masked_mean(F.smooth_l1_loss(pred, label, reduction="none", beta=beta), valid[..., None, None])


def width_loss(
    pred: torch.Tensor,
    label_m: torch.Tensor,
    score_label: torch.Tensor,
    valid: torch.Tensor,
    width_scale: float,
    beta: float,
) -> torch.Tensor:
    """L_width: smooth-L1 of (B, M, A, D) width predictions against width_scale × label (metres), where
    the score label is positive (GSNet)."""
    mask = (score_label > 0) & valid[..., None, None]
    return masked_mean(F.smooth_l1_loss(pred, label_m * width_scale, reduction="none", beta=beta), mask)


def graspable_map_loss(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of the (B, 1, H, W) Ĝ logits against the graspable-object mask."""
    return F.binary_cross_entropy_with_logits(logits, mask)


def total_loss(terms: dict[str, torch.Tensor], cfg: LossConfig) -> torch.Tensor:
    """Σ weight · term over the terms present (weights from :class:`LossConfig`, by name)."""
    return sum(getattr(cfg, name) * value for name, value in terms.items())
