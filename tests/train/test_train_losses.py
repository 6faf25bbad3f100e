"""Masked loss means by hand, and their robustness to non-finite values outside the mask."""

from __future__ import annotations

import torch

from edgegrasp.train.losses import masked_mean


def test_masked_mean_by_hand():
    values = torch.tensor([1.0, 2.0, 3.0, 4.0])
    mask = torch.tensor([True, False, True, False])
    assert masked_mean(values, mask).item() == 2.0
    assert masked_mean(values, torch.zeros(4, dtype=torch.bool)).item() == 0.0


def test_non_finite_values_outside_the_mask_do_not_leak_in():
    values = torch.tensor([1.0, float("-inf"), 3.0, float("nan")], requires_grad=True)
    mask = torch.tensor([True, False, True, False])
    out = masked_mean(values, mask)
    assert out.item() == 2.0
    out.backward()
    assert torch.equal(values.grad, torch.tensor([0.5, 0.0, 0.5, 0.0]))


def test_task_returns_diagnostics_apart_from_the_losses(box_dataset):
    from edgegrasp.models import build_model
    from edgegrasp.train.config import load_train_config
    from edgegrasp.train.dataset import GraspNetTrainDataset
    from edgegrasp.train.loop import NOT_LOSS_TAGS
    from edgegrasp.train.samples import collate_samples
    from edgegrasp.train.task import DIAGNOSTICS, GraspTask

    cfg = load_train_config("tiny", ["augment.enabled=false"])
    batch = collate_samples([GraspNetTrainDataset(box_dataset, cfg, "train", augment=False)[0]])
    task = GraspTask(build_model(cfg.model), cfg)
    losses = task(batch, generator=torch.Generator().manual_seed(0))
    again, diagnostics = task(batch, generator=torch.Generator().manual_seed(0), with_diagnostics=True)
    assert set(diagnostics) == set(DIAGNOSTICS) == {"seeds_valid"} and not set(losses) & set(diagnostics)
    assert all(torch.equal(losses[k], again[k]) for k in losses) and losses.keys() == again.keys()
    assert not diagnostics["seeds_valid"].requires_grad
    assert "train/seeds_valid" in NOT_LOSS_TAGS and "train/loss" not in NOT_LOSS_TAGS


def test_teacher_forcing_gives_points_and_region_from_one_ground_truth(box_dataset, monkeypatch):
    """Under teacher masks the fused points and ESEA's region (whose edge d_edge measures) are both the
    object ground truth, not one the ground truth and the other the predicted Ĝ."""
    from edgegrasp.models import build_model
    from edgegrasp.train.config import load_train_config
    from edgegrasp.train.dataset import GraspNetTrainDataset
    from edgegrasp.train.samples import collate_samples
    from edgegrasp.train.task import GraspTask

    cfg = load_train_config("tiny", ["augment.enabled=false"])
    batch = collate_samples([GraspNetTrainDataset(box_dataset, cfg, "train", augment=False)[0]])
    model = build_model(cfg.model)
    seen = {}
    forward_seeds = model.forward_seeds

    def spy(inputs, **kw):
        seen.update(kw)
        return forward_seeds(inputs, **kw)

    monkeypatch.setattr(model, "forward_seeds", spy)
    task = GraspTask(model, cfg)
    task.teacher_masks = True
    task(batch, generator=torch.Generator().manual_seed(0))
    assert torch.equal(seen["graspable_mask"], batch.objectness > 0)
    assert torch.equal(seen["graspable_region"], batch.graspable_mask[:, 0] > 0.5)
    assert seen["graspable_region"].any() and not seen["graspable_region"].all()
    task.teacher_masks = False
    task(batch, generator=torch.Generator().manual_seed(0))
    assert seen["graspable_mask"] is None and seen["graspable_region"] is None
