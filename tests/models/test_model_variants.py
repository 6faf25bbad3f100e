"""Every registered variant (tiny size): shapes through every stage, gradients, and the edge cases."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_fixtures import batch_inputs, box_frame

from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.models.build import create_model
from edgegrasp.models.decode import decode_grasps
from edgegrasp.models.point_features import OnesPointFeatures, RGBCNNPointFeatures, RGBPointFeatures
from edgegrasp.models.registry import VARIANTS

TINY = [f"{v}_tiny" for v in VARIANTS]


def _object_points(inputs, frame) -> torch.Tensor:
    """(B, N) bool: the points on the box (from the pixel each point came from)."""
    h, w = inputs.image_size
    u = ((inputs.pixels[..., 0] + 0.5) * frame.shape[1] / w - 0.5).round().long()
    v = ((inputs.pixels[..., 1] + 0.5) * frame.shape[0] / h - 0.5).round().long()
    return torch.from_numpy(frame.label)[v, u] > 0


@pytest.mark.parametrize("name", TINY)
def test_shapes_through_every_stage(name, frame):
    model = create_model(name)
    cfg = model.cfg
    inputs = batch_inputs(cfg, [frame, box_frame(seed=1)])
    b, n, m = 2, cfg.input.num_points, cfg.heads.num_seeds
    h, w = inputs.image_size
    seeds = model.forward_seeds(inputs)
    if cfg.image_branch == "dinov2":
        assert seeds.graspable_logits.shape == (b, 1, h, w) and seeds.point_graspable.shape == (b, n)
        assert ((seeds.point_graspable >= 0) & (seeds.point_graspable <= 1)).all()
    else:
        assert seeds.graspable_logits is None and seeds.point_graspable is None
    assert seeds.objectness_logits.shape == (b, 2, n) and seeds.graspness.shape == (b, n)
    assert seeds.seed_indices.shape == seeds.seed_valid.shape == (b, m)
    assert seeds.seed_xyz.shape == (b, m, 3) and seeds.seed_features.shape == (b, cfg.feature_channels, m)
    assert seeds.view_logits.shape == (b, m, 300)
    grasps = model.forward_grasps(seeds, model.predicted_views(seeds))
    assert grasps.scores.shape == grasps.widths.shape == (b, m, 12, 4)
    assert grasps.rotations.shape == (b, m, 3, 3)
    for t in (seeds.graspness, seeds.view_logits, grasps.scores, grasps.widths):
        assert torch.isfinite(t).all()
    sets = decode_grasps(seeds, grasps, cfg.heads)
    assert len(sets) == b and all(isinstance(s, GraspSet) for s in sets)
    assert [len(s) for s in sets] == seeds.seed_valid.sum(1).tolist()


@pytest.mark.parametrize("name", TINY)
def test_every_trainable_parameter_gets_a_gradient(name, frame):
    model = create_model(name).train()
    inputs = batch_inputs(model.cfg, [frame])
    seeds = model.forward_seeds(inputs, interior_mask=_object_points(inputs, frame))
    grasps = model.forward_grasps(seeds, model.predicted_views(seeds))
    loss = (
        seeds.objectness_logits.square().mean()
        + seeds.graspness.square().mean()
        + seeds.view_logits.square().mean()
        + grasps.scores.square().mean()
        + grasps.widths.square().mean()
    )
    if seeds.graspable_logits is not None:
        loss = loss + seeds.graspable_logits.square().mean()
    loss.backward()
    trainable = [(k, p) for k, p in model.named_parameters() if p.requires_grad]
    assert trainable
    missing = [k for k, p in trainable if p.grad is None or not torch.isfinite(p.grad).all()]
    zero = [k for k, p in trainable if p.grad is not None and p.grad.abs().sum() == 0]
    assert not missing, f"no gradient: {missing[:5]}"
    assert not zero, f"zero gradient: {zero[:5]}"


def test_fewer_candidates_than_seeds(frame):
    model = create_model("edgegrasp_tiny", ["heads.num_seeds=1500"]).eval()  # M > N = 1024 points
    inputs = batch_inputs(model.cfg, [frame])
    with torch.no_grad():
        seeds, grasps = model(inputs)
    assert seeds.seed_indices.shape == (1, 1500)
    assert seeds.seed_valid.sum() <= 1024
    chosen = seeds.seed_indices[seeds.seed_valid]
    assert len(torch.unique(chosen)) == len(chosen)
    assert len(decode_grasps(seeds, grasps, model.cfg.heads)[0]) == int(seeds.seed_valid.sum())


@pytest.mark.parametrize("name", ["gsnet_tiny", "edgegrasp_tiny"])
def test_frame_without_any_object(name):
    model = create_model(name).eval()
    inputs = batch_inputs(model.cfg, [box_frame(with_object=False)])
    with torch.no_grad():
        seeds, grasps = model(inputs)
    assert torch.isfinite(grasps.scores).all()
    # no candidate at all (nothing passes an unreachable graspness threshold): empty grasp sets, fixed shapes
    strict = create_model(name, ["heads.graspness_threshold=1.0e9"]).eval()
    strict.load_state_dict(model.state_dict())
    with torch.no_grad():
        seeds, grasps = strict(inputs)
    assert not seeds.seed_valid.any() and grasps.scores.shape == (1, model.cfg.heads.num_seeds, 12, 4)
    assert len(decode_grasps(seeds, grasps, model.cfg.heads)[0]) == 0


@pytest.mark.parametrize("name", ["edgegrasp_tiny", "edgegrasp_no_esea_tiny"])
def test_empty_interior_set(name, frame):
    model = create_model(name).eval()
    inputs = batch_inputs(model.cfg, [frame, box_frame(seed=3)])
    with torch.no_grad():
        seeds = model.forward_seeds(inputs)
    assert (seeds.point_graspable <= model.cfg.graspable.interior_threshold).all()  # untrained: all Ĝ ≤ S1
    nothing = torch.zeros(2, model.cfg.input.num_points, dtype=torch.bool)
    with torch.no_grad():
        seeds = model.forward_seeds(inputs, interior_mask=nothing)
        f_int = model.point_encoder(inputs.points, model.point_features(inputs), nothing)
        grasps = model.forward_grasps(seeds, model.predicted_views(seeds))
    assert torch.count_nonzero(f_int) == 0
    assert torch.isfinite(grasps.scores).all() and torch.isfinite(seeds.view_logits).all()


def test_prepared_inputs_keep_points_on_their_pixels(frame):
    model = create_model("edgegrasp_tiny")
    inputs = batch_inputs(model.cfg, [frame])
    on_box = _object_points(inputs, frame)[0].numpy()
    z = inputs.points[0, :, 2].numpy()
    assert np.allclose(z[on_box], 0.55, atol=1e-6) and np.allclose(z[~on_box], 0.60, atol=1e-6)
    assert inputs.image.shape == (1, 3, model.cfg.input.image_height, model.cfg.input.image_width)


@pytest.mark.parametrize("name", TINY)
def test_point_features_are_an_injected_module(name, frame):
    """``point.input_features`` picks a module at build time; the network never switches on the name."""
    model = create_model(name)
    kind = model.cfg.point.input_features
    expected = {"ones": OnesPointFeatures, "rgb": RGBPointFeatures, "rgb_cnn": RGBCNNPointFeatures}[kind]
    assert type(model.point_features) is expected and not hasattr(model, "image_cnn")
    inputs = batch_inputs(model.cfg, [frame])
    feats = model.point_features(inputs)
    assert feats.shape == (1, model.cfg.input.num_points, model.point_features.out_channels)
    if kind == "rgb":
        assert torch.equal(feats, inputs.colors)


def test_checkpoints_with_the_old_image_cnn_keys_still_load():
    model = create_model("gsnet_resnet_tiny")
    old = {
        k.replace("point_features.cnn.", "image_cnn.", 1): v for k, v in model.state_dict().items()
    }
    assert any(k.startswith("image_cnn.") for k in old)
    assert not any(k.startswith("point_features") for k in old)
    fresh = create_model("gsnet_resnet_tiny")
    fresh.load_state_dict(old, strict=True)
    assert all(torch.equal(v, model.state_dict()[k]) for k, v in fresh.state_dict().items())


def test_teacher_region_replaces_the_predicted_region_for_d_edge_only(frame):
    """``graspable_region`` is where ESEA measures d_edge; the sum ignores it; the predicted region is the
    default (so passing it changes nothing)."""
    torch.manual_seed(0)
    inputs = batch_inputs(create_model("edgegrasp_tiny").cfg, [frame])
    teacher = _object_points(inputs, frame)
    label = torch.from_numpy(frame.label > 0)[None, None].float()
    region = torch.nn.functional.interpolate(label, size=inputs.image_size, mode="nearest")[:, 0] > 0.5
    for name, uses_region in (("edgegrasp_tiny", True), ("edgegrasp_no_esea_tiny", False)):
        torch.manual_seed(0)
        model = create_model(name).eval()
        with torch.no_grad():
            base = model.forward_seeds(inputs, interior_mask=teacher, graspable_mask=teacher)
            predicted = torch.sigmoid(base.graspable_logits[:, 0]) > model.cfg.graspable.graspable_threshold
            same = model.forward_seeds(inputs, teacher, teacher, graspable_region=predicted)
            gt = model.forward_seeds(inputs, teacher, teacher, graspable_region=region)
        assert torch.equal(same.graspness, base.graspness)
        assert torch.equal(gt.graspness, base.graspness) != uses_region, name
