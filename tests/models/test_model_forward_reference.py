"""The model's numbers do not move: every tiny variant against the fixed-seed reference recorded before the
refactor of issue 10 (``forward_reference.py``), and the shipped checkpoint's grasps on the real frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from forward_reference import (
    REAL_FRAME_GRASPS_PATH,
    REFERENCE_PATH,
    case_key,
    case_names,
    compute_case,
    shipped_real_frame_grasps,
)

RTOL, ATOL = 1e-5, 1e-6
"""Outputs and losses: float32 rounding of a reordered sum, nothing more."""
GRAD_RTOL = 1e-4
"""Gradient norms: the backward pass accumulates in an order autograd chooses."""


@pytest.fixture(scope="module")
def reference() -> dict:
    return torch.load(REFERENCE_PATH, weights_only=True)


def _cases():
    return [pytest.param(v, t, id=case_key(v, t)) for v, t in case_names()]


@pytest.mark.parametrize(("variant", "teacher"), _cases())
def test_forward_backward_equal_to_reference(reference, variant, teacher):
    expected = reference[case_key(variant, teacher)]
    actual = compute_case(variant, reference, teacher)
    assert sorted(actual) == sorted(expected), "recorded outputs differ in which tensors exist"
    assert actual["grad_names"] == expected["grad_names"], "parameters that get a gradient changed"
    for key, want in expected.items():
        if key == "grad_names":
            continue
        got = actual[key]
        if key == "grad_norms":
            torch.testing.assert_close(got, want, rtol=GRAD_RTOL, atol=ATOL, msg=f"{key}")
        elif want.is_floating_point():
            torch.testing.assert_close(got, want, rtol=RTOL, atol=ATOL, msg=lambda m, k=key: f"{k}: {m}")
        else:
            assert torch.equal(got, want), f"{key} differs from the reference"


def test_reference_exercises_the_branches(reference):
    """The reference is only as good as what it covers: seeds exist, Ĝ straddles S1 and S2."""
    edge = reference["edgegrasp"]
    g = edge["seeds.point_graspable"]
    assert edge["seeds.seed_valid"].any(dim=1).all()
    assert 0.3 < float((g > 0.1).float().mean()) < 0.98  # graspable region with holes and edges
    assert 0.05 < float((g > 0.98).float().mean()) < 0.7  # an interior, and points outside it
    assert (edge["grad_norms"] > 0).all()


def test_shipped_checkpoint_real_frame_grasps_bit_identical(realsense_example):
    from edgegrasp.predictor import default_checkpoint_path

    if not default_checkpoint_path().is_file() or not REAL_FRAME_GRASPS_PATH.is_file():
        pytest.skip("the shipped checkpoint or its recorded real-frame grasps are not present")
    actual = shipped_real_frame_grasps(realsense_example)
    np.testing.assert_array_equal(actual, np.load(REAL_FRAME_GRASPS_PATH))
