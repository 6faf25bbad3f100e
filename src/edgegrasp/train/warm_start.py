"""Warm start: a new training run that begins from another checkpoint's weights (``loop.init_checkpoint``).

Used to retrain the shipped model on new data without paying again for what it already learnt (e.g.
``edgegrasp train --config small loop.init_checkpoint=edgegrasp_small.pt``). Only the weights are taken:
the optimiser, schedule, step counter and sampling start fresh. A tensor may differ from the new
model's in one way only: the ViT's patch projection may have gained input channels (``input.image_channels
= rgb_geometry``); those extra input channels start at zero, so the warm-started network computes what
the old one did until training moves them. Every other mismatch (a missing or extra tensor, another
shape) is an error that names the tensors. Keys that an earlier version wrote under another name
(:data:`edgegrasp.models.edgegrasp.LEGACY_KEY_PREFIXES`, e.g. ``gsnet_resnet``'s ``image_cnn.*``) are
renamed first, as :func:`edgegrasp.models.checkpoint.load_checkpoint` does, so old checkpoints warm-start.
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch
from torch import nn

from edgegrasp.errors import EdgeGraspError, InputError
from edgegrasp.models.checkpoint import read_checkpoint
from edgegrasp.models.edgegrasp import renamed_legacy_key
from edgegrasp.train.checkpoint import unreadable_reason

log = logging.getLogger(__name__)

PATCH_PROJECTION_SUFFIX = "embeddings.patch_embeddings.projection.weight"
"""State-dict key ending of the ViT patch projection, (D, C, p, p): the one tensor allowed to grow in C."""


def warm_start(model: nn.Module, path: str | Path) -> list[str]:
    """Load the weights of checkpoint ``path`` into ``model`` in place.

    Args:
        model: the freshly built network.
        path: an edgegrasp model or training checkpoint (``state_dict`` inside).
    Returns:
        the keys whose input channels were extended with zeros.
    Raises:
        InputError: not a checkpoint, or weights that do not fit the model.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"loop.init_checkpoint: checkpoint not found: {path}")
    try:
        stored = read_checkpoint(path)["state_dict"]  # weights_only load, layout and format checked
    except EdgeGraspError as exc:
        raise InputError(f"loop.init_checkpoint: {exc}") from exc
    except Exception as exc:  # torch.load / zip / pickle errors of a damaged file: name the file
        raise InputError(
            f"loop.init_checkpoint {path}: cannot be read as a checkpoint ({unreadable_reason(exc)})"
        ) from exc
    source = {renamed_legacy_key(key): value for key, value in stored.items()}
    renamed = sum(key not in source for key in stored)
    if renamed:
        log.info("warm start from %s: %d tensor(s) renamed from an earlier version's names", path, renamed)
    target = model.state_dict()
    missing = sorted(set(target) - set(source))
    unexpected = sorted(set(source) - set(target))
    if missing or unexpected:
        raise InputError(
            f"loop.init_checkpoint {path}: weights do not fit this model ({len(missing)} missing, e.g. "
            f"{missing[:3]}; {len(unexpected)} unexpected, e.g. {unexpected[:3]})"
        )
    merged, extended = {}, []
    for key, new in target.items():
        old = source[key]
        if old.shape == new.shape:
            merged[key] = old
        elif key.endswith(PATCH_PROJECTION_SUFFIX) and _grows_input_channels(old, new):
            grown = torch.zeros_like(new)
            grown[:, : old.shape[1]] = old
            merged[key] = grown
            extended.append(key)
        else:
            raise InputError(
                f"loop.init_checkpoint {path}: {key} has shape {tuple(old.shape)}, "
                f"the model needs {tuple(new.shape)}"
            )
    model.load_state_dict(merged, strict=True)
    log.info(
        "warm start from %s (%d tensors; input channels added to %s)", path, len(merged), extended or "none"
    )
    return extended


def _grows_input_channels(old: torch.Tensor, new: torch.Tensor) -> bool:
    return (
        old.dim() == new.dim() == 4
        and old.shape[0] == new.shape[0]
        and old.shape[2:] == new.shape[2:]
        and old.shape[1] < new.shape[1]
    )
