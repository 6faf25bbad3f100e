"""DINOv2 adapter: the only module that knows where the image backbone's weights come from.

The backbone is our own :class:`~edgegrasp.models.vit.Dinov2ViT` (``transformers.Dinov2Model``'s
architecture and state-dict names, without importing ``transformers``, which costs seconds). It is
built either from a config (random-initialised small ViTs for machines without the weights; no
``transformers`` import at all) or, for ``image.pretrained`` (the paper's frozen ViT-B/14,
``facebook/dinov2-base``), by ``transformers``' ``Dinov2Model.from_pretrained(name_or_local_dir)`` whose
weights are then moved into ours. The image is resized so that the patch grid lands exactly on the
stride-``s`` grid of the network image (s = 16 for f3 of Eq. 1): a H×W image becomes (H/s·14)×(W/s·14)
pixels for the ViT, whose tokens then form an (H/s)×(W/s) map.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from edgegrasp.errors import InputError
from edgegrasp.models.config import ImageEncoderConfig, InputConfig
from edgegrasp.models.image_checkpoint import check_compatible, is_image_checkpoint, read_image_checkpoint
from edgegrasp.models.vit import Dinov2ViT, ViTConfig


@dataclass(frozen=True)
class ImageFeatures:
    """Token maps of the ViT.

    Attributes:
        intermediates: tuple of (B, D, H/s, W/s) maps, one per ``intermediate_layers`` entry.
        last: (B, D, H/s, W/s) the last layer's (layer-normed) tokens, f_last of the Graspable Head.
        stride: s, network-image pixels per token.
    """

    intermediates: tuple[torch.Tensor, ...]
    last: torch.Tensor
    stride: int


def _architecture(cfg: ImageEncoderConfig) -> dict[str, int | float]:
    """The ViT architecture of ``cfg`` as keyword arguments of both ``Dinov2Config`` and :class:`ViTConfig`
    (which share these names)."""
    return {
        "hidden_size": cfg.hidden_size,
        "num_hidden_layers": cfg.num_layers,
        "num_attention_heads": cfg.num_heads,
        "mlp_ratio": cfg.mlp_ratio,
        "patch_size": cfg.patch_size,
    }


def dinov2_config(cfg: ImageEncoderConfig):
    """The ``transformers.Dinov2Config`` described by ``cfg`` (imports ``transformers``; for comparisons
    with ``transformers.Dinov2Model``)."""
    from transformers import Dinov2Config

    return Dinov2Config(**_architecture(cfg))


def vit_config(cfg: ImageEncoderConfig) -> ViTConfig:
    """The :class:`ViTConfig` described by ``cfg`` (``Dinov2Config``'s defaults for everything else)."""
    return ViTConfig(**_architecture(cfg))


def pretrained_dinov2(name_or_dir: str) -> Dinov2ViT:
    """``transformers.Dinov2Model.from_pretrained(name_or_dir)``'s weights in our :class:`Dinov2ViT`.

    ``transformers`` is imported here only. The tensors are moved, not copied (``assign``): ours is
    built on the meta device, so no random initialisation is drawn and thrown away.

    Raises:
        ValueError: the pretrained model uses an option :class:`ViTConfig` does not implement.
    """
    from transformers import Dinov2Model

    reference = Dinov2Model.from_pretrained(name_or_dir)
    with torch.device("meta"):
        vit = Dinov2ViT(ViTConfig.from_hf(reference.config))
    vit.load_state_dict(reference.state_dict(), strict=True, assign=True)
    return vit


def load_pretrained_here(cfg: ImageEncoderConfig, inputs: InputConfig | None) -> Dinov2ViT:
    """The ViT of an ``edgegrasp pretrain`` checkpoint (``cfg.pretrained`` names the file), its patch
    embedding with the input channels it was trained on.

    Raises:
        InputError: the file's architecture or input (size, channels, normalisation) differs from the
            model's config.
    """
    payload = read_image_checkpoint(cfg.pretrained)
    if inputs is not None:
        check_compatible(payload, cfg, inputs, cfg.pretrained)
    vit = Dinov2ViT(vit_config(cfg))
    channels = payload["vit"]["embeddings.patch_embeddings.projection.weight"].shape[1]
    expand_patch_embedding(vit, channels)
    vit.load_state_dict(payload["vit"], strict=True)
    return vit


def load_dinov2(
    cfg: ImageEncoderConfig, use_pretrained: bool = True, inputs: InputConfig | None = None
) -> Dinov2ViT:
    """The ``cfg.pretrained`` encoder — a DINOv2 (hub name or folder, via ``transformers``) or an
    ``edgegrasp pretrain`` checkpoint (a ``.pt`` file) — or a config-built random one.

    Args:
        cfg: image encoder config.
        use_pretrained: False builds the same architecture randomly initialised even when
            ``cfg.pretrained`` is set (used when a checkpoint will overwrite the weights anyway).
        inputs: the model's input config, checked against a pretrain checkpoint's.
    Raises:
        InputError: the pretrained model's architecture differs from ``cfg``.
    """
    if not (cfg.pretrained and use_pretrained):
        return Dinov2ViT(vit_config(cfg))
    if is_image_checkpoint(cfg.pretrained):
        return load_pretrained_here(cfg, inputs)
    model = pretrained_dinov2(cfg.pretrained)
    got = model.config
    expected = dict(
        hidden_size=cfg.hidden_size,
        num_hidden_layers=cfg.num_layers,
        num_attention_heads=cfg.num_heads,
        patch_size=cfg.patch_size,
    )
    wrong = {k: (v, getattr(got, k)) for k, v in expected.items() if getattr(got, k) != v}
    if wrong:
        raise InputError(
            f"image.pretrained={cfg.pretrained!r}: architecture differs from the config "
            f"({', '.join(f'{k}: config {a}, weights {b}' for k, (a, b) in wrong.items())})"
        )
    return model


def expand_patch_embedding(vit: Dinov2ViT, in_channels: int) -> None:
    """Let a 3-channel ViT take ``in_channels`` ≥ 3 input channels (``input.image_channels``).

    The patch projection gets zero-initialised weights for the extra channels, so the network computes
    exactly what it did on RGB until training gives them weight (a pretrained DINOv2 stays DINOv2).
    """
    patch = vit.embeddings.patch_embeddings
    old = patch.projection
    if in_channels == old.in_channels:
        return
    if in_channels < old.in_channels:
        raise InputError(
            f"image encoder: cannot take {in_channels} channels, fewer than its {old.in_channels}"
        )
    new = nn.Conv2d(
        in_channels, old.out_channels, old.kernel_size, old.stride, old.padding, bias=old.bias is not None
    )
    with torch.no_grad():
        new.weight.zero_()
        new.weight[:, : old.in_channels] = old.weight
        if old.bias is not None:
            new.bias.copy_(old.bias)
    patch.projection = new
    patch.num_channels = in_channels
    vit.config.num_channels = in_channels


class ImageEncoder(nn.Module):
    """What the two image encoders share (:func:`build_image_encoder` makes either, from the same
    arguments): ``cfg``, ``token_stride``, ``feature_info`` and the check that an image lands on the
    token grid; each builds its layers in ``_build``.

    Args:
        cfg: image encoder config.
        token_stride: network-image pixels per output cell (the f3 stride of Eq. 1, 16).
        use_pretrained: load ``cfg.pretrained`` (see :func:`load_dinov2`); False builds the encoder
            randomly initialised (a checkpoint will overwrite the weights).
        in_channels: channels of the network image (3 = RGB; more with geometric channels).
        inputs: the model's input config, checked against a pretrain checkpoint's.

    ``feature_info``: one dict per output map with ``num_chs``, ``reduction`` and ``module``.
    """

    layer_prefix = "layer"
    """``feature_info``'s name of intermediate k: ``layer{k}`` (ViT blocks) or ``stage{k}`` (conv stages)."""

    def __init__(
        self,
        cfg: ImageEncoderConfig,
        token_stride: int,
        use_pretrained: bool = True,
        in_channels: int = 3,
        inputs: InputConfig | None = None,
    ) -> None:
        super().__init__()
        self.cfg = cfg
        self.token_stride = token_stride
        self._build(use_pretrained, in_channels, inputs)
        names = [f"{self.layer_prefix}{i}" for i in cfg.intermediate_layers] + ["last"]
        self.feature_info = [dict(module=n, num_chs=cfg.hidden_size, reduction=token_stride) for n in names]

    def _build(self, use_pretrained: bool, in_channels: int, inputs: InputConfig | None) -> None:
        raise NotImplementedError

    def token_grid(self, image: torch.Tensor) -> tuple[int, int]:
        """(H/s, W/s) of a (B, C, H, W) image.

        Raises:
            InputError: H or W is not a multiple of the token stride s.
        """
        _, _, h, w = image.shape
        s = self.token_stride
        if h % s or w % s:
            raise InputError(f"image encoder: image {w}x{h} is not a multiple of the token stride {s}")
        return h // s, w // s


class Dinov2Encoder(ImageEncoder):
    """DINOv2 ViT → intermediate and last token maps at stride ``token_stride`` (:class:`ImageEncoder`'s
    arguments)."""

    def _build(self, use_pretrained: bool, in_channels: int, inputs: InputConfig | None) -> None:
        cfg = self.cfg
        self.vit = load_dinov2(cfg, use_pretrained, inputs)
        # channels the weights do not know yet (a 3-channel DINOv2 on rgb_geometry): new, zero patch
        # weights that must learn even in a frozen ViT; a pretrain checkpoint knows all of its channels
        expanded = in_channels > self.vit.embeddings.patch_embeddings.projection.in_channels
        if use_pretrained or not cfg.pretrained or not is_image_checkpoint(cfg.pretrained):
            self._trainable_patch = bool(cfg.frozen and expanded)
        else:  # rebuilt from a full checkpoint: the pretrain checkpoint's ViT had every channel
            self._trainable_patch = False
        expand_patch_embedding(self.vit, in_channels)
        if cfg.frozen:
            self.vit.requires_grad_(False)
            if self._trainable_patch:
                self.vit.embeddings.patch_embeddings.projection.requires_grad_(True)
        mask_token = getattr(self.vit.embeddings, "mask_token", None)
        if mask_token is not None:  # only used for masked-image pre-training, never here
            mask_token.requires_grad_(False)

    def checkpoint_state(self) -> dict[str, torch.Tensor]:
        """What an image-encoder checkpoint stores of this encoder (under ``vit``): the ViT's weights."""
        return self.vit.state_dict()

    def train(self, mode: bool = True) -> Dinov2Encoder:
        super().train(mode)
        if self.cfg.frozen:  # a frozen backbone stays in inference mode (no dropout)
            self.vit.eval()
        return self

    def forward(self, image: torch.Tensor) -> ImageFeatures:
        """Args: image (B, C, H, W) float, normalised RGB (+ geometry), H, W multiples of ``token_stride``."""
        b = image.shape[0]
        s, p = self.token_stride, self.cfg.patch_size
        gh, gw = self.token_grid(image)
        x = F.interpolate(image, size=(gh * p, gw * p), mode="bilinear", align_corners=False, antialias=True)
        with torch.set_grad_enabled(
            torch.is_grad_enabled() and (not self.cfg.frozen or self._trainable_patch)
        ):
            out = self.vit(pixel_values=x, output_hidden_states=True)
        norm = self.vit.layernorm

        def to_map(tokens: torch.Tensor) -> torch.Tensor:
            return tokens[:, 1:].transpose(1, 2).reshape(b, -1, gh, gw)  # drop CLS; (B, D, gh, gw)

        inter = tuple(to_map(norm(out.hidden_states[i])) for i in self.cfg.intermediate_layers)
        return ImageFeatures(intermediates=inter, last=to_map(out.last_hidden_state), stride=s)


def build_image_encoder(cfg: ImageEncoderConfig, *args, **kwargs) -> ImageEncoder:
    """The encoder ``cfg.kind`` names: :class:`Dinov2Encoder` (``vit``) or
    :class:`~edgegrasp.models.conv_encoder.ConvEncoder` (``conv``), made from ``cfg`` and the rest of
    :class:`ImageEncoder`'s arguments (``token_stride``, ``use_pretrained``, ``in_channels``, ``inputs``);
    the same outputs."""
    if cfg.kind == "conv":
        from edgegrasp.models.conv_encoder import ConvEncoder  # it imports this module (ImageFeatures)

        return ConvEncoder(cfg, *args, **kwargs)
    return Dinov2Encoder(cfg, *args, **kwargs)
