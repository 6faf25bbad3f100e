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
