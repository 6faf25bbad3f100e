"""Our own DINOv2 vision transformer: ``transformers.Dinov2Model``'s architecture without ``transformers``.

Importing ``transformers.Dinov2Model`` costs seconds (it pulls in ``torch._dynamo`` and friends) for a
network of a dozen ``nn.Linear`` layers, so the config-built backbone is written here with plain
``torch``. It is the same network, module for module and name for name, so that state dicts are
interchangeable in both directions (``embeddings.cls_token``, ``embeddings.mask_token``,
``embeddings.position_embeddings``, ``embeddings.patch_embeddings.projection.*``,
``encoder.layer.<i>.{norm1, attention.{q,k,v,o}_proj, layer_scale1.lambda1, norm2, mlp.fc1, mlp.fc2,
layer_scale2.lambda1}.*``, ``layernorm.*``; parameter order as in ``transformers``), and it computes
the same numbers: attention through ``torch.nn.functional.scaled_dot_product_attention`` exactly as
``transformers``' default ``sdpa`` attention calls it, and the position embeddings resampled for other
patch grids exactly as ``Dinov2Embeddings.interpolate_pos_encoding`` does (bicubic, ``size=``, in
float32; ``tests/models/test_vit.py``).

Shapes: B images, C channels, H×W pixels; P = (H/p)·(W/p) patch tokens plus one CLS token first; D the
hidden size.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, fields
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from edgegrasp.errors import ConfigError
from edgegrasp.utils.config import check_bounds

SUPPORTED_ACTIVATIONS = ("gelu",)
"""``hidden_act`` values of the MLP that are implemented (DINOv2's only one: exact, erf-based GELU)."""
POSITION_INTERPOLATION_MODE = "bicubic"
"""Resampling of the learnt position embeddings to another patch grid (DINOv2, ``transformers``)."""
POSITION_INTERPOLATION_DTYPE = torch.float32
"""The position embeddings are resampled in this dtype (bicubic in half precision shifts them), then cast
back to the parameter's dtype, as ``transformers`` does."""
SWIGLU_HIDDEN_FRACTION = 2 / 3
"""SwiGLU keeps this fraction of the MLP hidden size (``int(D·mlp_ratio·2/3)``) …"""
SWIGLU_HIDDEN_MULTIPLE = 8
"""… rounded up to a multiple of this (``transformers.Dinov2SwiGLUFFN``)."""


def _pair(value: int | Iterable[int]) -> tuple[int, int]:
    """``(h, w)`` of a side given as one int (square) or as a pair, as ``transformers`` accepts."""
    if isinstance(value, Iterable):
        h, w = value
        return int(h), int(w)
    return int(value), int(value)


@dataclass
class ViTConfig:
    """The DINOv2 ViT's architecture; field names and defaults are ``transformers.Dinov2Config``'s.

    Mutable like ``Dinov2Config`` (``expand_patch_embedding`` updates ``num_channels``).

    Attributes:
        hidden_size: token channels D (ViT-B: 768).
        num_hidden_layers: transformer blocks (ViT-B: 12).
        num_attention_heads: attention heads; D must be divisible by it.
        mlp_ratio: MLP hidden size / D; the hidden size is ``int(D · mlp_ratio)``.
        patch_size: patch side, pixels (an int or an (h, w) pair).
        num_channels: input image channels.
        image_size: pre-training image side, pixels (an int or an (h, w) pair); it fixes the number of
            learnt position embeddings, (image_size / patch_size)² + 1, which must form a square grid.
        layer_norm_eps: epsilon of every LayerNorm.
        layerscale_value: initial value of the layer scales λ1 (random initialisation only).
        qkv_bias: the query, key and value projections have biases.
        use_mask_token: the embeddings carry a mask token (masked-image pre-training; unused here but kept
            so that state dicts match).
        use_swiglu_ffn: SwiGLU feed-forward (``gate_proj``, ``up_proj``, ``down_proj``; ViT-g) instead of
            fc1-GELU-fc2.
        hidden_act: MLP activation, one of :data:`SUPPORTED_ACTIVATIONS`.
        hidden_dropout_prob: dropout of the embeddings (training mode only).
        attention_probs_dropout_prob: dropout of the attention weights (training mode only).
        drop_path_rate: stochastic-depth probability of each residual branch (training mode only).
        initializer_range: std of the truncated-normal initialisation of weights and embeddings.
    """

    hidden_size: int = 768
    num_hidden_layers: int = 12
    num_attention_heads: int = 12
    mlp_ratio: float = 4
    patch_size: int | tuple[int, int] = 14
    num_channels: int = 3
    image_size: int | tuple[int, int] = 224
    layer_norm_eps: float = 1e-6
    layerscale_value: float = 1.0
    qkv_bias: bool = True
    use_mask_token: bool = True
    use_swiglu_ffn: bool = False
    hidden_act: str = "gelu"
    hidden_dropout_prob: float = 0.0
    attention_probs_dropout_prob: float = 0.0
    drop_path_rate: float = 0.0
    initializer_range: float = 0.02

    def __post_init__(self) -> None:
        if self.hidden_act not in SUPPORTED_ACTIVATIONS:
            raise ConfigError(
                f"ViT: hidden_act={self.hidden_act!r} is not implemented (supported: {SUPPORTED_ACTIVATIONS})"
            )
        for name in ("hidden_size", "num_hidden_layers", "num_attention_heads", "num_channels"):
            check_bounds(f"ViT: {name}", getattr(self, name), gt=0)
        if self.hidden_size % self.num_attention_heads:
            raise ConfigError(
                f"ViT: hidden_size {self.hidden_size} is not divisible by "
                f"num_attention_heads {self.num_attention_heads}"
            )
        ph, pw = _pair(self.patch_size)
        ih, iw = _pair(self.image_size)
        if (ih // ph) * (iw // pw) != math.isqrt((ih // ph) * (iw // pw)) ** 2:
            raise ConfigError(
                f"ViT: image_size {self.image_size} / patch_size {self.patch_size} does not give a square "
                "grid of position embeddings"
            )

    @property
    def head_dim(self) -> int:
        """Channels per attention head, D / heads."""
        return self.hidden_size // self.num_attention_heads

    @classmethod
    def from_hf(cls, config: Any) -> ViTConfig:
        """The architecture of a ``transformers.Dinov2Config`` (read by attribute; no import needed).

        Raises:
            ValueError: the config asks for something this module does not implement (another
                activation, a ``head_dim`` other than D / heads).
        """
        values = {f.name: getattr(config, f.name) for f in fields(cls) if hasattr(config, f.name)}
        head_dim = getattr(config, "head_dim", None)
        out = cls(**values)
        if head_dim is not None and head_dim != out.head_dim:
            raise ConfigError(f"ViT: head_dim={head_dim} other than hidden_size / heads is not implemented")
        return out


@dataclass
class ViTOutput:
    """What :class:`Dinov2ViT` returns (the fields of ``transformers``' ``BaseModelOutputWithPooling``).

    Attributes:
        last_hidden_state: (B, 1 + P, D) the last block's tokens after the final LayerNorm.
        pooler_output: (B, D) the CLS token of ``last_hidden_state``.
        hidden_states: with ``output_hidden_states``, L + 1 tensors (B, 1 + P, D): the embeddings, then
            each block's output, not layer-normed (so ``hidden_states[i]`` is block i's, 1-based);
            otherwise None.
    """

    last_hidden_state: torch.Tensor
    pooler_output: torch.Tensor
    hidden_states: tuple[torch.Tensor, ...] | None = None


class ViTPatchEmbeddings(nn.Module):
    """(B, C, H, W) pixels → (B, P, D) patch tokens: a p×p convolution of stride p.

    Attributes:
        image_size, patch_size: (h, w) pairs of the config; ``num_patches`` the pre-training grid's P.
        num_channels: C the projection takes (``expand_patch_embedding`` may raise it).
    """

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        self.image_size = _pair(config.image_size)
        self.patch_size = _pair(config.patch_size)
        self.num_patches = (self.image_size[1] // self.patch_size[1]) * (
            self.image_size[0] // self.patch_size[0]
        )
        self.num_channels = config.num_channels
        self.projection = nn.Conv2d(
            config.num_channels, config.hidden_size, kernel_size=self.patch_size, stride=self.patch_size
        )

    def forward(self, pixel_values: torch.Tensor) -> torch.Tensor:
        if pixel_values.shape[1] != self.num_channels:
            raise ValueError(
                f"ViT: the image has {pixel_values.shape[1]} channels, the patch projection takes "
                f"{self.num_channels}"
            )
        pixel_values = pixel_values.to(self.projection.weight.dtype)
        return self.projection(pixel_values).flatten(2).transpose(1, 2)


class ViTEmbeddings(nn.Module):
    """CLS token + patch tokens (+ mask token where masked) + position embeddings → (B, 1 + P, D)."""

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        d = config.hidden_size
        self.cls_token = nn.Parameter(torch.zeros(1, 1, d))
        self.mask_token = nn.Parameter(torch.zeros(1, d)) if config.use_mask_token else None
        self.patch_embeddings = ViTPatchEmbeddings(config)
        self.patch_size = config.patch_size
        self.position_embeddings = nn.Parameter(torch.zeros(1, self.patch_embeddings.num_patches + 1, d))
        self.dropout = nn.Dropout(config.hidden_dropout_prob)

    def interpolate_pos_encoding(self, embeddings: torch.Tensor, height: int, width: int) -> torch.Tensor:
        """(1, 1 + P, D) position embeddings for an H×W (``height``, ``width``) image.

        The learnt embeddings as they are when the image has the pre-training patch count and is
        square (and the module is not being traced); otherwise the patch part resampled bicubically
        (``size=(H // p, W // p)``, ``align_corners=False``) in float32 and cast back, the CLS part kept —
        ``transformers``' ``Dinov2Embeddings.interpolate_pos_encoding``, condition for condition.
        """
        num_patches = embeddings.shape[1] - 1
        num_positions = self.position_embeddings.shape[1] - 1
        if not torch.jit.is_tracing() and num_patches == num_positions and height == width:
            return self.position_embeddings
        class_pos_embed = self.position_embeddings[:, :1]
        patch_pos_embed = self.position_embeddings[:, 1:]
        dim = embeddings.shape[-1]
        patch_height, patch_width = self.patch_embeddings.patch_size
        side = int(num_positions**0.5)
        patch_pos_embed = patch_pos_embed.reshape(1, side, side, dim).permute(0, 3, 1, 2)
        target_dtype = patch_pos_embed.dtype
        patch_pos_embed = F.interpolate(
            patch_pos_embed.to(POSITION_INTERPOLATION_DTYPE),
            size=(height // patch_height, width // patch_width),
            mode=POSITION_INTERPOLATION_MODE,
            align_corners=False,
        ).to(dtype=target_dtype)
        patch_pos_embed = patch_pos_embed.permute(0, 2, 3, 1).view(1, -1, dim)
        return torch.cat((class_pos_embed, patch_pos_embed), dim=1)

    def forward(
        self, pixel_values: torch.Tensor, bool_masked_pos: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Args: pixel_values (B, C, H, W); bool_masked_pos (B, P) bool, True = replace by the mask token."""
        _, _, height, width = pixel_values.shape
        embeddings = self.patch_embeddings(pixel_values)
        batch_size, seq_len, _ = embeddings.size()
        if bool_masked_pos is not None:
            if self.mask_token is None:
                raise ValueError("ViT: bool_masked_pos needs a mask token (use_mask_token=True)")
            mask_tokens = self.mask_token.expand(batch_size, seq_len, -1)
            mask = bool_masked_pos.unsqueeze(-1).type_as(mask_tokens)
            embeddings = embeddings * (1 - mask) + mask_tokens * mask
        cls_tokens = self.cls_token.expand(batch_size, -1, -1)
        embeddings = torch.cat((cls_tokens, embeddings), dim=1)
        embeddings = embeddings + self.interpolate_pos_encoding(embeddings, height, width)
        return self.dropout(embeddings)


class ViTAttention(nn.Module):
    """Multi-head self-attention: separate query/key/value projections, scaled dot product, output
    projection; (B, T, D) → (B, T, D)."""

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        self.num_attention_heads = config.num_attention_heads
        self.head_dim = config.head_dim
        self.attention_dropout = config.attention_probs_dropout_prob
        self.scaling = self.head_dim**-0.5
        inner = config.num_attention_heads * self.head_dim
        self.q_proj = nn.Linear(config.hidden_size, inner, bias=config.qkv_bias)
        self.k_proj = nn.Linear(config.hidden_size, inner, bias=config.qkv_bias)
        self.v_proj = nn.Linear(config.hidden_size, inner, bias=config.qkv_bias)
        self.o_proj = nn.Linear(inner, config.hidden_size, bias=True)

    def forward(self, hidden_states: torch.Tensor) -> torch.Tensor:
        input_shape = hidden_states.shape[:-1]
        hidden_shape = (*input_shape, -1, self.head_dim)
        q = self.q_proj(hidden_states).view(hidden_shape).transpose(1, 2)  # (B, heads, T, head_dim)
        k = self.k_proj(hidden_states).view(hidden_shape).transpose(1, 2)
        v = self.v_proj(hidden_states).view(hidden_shape).transpose(1, 2)
        out = F.scaled_dot_product_attention(
            q,
            k,
            v,
            attn_mask=None,
            dropout_p=self.attention_dropout if self.training else 0.0,
            scale=self.scaling,
            is_causal=False,
        )
        out = out.reshape(out.shape[0], -1, q.shape[2], v.shape[-1]).transpose(1, 2).contiguous()
        return self.o_proj(out.reshape(*input_shape, -1).contiguous())


class ViTLayerScale(nn.Module):
    """Per-channel residual-branch scale λ1: (…, D) · (D,)."""

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        self.lambda1 = nn.Parameter(config.layerscale_value * torch.ones(config.hidden_size))

    def forward(self, hidden_state: torch.Tensor) -> torch.Tensor:
        return hidden_state * self.lambda1


class ViTMLP(nn.Module):
    """fc1 (D → int(D·mlp_ratio)) → GELU → fc2 (→ D)."""

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        hidden = int(config.hidden_size * config.mlp_ratio)
        self.fc1 = nn.Linear(config.hidden_size, hidden)
        self.fc2 = nn.Linear(hidden, config.hidden_size)

    def forward(self, hidden_states: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(hidden_states)))


class ViTSwiGLUFFN(nn.Module):
    """down_proj(SiLU(gate_proj x) · up_proj x), hidden size per :data:`SWIGLU_HIDDEN_FRACTION`."""

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        hidden = int(config.hidden_size * config.mlp_ratio)
        m = SWIGLU_HIDDEN_MULTIPLE
        hidden = (int(hidden * SWIGLU_HIDDEN_FRACTION) + m - 1) // m * m
        self.gate_proj = nn.Linear(config.hidden_size, hidden, bias=True)
        self.up_proj = nn.Linear(config.hidden_size, hidden, bias=True)
        self.down_proj = nn.Linear(hidden, config.hidden_size, bias=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.down_proj(F.silu(self.gate_proj(x)) * self.up_proj(x))


class ViTDropPath(nn.Module):
    """Stochastic depth: in training, zero a sample's residual branch with probability ``drop_prob`` and
    scale the kept ones by 1 / (1 − ``drop_prob``); the identity otherwise."""

    def __init__(self, drop_prob: float) -> None:
        super().__init__()
        self.drop_prob = drop_prob

    def forward(self, hidden_states: torch.Tensor) -> torch.Tensor:
        if self.drop_prob == 0.0 or not self.training:
            return hidden_states
        keep_prob = 1 - self.drop_prob
        shape = (hidden_states.shape[0],) + (1,) * (hidden_states.ndim - 1)
        random_tensor = torch.rand(shape, dtype=hidden_states.dtype, device=hidden_states.device)
        return hidden_states.div(keep_prob) * torch.floor(random_tensor + keep_prob)

    def extra_repr(self) -> str:
        return f"p={self.drop_prob}"


class ViTLayer(nn.Module):
    """Pre-norm block: x + λ1·Attn(LN1 x), then x + λ2·MLP(LN2 x); (B, T, D) → (B, T, D)."""

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(config.hidden_size, eps=config.layer_norm_eps)
        self.attention = ViTAttention(config)
        self.layer_scale1 = ViTLayerScale(config)
        rate = config.drop_path_rate
        self.drop_path = ViTDropPath(rate) if rate > 0.0 else nn.Identity()
        self.norm2 = nn.LayerNorm(config.hidden_size, eps=config.layer_norm_eps)
        self.mlp = ViTSwiGLUFFN(config) if config.use_swiglu_ffn else ViTMLP(config)
        self.layer_scale2 = ViTLayerScale(config)

    def forward(self, hidden_states: torch.Tensor) -> torch.Tensor:
        residual = hidden_states
        hidden_states = self.layer_scale1(self.attention(self.norm1(hidden_states)))
        hidden_states = self.drop_path(hidden_states) + residual
        residual = hidden_states
        hidden_states = self.layer_scale2(self.mlp(self.norm2(hidden_states)))
        return self.drop_path(hidden_states) + residual


class ViTEncoder(nn.Module):
    """The stack of :class:`ViTLayer` blocks (``encoder.layer.<i>``)."""

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        self.layer = nn.ModuleList([ViTLayer(config) for _ in range(config.num_hidden_layers)])

    def forward(self, hidden_states: torch.Tensor, output_hidden_states: bool = False):
        """(B, T, D) → the last block's (B, T, D) and, with ``output_hidden_states``, the input followed by
        every block's output (L + 1 tensors; else None)."""
        states = [hidden_states] if output_hidden_states else None
        for layer_module in self.layer:
            hidden_states = layer_module(hidden_states)
            if states is not None:
                states.append(hidden_states)
        return hidden_states, tuple(states) if states is not None else None


class Dinov2ViT(nn.Module):
    """DINOv2 ViT, a drop-in for ``transformers.Dinov2Model`` (same state dict, same outputs).

    Args:
        config: the architecture; ``transformers``' ``Dinov2Config`` converts with
            :meth:`ViTConfig.from_hf`.

    Random initialisation follows ``Dinov2PreTrainedModel._init_weights`` in distribution (truncated
    normal of std ``initializer_range`` for weights, position embeddings and the CLS token; zero biases
    and mask token; λ = ``layerscale_value``; LayerNorms 1 and 0), not draw for draw.
    """

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        self.config = config
        self.embeddings = ViTEmbeddings(config)
        self.encoder = ViTEncoder(config)
        self.layernorm = nn.LayerNorm(config.hidden_size, eps=config.layer_norm_eps)
        self.reset_parameters()

    @torch.no_grad()
    def reset_parameters(self) -> None:
        """Draw fresh random weights (see the class docstring)."""
        std = self.config.initializer_range
        for module in self.modules():
            if isinstance(module, (nn.Linear, nn.Conv2d)):
                nn.init.trunc_normal_(module.weight, mean=0.0, std=std)
                if module.bias is not None:
                    nn.init.zeros_(module.bias)
            elif isinstance(module, nn.LayerNorm):
                nn.init.ones_(module.weight)
                nn.init.zeros_(module.bias)
            elif isinstance(module, ViTLayerScale):
                nn.init.constant_(module.lambda1, self.config.layerscale_value)
        emb = self.embeddings
        nn.init.trunc_normal_(emb.position_embeddings, mean=0.0, std=std)
        nn.init.trunc_normal_(emb.cls_token, mean=0.0, std=std)
        if emb.mask_token is not None:
            nn.init.zeros_(emb.mask_token)

    def forward(
        self,
        pixel_values: torch.Tensor,
        bool_masked_pos: torch.Tensor | None = None,
        output_hidden_states: bool = False,
    ) -> ViTOutput:
        """Args:
        pixel_values: (B, C, H, W) normalised image; H, W multiples of the patch size (the rest is cut).
        bool_masked_pos: optional (B, P) bool, patches replaced by the mask token.
        output_hidden_states: also return every block's tokens (:class:`ViTOutput`).
        """
        embedding_output = self.embeddings(pixel_values, bool_masked_pos=bool_masked_pos)
        last, states = self.encoder(embedding_output, output_hidden_states=output_hidden_states)
        sequence_output = self.layernorm(last)
        return ViTOutput(
            last_hidden_state=sequence_output, pooler_output=sequence_output[:, 0, :], hidden_states=states
        )
