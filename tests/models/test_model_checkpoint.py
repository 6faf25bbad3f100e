"""Checkpoint save → load gives identical outputs; DINOv2 ``from_pretrained`` from a local directory."""

from __future__ import annotations

import pytest
import torch
from model_fixtures import batch_inputs

from edgegrasp.errors import InputError
from edgegrasp.models.build import create_model
from edgegrasp.models.checkpoint import load_checkpoint, read_checkpoint, save_checkpoint
from edgegrasp.models.image_encoder import Dinov2Encoder, dinov2_config
from edgegrasp.models.registry import model_config


@pytest.mark.parametrize("name", ["edgegrasp_tiny", "gsnet_resnet_tiny"])
def test_checkpoint_round_trip_gives_identical_outputs(name, frame, tmp_path):
    model = create_model(name, ["fusion.keys=point"] if name.startswith("edgegrasp") else None)
    # move BatchNorm running statistics away from their defaults so that they must travel too
    model.train()
    with torch.no_grad():
        model.forward_seeds(batch_inputs(model.cfg, [frame], seed=5))
    model.eval()
    inputs = batch_inputs(model.cfg, [frame])
    with torch.no_grad():
        seeds, grasps = model(inputs)
    path = save_checkpoint(tmp_path / "m.pt", model, extra={"epoch": 3})
    loaded, payload = load_checkpoint(path)
    assert payload["epoch"] == 3 and loaded.cfg == model.cfg and not loaded.training
    with torch.no_grad():
        seeds2, grasps2 = loaded(inputs)
    assert torch.equal(seeds.seed_indices, seeds2.seed_indices)
    for a, b in [
        (seeds.graspness, seeds2.graspness),
        (seeds.view_logits, seeds2.view_logits),
        (grasps.scores, grasps2.scores),
        (grasps.widths, grasps2.widths),
    ]:
        assert torch.equal(a, b)


def test_checkpoint_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        read_checkpoint(tmp_path / "missing.pt")
    torch.save({"weights": 1}, tmp_path / "other.pt")
    with pytest.raises(InputError, match="not an edgegrasp checkpoint"):
        read_checkpoint(tmp_path / "other.pt")
    with pytest.raises(InputError, match="reserved"):
        save_checkpoint(tmp_path / "x.pt", create_model("gsnet_tiny"), extra={"state_dict": {}})


def test_from_pretrained_local_directory_round_trip(tmp_path):
    from transformers import Dinov2Model

    cfg = model_config("edgegrasp_tiny").image
    reference = Dinov2Model(dinov2_config(cfg)).eval()
    reference.save_pretrained(tmp_path / "dinov2")
    cfg_pre = model_config(
        "edgegrasp_tiny", [f"image.pretrained={tmp_path / 'dinov2'}", "image.freeze=true"]
    ).image
    encoder = Dinov2Encoder(cfg_pre, token_stride=16).train()
    assert not any(p.requires_grad for p in encoder.parameters())  # frozen as in the paper
    assert not encoder.vit.training  # a frozen backbone stays in inference mode
    image = torch.randn(1, 3, 64, 112)
    feats = encoder(image)
    assert feats.last.shape == (1, cfg.hidden_size, 4, 7) and len(feats.intermediates) == 3
    x = torch.nn.functional.interpolate(
        image, size=(56, 98), mode="bilinear", align_corners=False, antialias=True
    )
    with torch.no_grad():
        ref = reference(pixel_values=x).last_hidden_state[:, 1:].transpose(1, 2).reshape(1, -1, 4, 7)
    assert torch.allclose(feats.last, ref, atol=1e-6)
    wrong = model_config(
        "edgegrasp_tiny",
        [f"image.pretrained={tmp_path / 'dinov2'}", "image.hidden_size=64", "image.num_heads=2"],
    ).image
    with pytest.raises(InputError, match="architecture differs"):
        Dinov2Encoder(wrong, token_stride=16)
