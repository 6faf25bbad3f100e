"""Our DINOv2 ViT (``models/vit.py``) is ``transformers.Dinov2Model``: same state dict, same numbers.

Every comparison loads the ``transformers`` model's state dict (weights perturbed away from their
structured initial values, so that a swapped LayerNorm or layer scale cannot hide) into ours and runs
both on the same image. ``transformers`` attends through ``sdpa`` by default, as ours does, so the
numbers agree bit for bit on the CPU; :data:`ATOL` is the bound asked for, the measured maxima are 0.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from edgegrasp.models.config import ImageEncoderConfig
from edgegrasp.models.image_encoder import Dinov2Encoder, load_dinov2
from edgegrasp.models.registry import model_config
from edgegrasp.models.vit import Dinov2ViT, ViTConfig

transformers = pytest.importorskip("transformers")

ATOL = 1e-5
"""Largest |ours − transformers| allowed for hidden states and outputs (float32)."""
EAGER_ATOL = 1e-5
"""Against ``transformers``' ``eager`` attention (matmul-softmax-matmul instead of SDPA's fused kernel):
float32 rounding of a differently ordered sum."""
GRAD_RTOL, GRAD_ATOL = 1e-5, 1e-7
"""Parameter gradients of a backward through both."""
GRASP_ATOL = 1e-6
"""Real-frame grasps (graspnetAPI rows: scores, widths, metres, rotations) with either backbone."""
PERTURBATION = 0.05
"""Std of the Gaussian noise added to every parameter of the reference (its LayerNorms, layer scales,
biases and mask token start at constants that would hide swapped or missing terms)."""
MASKED_FRACTION = 0.3
"""Share of patches replaced by the mask token in the masked-patch comparison."""
NETWORK_IMAGE = (224, 400)
"""H×W of the ``small`` network image; at token stride 16 the ViT sees 196×350 pixels, a 14×25 grid."""

PATCH = 14
"""DINOv2's patch side, pixels: :data:`SHAPES` are given for it."""
SMALL = dict(hidden_size=192, num_hidden_layers=4, num_attention_heads=3, mlp_ratio=4, patch_size=14)
"""The shipped ``edgegrasp_small`` ViT (7 input channels with the geometric image channels)."""
CONFIGS = {
    "small_7ch": dict(SMALL, num_channels=7),
    "tiny": dict(hidden_size=32, num_hidden_layers=2, num_attention_heads=2, mlp_ratio=2, patch_size=14),
    "options": dict(
        hidden_size=48,
        num_hidden_layers=3,
        num_attention_heads=4,
        mlp_ratio=3,
        patch_size=8,
        image_size=128,
        qkv_bias=False,
        layerscale_value=0.3,
        layer_norm_eps=1e-5,
        use_mask_token=False,
    ),
    "swiglu": dict(hidden_size=64, num_hidden_layers=2, num_attention_heads=4, use_swiglu_ffn=True),
}
"""``Dinov2Config`` keyword arguments of the compared architectures."""
SHAPES = {
    "pretraining_grid": (224, 224),  # 16×16 patches of 14 px: the learnt embeddings as they are
    "network_image_grid": (196, 350),  # the 224×400 network image at stride 16: 14×25, interpolated
    "non_square": (56, 98),
    "square_other_grid": (70, 70),
}
"""Image H×W in pixels (for patch 14; scaled by patch / 14 for other patch sizes)."""


def _pair(hf, cfg_kwargs: dict, seed: int = 0) -> tuple[object, Dinov2ViT]:
    """A perturbed ``transformers.Dinov2Model`` of ``cfg_kwargs`` and ours with its state dict (both eval)."""
    torch.manual_seed(seed)
    reference = hf.Dinov2Model(hf.Dinov2Config(**cfg_kwargs)).eval()
    with torch.no_grad():
        for p in reference.parameters():
            p.add_(torch.randn_like(p) * PERTURBATION)
    ours = Dinov2ViT(ViTConfig.from_hf(reference.config)).eval()
    ours.load_state_dict(reference.state_dict(), strict=True)
    return reference, ours


