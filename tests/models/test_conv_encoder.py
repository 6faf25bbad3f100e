"""The convolutional image encoder (``image.kind: conv``): the ViT's outputs and checkpoint handling."""

from __future__ import annotations

import pytest
import torch
from model_fixtures import batch_inputs

from edgegrasp.errors import ConfigError, InputError
from edgegrasp.models.build import build_model, create_model
from edgegrasp.models.checkpoint import load_checkpoint, save_checkpoint
from edgegrasp.models.config import ImageEncoderConfig
from edgegrasp.models.conv_encoder import ConvEncoder
from edgegrasp.models.image_checkpoint import (
    IMAGE_CHECKPOINT_FORMAT,
    VIT_CHECKPOINT_FORMAT,
    encoder_kind,
    read_image_checkpoint,
    save_image_checkpoint,
)
from edgegrasp.models.image_encoder import Dinov2Encoder, build_image_encoder
from edgegrasp.models.registry import model_config

PLANE = "input.image_channels=rgb_geometry_plane"
CONV = "image.kind=conv"


def _encoders(name: str):
    vit_cfg, conv_cfg = model_config(name, [PLANE]), model_config(name, [PLANE, CONV])
    args = dict(token_stride=vit_cfg.external.strides[-1], in_channels=vit_cfg.input.num_image_channels)
    return vit_cfg, build_image_encoder(vit_cfg.image, **args), build_image_encoder(conv_cfg.image, **args)


@pytest.mark.parametrize("name", ["edgegrasp_tiny", "edgegrasp_small"])
def test_conv_outputs_have_the_vit_shapes(name):
    cfg, vit, conv = _encoders(name)
    assert isinstance(vit, Dinov2Encoder) and isinstance(conv, ConvEncoder)
    image = torch.randn(2, cfg.input.num_image_channels, cfg.input.image_height, cfg.input.image_width)
    a, b = vit(image), conv(image)
    assert [t.shape for t in b.intermediates] == [t.shape for t in a.intermediates]
    assert b.last.shape == a.last.shape and b.stride == a.stride == 16
    strip = [{k: v for k, v in f.items() if k != "module"} for f in vit.feature_info]
    assert [{k: v for k, v in f.items() if k != "module"} for f in conv.feature_info] == strip
    # the last stage's projection is the last map, as the ViT's last layer is its last intermediate
    last_stage = len(cfg.image.conv_widths)
    for k, t in zip(cfg.image.intermediate_layers, b.intermediates):
        if k == last_stage:
            assert torch.equal(t, b.last)


def test_parameter_counts_are_comparable():
    for name, low, high in (("edgegrasp_small", 0.9, 1.0), ("edgegrasp_tiny", 0.9, 1.1)):
        _, vit, conv = _encoders(name)
        count = [sum(p.numel() for p in m.parameters()) for m in (vit, conv)]
        assert low <= count[1] / count[0] <= high, (name, count)


def test_config_errors_are_named():
    with pytest.raises(ConfigError, match="image.kind must be one of"):
        ImageEncoderConfig(kind="cnn")
    with pytest.raises(InputError, match="image.kind"):  # the override parser checks the Literal first
        model_config("edgegrasp_tiny", ["image.kind=cnn"])
    with pytest.raises(ConfigError, match="reaches stride 8, not the token stride"):
        model_config("edgegrasp_tiny", [CONV, "image.conv_widths=[8,16,32]", "image.conv_blocks=[0,1,1]"])
    with pytest.raises(ConfigError, match="conv stages"):
        model_config("edgegrasp_tiny", [CONV, "image.intermediate_layers=[1,2,5]"])
    with pytest.raises(ConfigError, match="one count per stage"):
        model_config("edgegrasp_tiny", [CONV, "image.conv_blocks=[1,1,1]"])
    with pytest.raises(ConfigError, match="image.conv_blocks"):
        model_config("edgegrasp_tiny", [CONV, "image.conv_blocks=[0,1,1,-1]"])
    # the ViT's own constraints do not bind the conv encoder
    model_config("edgegrasp_tiny", [CONV, "image.num_layers=1", "image.hidden_size=30", "image.num_heads=4"])


