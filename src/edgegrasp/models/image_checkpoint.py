"""Pretrained image encoders made here (``edgegrasp pretrain``): the file format and how a full model
takes one as its ``image.pretrained``, as it would take a DINOv2 folder.

Layout (a ``torch.save`` dict, read with ``weights_only=True``): ``kind`` (:data:`IMAGE_CHECKPOINT_KIND`),
``format``, ``image`` (the :class:`ImageEncoderConfig` fields of the encoder, as a dict), ``input`` (the
:class:`InputConfig` fields the encoder was trained on: image size, channels, normalisation), the
encoder's weights under the name of its ``image.kind`` (:data:`ENCODER_STATE_KEYS`): ``vit`` (the ViT's
state dict, its patch embedding with every input channel) or ``conv`` (the convolutional encoder's),
``graspable_head`` (the Graspable Head's state dict and its ``channels`` / ``num_blocks``, trained on Ĝ's
own label, the object masks), and whatever the pretraining adds (``step``, ``metrics``, ``code_version``).

Formats: 1 holds a ViT (its ``image`` has no ``kind``: a file without one is a ViT); 2 adds ``image.kind``
and the conv encoder (``image.kind: conv``, its ``conv_widths`` / ``conv_blocks``, weights under
``conv``). A ViT is still written as format 1, exactly as before, so the versions that read only format 1
read every ViT file; a conv file is format 2, which they refuse by its number.

Encoders shipped with the package live in ``edgegrasp/assets/encoders/`` and are named
``edgegrasp:NAME`` (:data:`SHIPPED_ENCODER_PREFIX`; the file ``NAME.pt``), so a config can point at one on
any installation without a path (``model.image.pretrained=edgegrasp:encoder_small_plane``); the prefix keeps
them apart from hub names (``org/name``) and local folders.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from edgegrasp.errors import InputError
from edgegrasp.models.config import ImageEncoderConfig, InputConfig
from edgegrasp.utils.atomic import atomic_write
from edgegrasp.utils.package_files import package_path

IMAGE_CHECKPOINT_KIND = "edgegrasp-image-encoder"
IMAGE_CHECKPOINT_FORMAT = 2
"""The newest format (a conv encoder's); a ViT is written as :data:`VIT_CHECKPOINT_FORMAT`."""
VIT_CHECKPOINT_FORMAT = 1
READABLE_FORMATS = (VIT_CHECKPOINT_FORMAT, IMAGE_CHECKPOINT_FORMAT)
ENCODER_STATE_KEYS = {"vit": "vit", "conv": "conv"}
"""``image.kind`` → the key of the encoder's state dict in the file."""
IMAGE_CHECKPOINT_SUFFIX = ".pt"
"""A ``image.pretrained`` value ending in this (and naming a file) is read as one of these files."""
SHIPPED_ENCODER_PREFIX = "edgegrasp:"
"""``image.pretrained`` = this + NAME: the shipped encoder ``edgegrasp/assets/encoders/NAME.pt``."""
SHIPPED_ENCODER_DIR = ("assets", "encoders")
"""Where shipped encoders live, relative to the installed ``edgegrasp`` package."""
ARCHITECTURE_FIELDS = ("hidden_size", "num_layers", "num_heads", "mlp_ratio", "patch_size")
"""The ViT fields a model's config must share with the file it loads."""
CONV_ARCHITECTURE_FIELDS = ("hidden_size", "conv_widths", "conv_blocks", "intermediate_layers")
"""The conv encoder's (its projections are made for the ``intermediate_layers`` stages, so those too)."""
INPUT_FIELDS = (
    "image_height",
    "image_width",
    "image_channels",
    "image_mean",
    "image_std",
    "depth_channel_scale",
)
"""The input fields a model must share with the file (the encoder only knows images made this way)."""


def is_image_checkpoint(name_or_path: str | None) -> bool:
    """True when ``image.pretrained`` names a file of this format (by suffix) or a shipped encoder (by
    :data:`SHIPPED_ENCODER_PREFIX`); a hub name or a ``save_pretrained`` folder is not."""
    if not name_or_path:
        return False
    name = str(name_or_path)
    return name.startswith(SHIPPED_ENCODER_PREFIX) or name.endswith(IMAGE_CHECKPOINT_SUFFIX)


def shipped_encoder_dir() -> Path:
    """The folder of the encoders shipped in this installation (it may not exist)."""
    return package_path(*SHIPPED_ENCODER_DIR)


def shipped_encoders() -> list[str]:
    """The ``edgegrasp:NAME`` names of the encoders shipped in this installation, sorted."""
    folder = shipped_encoder_dir()
    if not folder.is_dir():
        return []
    return sorted(SHIPPED_ENCODER_PREFIX + p.stem for p in folder.glob("*" + IMAGE_CHECKPOINT_SUFFIX))


def resolve_image_checkpoint(name_or_path: str | Path) -> Path:
    """The file an ``image.pretrained`` value names: ``edgegrasp:NAME`` → the shipped ``NAME.pt``, else
    the path itself.

    Raises:
        FileNotFoundError: the file does not exist (for a shipped name, the message lists the shipped ones).
    """
    name = str(name_or_path)
    if name.startswith(SHIPPED_ENCODER_PREFIX):
        stem = name[len(SHIPPED_ENCODER_PREFIX):]
        path = shipped_encoder_dir() / (stem + IMAGE_CHECKPOINT_SUFFIX)
        if not stem or "/" in stem or "\\" in stem or not path.is_file():
            raise FileNotFoundError(
                f"image.pretrained={name!r}: no such shipped encoder; shipped: {shipped_encoders() or 'none'}"
            )
        return path
    path = Path(name_or_path)
    if not path.is_file():
        raise FileNotFoundError(f"image.pretrained: image-encoder checkpoint not found: {path}")
    return path


def encoder_kind(payload: dict[str, Any]) -> str:
    """The ``image.kind`` of a read checkpoint (``vit`` for a format-1 file, which has none)."""
    return payload["image"].get("kind", "vit")


def encoder_state(payload: dict[str, Any]) -> dict[str, torch.Tensor]:
    """The encoder's state dict in a read checkpoint, whichever its kind."""
    return payload[ENCODER_STATE_KEYS[encoder_kind(payload)]]


def save_image_checkpoint(
    path: str | Path,
    image: ImageEncoderConfig,
    inputs: InputConfig,
    encoder_state: dict[str, torch.Tensor],
    graspable_state: dict[str, torch.Tensor],
    graspable_shape: dict[str, int],
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write an image-encoder checkpoint atomically (``encoder_state``: the ViT's or the conv encoder's
    state dict, as ``image.kind`` says)."""
    if image.kind == "vit":  # format 1, as written before the format knew another kind
        fmt = VIT_CHECKPOINT_FORMAT
        fields = {k: getattr(image, k) for k in (*ARCHITECTURE_FIELDS, "intermediate_layers")}
    else:
        fmt = IMAGE_CHECKPOINT_FORMAT
        fields = {k: _plain(getattr(image, k)) for k in ("kind", *CONV_ARCHITECTURE_FIELDS)}
    payload = {
        "kind": IMAGE_CHECKPOINT_KIND,
        "format": fmt,
        "image": fields,
        "input": {k: _plain(v) for k, v in asdict(inputs).items() if k in INPUT_FIELDS},
        ENCODER_STATE_KEYS[image.kind]: encoder_state,
        "graspable_head": {"state_dict": graspable_state, **graspable_shape},
        **(extra or {}),
    }
    with atomic_write(path, "wb") as f:
        torch.save(payload, f)
    return Path(path)


def read_image_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checked dict of an image-encoder checkpoint.

    Args:
        path: a file, or a shipped encoder's ``edgegrasp:NAME`` (:func:`resolve_image_checkpoint`).
    Raises:
        FileNotFoundError: no such file.
        InputError: not an image-encoder checkpoint, or another format version.
    """
    path = resolve_image_checkpoint(path)
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("kind") != IMAGE_CHECKPOINT_KIND:
        raise InputError(
            f"image.pretrained={str(path)!r}: not an image-encoder checkpoint of `edgegrasp pretrain` "
            f"(a full model checkpoint goes to --checkpoint or loop.init_checkpoint)"
        )
    if payload.get("format") not in READABLE_FORMATS:
        raise InputError(
            f"{path}: image checkpoint format {payload.get('format')}, this version reads "
            f"{' and '.join(map(str, READABLE_FORMATS))}"
        )
    return payload


def _plain(value):
    """Tuples as lists (what the file stores and compares)."""
    return list(value) if isinstance(value, tuple) else value


def check_compatible(
    payload: dict[str, Any], image: ImageEncoderConfig, inputs: InputConfig, where: str
) -> None:
    """Raise :class:`InputError` naming every architecture or input field that differs (another encoder
    kind is named alone among the architecture fields: the others are not comparable)."""
    kind = encoder_kind(payload)
    if kind != image.kind:
        wrong = [f"image.kind: config {image.kind}, file {kind}"]
    else:
        fields = ARCHITECTURE_FIELDS if kind == "vit" else CONV_ARCHITECTURE_FIELDS
        wrong = [
            f"image.{k}: config {_plain(getattr(image, k))}, file {payload['image'][k]}"
            for k in fields
            if _plain(getattr(image, k)) != payload["image"][k]
        ]
    for k in INPUT_FIELDS:
        mine = _plain(getattr(inputs, k))
        if mine != payload["input"][k]:
            wrong.append(f"input.{k}: config {mine}, file {payload['input'][k]}")
    if wrong:
        raise InputError(f"image.pretrained={where!r} does not fit this model: " + "; ".join(wrong))