def _image(cfg_kwargs: dict, shape: tuple[int, int], batch: int = 2) -> torch.Tensor:
    p = cfg_kwargs.get("patch_size", PATCH)
    h, w = (s * p // PATCH for s in shape)
    return torch.randn(batch, cfg_kwargs.get("num_channels", 3), h, w)


def _max_diff(a, b) -> float:
    """Largest |a − b| over the last hidden state, the pooler output and every hidden state."""
    pairs = [(a.last_hidden_state, b.last_hidden_state), (a.pooler_output, b.pooler_output)]
    assert len(a.hidden_states) == len(b.hidden_states)
    pairs += list(zip(a.hidden_states, b.hidden_states))
    for x, y in pairs:
        assert x.shape == y.shape and x.dtype == y.dtype
    return max(float((x.double() - y.double()).abs().max()) for x, y in pairs)


@pytest.mark.parametrize("name", CONFIGS)
def test_state_dict_names_order_and_shapes_match_transformers(name):
    reference, ours = _pair(transformers, CONFIGS[name])
    ref_sd, our_sd = reference.state_dict(), ours.state_dict()
    assert list(our_sd) == list(ref_sd)  # same names, same order (parameter order = gradient order)
    assert all(our_sd[k].shape == ref_sd[k].shape for k in ref_sd)
    assert [n for n, _ in ours.named_parameters()] == [n for n, _ in reference.named_parameters()]
    fresh = transformers.Dinov2Model(reference.config)
    fresh.load_state_dict(our_sd, strict=True)  # and back: ours loads into transformers


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("name", CONFIGS)
def test_hidden_states_equal_transformers(name, shape):
    cfg = CONFIGS[name]
    reference, ours = _pair(transformers, cfg)
    assert reference.config._attn_implementation == "sdpa"  # what ours does
    x = _image(cfg, SHAPES[shape])
    with torch.no_grad():
        want = reference(pixel_values=x, output_hidden_states=True)
        got = ours(pixel_values=x, output_hidden_states=True)
    assert len(got.hidden_states) == cfg["num_hidden_layers"] + 1  # embeddings + every block
    assert _max_diff(got, want) <= ATOL


def test_masked_patches_equal_transformers():
    cfg = CONFIGS["small_7ch"]
    reference, ours = _pair(transformers, cfg)
    x = _image(cfg, SHAPES["non_square"])
    masked = torch.rand(x.shape[0], (x.shape[2] // PATCH) * (x.shape[3] // PATCH)) < MASKED_FRACTION
    with torch.no_grad():
        want = reference(pixel_values=x, bool_masked_pos=masked, output_hidden_states=True)
        got = ours(pixel_values=x, bool_masked_pos=masked, output_hidden_states=True)
    assert _max_diff(got, want) <= ATOL


def test_eager_attention_of_transformers_agrees_to_rounding():
    """``transformers``' other CPU attention (explicit softmax) differs from SDPA by float32 rounding only."""
    cfg = CONFIGS["small_7ch"]
    reference, ours = _pair(transformers, cfg)
    eager = transformers.Dinov2Model(transformers.Dinov2Config(**cfg, attn_implementation="eager")).eval()
    eager.load_state_dict(reference.state_dict())
    x = _image(cfg, SHAPES["network_image_grid"])
    with torch.no_grad():
        diff = _max_diff(
            ours(pixel_values=x, output_hidden_states=True), eager(pixel_values=x, output_hidden_states=True)
        )
    assert 0 < diff <= EAGER_ATOL


def test_gradients_equal_transformers():
    """Training mode (dropout 0): the backward gives every parameter the gradient ``transformers`` gives."""
    cfg = CONFIGS["small_7ch"]
    reference, ours = _pair(transformers, cfg)
    x = _image(cfg, SHAPES["network_image_grid"], batch=1)
    for model in (reference, ours):
        model.train()
        out = model(pixel_values=x, output_hidden_states=True)
        (out.last_hidden_state.square().mean() + out.hidden_states[2].sin().mean()).backward()
    grads = dict(reference.named_parameters())
    for name, p in ours.named_parameters():
        if name == "embeddings.mask_token":  # unused without bool_masked_pos: no gradient in either
            assert p.grad is None and grads[name].grad is None
            continue
        torch.testing.assert_close(p.grad, grads[name].grad, rtol=GRAD_RTOL, atol=GRAD_ATOL, msg=name)


@pytest.mark.parametrize("dtype", [torch.bfloat16, torch.float64])
def test_other_dtypes_and_position_interpolation_equal_transformers(dtype):
    """The position embeddings are resampled in float32 and cast back in both."""
    cfg = CONFIGS["tiny"]
    reference, ours = _pair(transformers, cfg)
    reference, ours = reference.to(dtype), ours.to(dtype)
    x = _image(cfg, SHAPES["non_square"], batch=1).to(dtype)
    with torch.no_grad():
        want = reference(pixel_values=x, output_hidden_states=True)
        got = ours(pixel_values=x, output_hidden_states=True)
        pos = ours.embeddings.interpolate_pos_encoding(got.hidden_states[0], *x.shape[2:])
        ref_pos = reference.embeddings.interpolate_pos_encoding(want.hidden_states[0], *x.shape[2:])
    assert pos.dtype == dtype and torch.equal(pos, ref_pos)
    assert _max_diff(got, want) == 0.0


def test_unsupported_options_raise():
    with pytest.raises(ValueError, match="hidden_act='relu' is not implemented"):
        ViTConfig(hidden_act="relu")
    with pytest.raises(ValueError, match="not implemented"):
        ViTConfig.from_hf(transformers.Dinov2Config(hidden_act="gelu_new"))
    with pytest.raises(ValueError, match="not divisible"):
        ViTConfig(hidden_size=100, num_attention_heads=3)
    with pytest.raises(ValueError, match="channels"):
        Dinov2ViT(ViTConfig(**CONFIGS["tiny"]))(torch.zeros(1, 4, 28, 28))


def test_config_built_model_does_not_import_transformers():
    code = (
        "import sys\n"
        "from edgegrasp.models.build import create_model\n"
        "create_model('edgegrasp_tiny', use_pretrained=False)\n"
        "assert 'transformers' not in sys.modules, 'transformers was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})


def test_pretrained_weights_arrive_in_our_module(tmp_path):
    """``image.pretrained`` still loads through ``transformers`` and returns ours with those tensors."""
    cfg = CONFIGS["tiny"]
    reference, _ = _pair(transformers, cfg)
    reference.save_pretrained(tmp_path / "dinov2")
    enc_cfg = ImageEncoderConfig(
        pretrained=str(tmp_path / "dinov2"),
        hidden_size=cfg["hidden_size"],
        num_layers=cfg["num_hidden_layers"],
        num_heads=cfg["num_attention_heads"],
        mlp_ratio=cfg["mlp_ratio"],
        intermediate_layers=(1, 2, 2),
    )
    vit = load_dinov2(enc_cfg).eval()
    assert type(vit) is Dinov2ViT and vit.config == ViTConfig.from_hf(reference.config)
    ref_sd = reference.state_dict()
    assert all(torch.equal(t, ref_sd[k]) for k, t in vit.state_dict().items())
    x = _image(cfg, SHAPES["non_square"])
    with torch.no_grad():
        assert _max_diff(vit(x, output_hidden_states=True), reference(x, output_hidden_states=True)) == 0.0


def _with_transformers_backbone(encoder: Dinov2Encoder) -> Dinov2Encoder:
    """``encoder`` with its ViT replaced by a ``transformers.Dinov2Model`` holding the same weights."""
    ours = encoder.vit
    reference = transformers.Dinov2Model(transformers.Dinov2Config(**dataclasses.asdict(ours.config)))
    reference.load_state_dict(ours.state_dict(), strict=True)
    reference.train(ours.training)
    encoder.vit = reference
    return encoder


def test_encoder_feature_maps_equal_with_transformers_backbone():
    """The small model's encoder (7 channels) on the 224×400 network image: f1, f2, f3 inputs and f_last."""
    cfg = model_config("edgegrasp_small").image
    encoder = Dinov2Encoder(cfg, token_stride=16, in_channels=7).eval()
    with torch.no_grad():
        for p in encoder.parameters():
            p.add_(torch.randn_like(p) * PERTURBATION)
    image = torch.randn(1, 7, *NETWORK_IMAGE)
    with torch.no_grad():
        got = encoder(image)
        want = _with_transformers_backbone(encoder)(image)
    assert got.last.shape == (1, cfg.hidden_size, NETWORK_IMAGE[0] // 16, NETWORK_IMAGE[1] // 16)
    for a, b in zip((*got.intermediates, got.last), (*want.intermediates, want.last)):
        assert float((a - b).abs().max()) <= ATOL


def test_shipped_checkpoint_real_frame_grasps_equal_with_transformers_backbone(realsense_example):
    """The shipped checkpoint loads into ours with ``strict=True`` (``load_checkpoint``) and predicts the
    real frame's grasps that the same weights in ``transformers.Dinov2Model`` predict."""
    from edgegrasp.predict.checkpoint import default_checkpoint_path
    from edgegrasp.predict.predictor import GraspPredictor
    from helpers.paths import REALSENSE_FILES

    if not default_checkpoint_path().is_file():
        pytest.skip("the shipped checkpoint is not present")
    color, depth, meta, mask = (realsense_example / f for f in REALSENSE_FILES)
    predictor = GraspPredictor.from_checkpoint()
    assert type(predictor.model.image_encoder.vit) is Dinov2ViT
    ours = predictor.predict(color, depth, meta, mask=mask).to_array(np.float64)
    _with_transformers_backbone(predictor.model.image_encoder)
    reference = predictor.predict(color, depth, meta, mask=mask).to_array(np.float64)
    assert ours.shape == reference.shape and len(ours) > 0
    np.testing.assert_allclose(ours, reference, rtol=0, atol=GRASP_ATOL)