def test_full_model_with_conv_encoder_round_trips(frame, tmp_path):
    model = create_model("edgegrasp_tiny", [CONV, "fusion.keys=point"]).eval()
    assert isinstance(model.image_encoder, ConvEncoder)
    assert any(k.startswith("image_encoder.stages.") for k in model.state_dict())
    inputs = batch_inputs(model.cfg, [frame])
    with torch.no_grad():
        seeds, grasps = model(inputs)
    loaded, _ = load_checkpoint(save_checkpoint(tmp_path / "m.pt", model))
    assert isinstance(loaded.image_encoder, ConvEncoder) and loaded.cfg.image.kind == "conv"
    with torch.no_grad():
        seeds2, grasps2 = loaded(inputs)
    assert torch.equal(seeds.graspness, seeds2.graspness) and torch.equal(grasps.scores, grasps2.scores)


def _save_encoder(model, path):
    cfg = model.cfg
    return save_image_checkpoint(
        path, cfg.image, cfg.input, model.image_encoder.checkpoint_state(), model.graspable_head.state_dict(),
        {"channels": cfg.graspable.channels, "num_blocks": cfg.graspable.num_blocks},
    )


def test_conv_checkpoint_loads_frozen_and_kinds_do_not_mix(tmp_path):
    conv_src = build_model(model_config("edgegrasp_tiny", [PLANE, CONV]))
    vit_src = build_model(model_config("edgegrasp_tiny", [PLANE]))
    conv_file = _save_encoder(conv_src, tmp_path / "conv.pt")
    vit_file = _save_encoder(vit_src, tmp_path / "vit.pt")
    conv_payload, vit_payload = read_image_checkpoint(conv_file), read_image_checkpoint(vit_file)
    assert conv_payload["format"] == IMAGE_CHECKPOINT_FORMAT and encoder_kind(conv_payload) == "conv"
    assert "conv" in conv_payload and "vit" not in conv_payload
    # a ViT file is written as before (format 1, no image.kind) and reads as a ViT
    assert vit_payload["format"] == VIT_CHECKPOINT_FORMAT and "kind" not in vit_payload["image"]
    assert encoder_kind(vit_payload) == "vit"

    frozen = build_model(model_config("edgegrasp_tiny", [PLANE, CONV, f"image.pretrained={conv_file}"]))
    assert frozen.cfg.image.frozen and not any(p.requires_grad for p in frozen.image_encoder.parameters())
    for k, v in conv_src.image_encoder.state_dict().items():
        assert torch.equal(frozen.image_encoder.state_dict()[k], v)
    frozen.train()
    assert not frozen.image_encoder.training  # a frozen encoder stays in inference mode
    x = torch.randn(1, 8, 64, 112)
    assert not frozen.image_encoder(x).last.requires_grad

    with pytest.raises(InputError, match="image.kind: config vit, file conv"):
        build_model(model_config("edgegrasp_tiny", [PLANE, f"image.pretrained={conv_file}"]))
    with pytest.raises(InputError, match="image.kind: config conv, file vit"):
        build_model(model_config("edgegrasp_tiny", [PLANE, CONV, f"image.pretrained={vit_file}"]))
    widths = r"image.conv_widths: config \[8, 16, 32, 48\], file \[8, 16, 32, 40\]"
    with pytest.raises(InputError, match=widths):
        build_model(model_config("edgegrasp_tiny", [PLANE, CONV, "image.conv_widths=[8,16,32,48]",
                                                    f"image.pretrained={conv_file}"]))
    with pytest.raises(InputError, match="input.image_channels"):
        build_model(model_config("edgegrasp_tiny", [CONV, f"image.pretrained={conv_file}"]))
    with pytest.raises(InputError, match="not a DINOv2 name"):
        build_model(model_config("edgegrasp_tiny", [CONV, "image.pretrained=facebook/dinov2-small"]))
