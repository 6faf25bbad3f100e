"""The model's numbers do not move: every tiny variant against its fixed-seed reference
(``forward_reference.py``), and the shipped checkpoint's grasps on the real frame, compared by criteria
that hold on any CPU (``reference_mismatches``, ``grasp_mismatches``) and still catch a one-weight change
(the perturbation tests below)."""

from __future__ import annotations

import forward_reference
import numpy as np
import pytest
import torch
from forward_reference import (
    REAL_FRAME_GRASPS_PATH,
    REFERENCE_PATH,
    case_key,
    case_names,
    compute_case,
    grasp_mismatches,
    reference_mismatches,
    reference_model,
    shipped_real_frame_grasps,
)

PERTURBATION = 1e-3
"""What the guard tests add to one weight (the weights are ~±0.1–0.5): far below a training step's
change, far above rounding."""


@pytest.fixture(scope="module")
def reference() -> dict:
    return torch.load(REFERENCE_PATH, weights_only=True)


def _cases():
    return [pytest.param(v, t, id=case_key(v, t)) for v, t in case_names()]


@pytest.mark.parametrize(("variant", "teacher"), _cases())
def test_forward_backward_equal_to_reference(reference, variant, teacher):
    expected = reference[case_key(variant, teacher)]
    actual = compute_case(variant, reference, teacher)
    assert reference_mismatches(actual, expected) == []


def _gradients(variant: str, reference: dict) -> dict[str, torch.Tensor]:
    model = reference_model(variant)
    forward_reference.training_outputs(model, reference, teacher=False)
    return {n: p.grad.detach().clone() for n, p in model.named_parameters() if p.grad is not None}


def _perturbed_model(variant: str, name, how: str, grads: dict | None = None):
    def build(v: str):
        model = reference_model(v)
        params = dict(model.named_parameters())
        with torch.no_grad():
            if how == "one_weight":  # the element the loss depends on most (some see no voxel at all)
                params[name].view(-1)[int(grads[name].abs().argmax())] += PERTURBATION
            else:  # "swap": two layers of the same shape exchange their weights (a reordering)
                a, b = name
                tmp = params[a].clone()
                params[a].copy_(params[b])
                params[b].copy_(tmp)
        return model

    return build


def _same_shape_pair(model) -> tuple[str, str]:
    by_shape: dict[tuple, str] = {}
    for name, p in model.named_parameters():
        if p.dim() >= 2:
            if tuple(p.shape) in by_shape:
                return by_shape[tuple(p.shape)], name
            by_shape[tuple(p.shape)] = name
    raise AssertionError("no two weight matrices of the same shape")


@pytest.mark.parametrize("variant", ["edgegrasp", "gsnet"])
def test_guard_catches_one_changed_weight_and_a_swap(reference, variant, monkeypatch):
    """The tolerances do not hide a real change: +1e-3 on one element (the one with the largest loss
    gradient) of the first, a middle and the last weight tensor, or two same-shape layers swapped: each
    fails the comparison."""
    expected = reference[case_key(variant, False)]
    grads = _gradients(variant, reference)
    names = [n for n, p in reference_model(variant).named_parameters() if p.dim() >= 2 and n in grads]
    picks = [names[0], names[len(names) // 2], names[-1]]
    for name in picks:
        build = _perturbed_model(variant, name, "one_weight", grads)
        monkeypatch.setattr(forward_reference, "reference_model", build)
        actual = compute_case(variant, reference, False)
        assert reference_mismatches(actual, expected), f"+{PERTURBATION} on {name} went unnoticed"
    pair = _same_shape_pair(reference_model(variant))
    monkeypatch.setattr(forward_reference, "reference_model", _perturbed_model(variant, pair, "swap"))
    assert reference_mismatches(compute_case(variant, reference, False), expected), f"swap {pair} unnoticed"


def test_guard_passes_the_unchanged_model_at_other_thread_counts(reference):
    """The other half of the guard: the same model at 2 threads (another summation order) passes."""
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        actual = compute_case("edgegrasp", reference, False)
    finally:
        torch.set_num_threads(before)
    assert reference_mismatches(actual, reference["edgegrasp"]) == []


def test_reference_exercises_the_branches(reference):
    """The reference is only as good as what it covers: seeds exist, Ĝ straddles S1 and S2."""
    edge = reference["edgegrasp"]
    g = edge["seeds.point_graspable"]
    assert edge["seeds.seed_valid"].any(dim=1).all()
    assert 0.3 < float((g > 0.1).float().mean()) < 0.98  # graspable region with holes and edges
    assert 0.05 < float((g > 0.98).float().mean()) < 0.7  # an interior, and points outside it
    assert (edge["grad_norms"] > 0).all()


def test_grasp_matching_by_pose_bites():
    """The real-frame criterion on hand-made grasps: a 0.5 mm shift passes, 2 mm or 2° fails, a swap at
    the top-k boundary passes."""
    rng = np.random.default_rng(0)
    k = 10
    g = np.zeros((k, 17))
    g[:, 0] = np.linspace(0.9, 0.5, k)
    g[:, 1], g[:, 2], g[:, 3] = 0.05, 0.02, 0.02
    g[:, 4:13] = np.eye(3).reshape(-1)
    g[:, 13:16] = rng.uniform(-0.2, 0.2, (k, 3))
    assert grasp_mismatches(g.copy(), g) == []
    shifted = g.copy()
    shifted[:, 13] += 0.5e-3
    assert grasp_mismatches(shifted, g) == []
    far = g.copy()
    far[3, 13] += 2e-3
    assert len(grasp_mismatches(far, g)) == 1
    turned = g.copy()
    c, s = np.cos(np.radians(2)), np.sin(np.radians(2))
    turned[2, 4:13] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).reshape(-1)
    assert len(grasp_mismatches(turned, g)) == 1
    swapped = g.copy()
    swapped[-1, 13:16] += 0.1  # the last (lowest-score) grasp replaced by another one of that score
    assert grasp_mismatches(swapped, g) == []


def test_shipped_checkpoint_real_frame_grasps_match_by_pose(realsense_example):
    from edgegrasp.predict.checkpoint import default_checkpoint_path

    if not default_checkpoint_path().is_file() or not REAL_FRAME_GRASPS_PATH.is_file():
        pytest.skip("the shipped checkpoint or its recorded real-frame grasps are not present")
    actual = shipped_real_frame_grasps(realsense_example)
    assert grasp_mismatches(actual, np.load(REAL_FRAME_GRASPS_PATH)) == []
