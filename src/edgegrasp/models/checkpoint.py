"""Model checkpoints that carry their own resolved config, so loading needs no other flags.

Layout (a ``torch.save`` dict): ``format`` (int), ``model_config`` (the resolved
:class:`EdgeGraspConfig` as a plain dict), ``state_dict`` (every weight, a frozen backbone's included,
so no hub access is needed to load), ``code_version`` (package version, git SHA and dirty flag of the
code that wrote it; absent in files written before it was added), plus whatever the caller adds
(optimiser state, epoch, …).

Files are read with ``torch.load(weights_only=True)``: tensors and plain containers only, no arbitrary
pickled objects, so a checkpoint from elsewhere cannot run code on load. The one non-tensor array a
training checkpoint holds, numpy's RNG state, is allowed explicitly (:data:`NUMPY_RNG_GLOBALS`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from edgegrasp.errors import InputError
from edgegrasp.models.build import build_model
from edgegrasp.models.config import EdgeGraspConfig
from edgegrasp.models.edgegrasp import EdgeGrasp
from edgegrasp.utils.atomic import atomic_write
from edgegrasp.utils.config import config_from_dict, config_to_dict
from edgegrasp.utils.provenance import code_version

CHECKPOINT_FORMAT = 1
"""Version of the checkpoint layout."""
RESERVED_KEYS = ("format", "model_config", "state_dict")
"""Keys every checkpoint has."""
CODE_VERSION_KEY = "code_version"
"""Key of the writing code's version, SHA and dirty flag (written by :func:`save_checkpoint`)."""
_MULTIARRAY = getattr(np, "_core", None) or np.core
NUMPY_RNG_GLOBALS = (_MULTIARRAY.multiarray._reconstruct, np.ndarray, np.dtype, type(np.dtype(np.uint32)))
"""What ``np.random.get_state()`` pickles (an array of uint32), allowed by the ``weights_only`` load."""


def save_checkpoint(path: str | Path, model: EdgeGrasp, extra: dict[str, Any] | None = None) -> Path:
    """Write ``model`` (weights + resolved config) and ``extra`` entries atomically to ``path``."""
    extra = dict(extra or {})
    clash = sorted(set(extra) & {*RESERVED_KEYS, CODE_VERSION_KEY})
    if clash:
        raise InputError(f"save_checkpoint: extra keys {clash} are reserved")
    module = model.module if hasattr(model, "module") else model  # unwrap DistributedDataParallel
    payload = {
        "format": CHECKPOINT_FORMAT,
        "model_config": config_to_dict(module.cfg),
        "state_dict": module.state_dict(),
        CODE_VERSION_KEY: code_version(),
        **extra,
    }
    with atomic_write(path, "wb") as f:
        torch.save(payload, f)
    return Path(path)


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """The raw checkpoint dict, checked for the expected layout."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    with torch.serialization.safe_globals(list(NUMPY_RNG_GLOBALS)):
        payload = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(payload, dict) or any(k not in payload for k in RESERVED_KEYS):
        raise InputError(f"{path}: not an edgegrasp checkpoint (expected keys {list(RESERVED_KEYS)})")
    if payload["format"] != CHECKPOINT_FORMAT:
        raise InputError(
            f"{path}: checkpoint format {payload['format']}, this version reads {CHECKPOINT_FORMAT}"
        )
    return payload


def model_from_checkpoint(payload: dict[str, Any]) -> EdgeGrasp:
    """Rebuild the network of a checkpoint dict (random init of the same architecture, then its weights)."""
    cfg = config_from_dict(EdgeGraspConfig, payload["model_config"])
    model = build_model(cfg, use_pretrained=False)
    model.load_state_dict(payload["state_dict"], strict=True)
    return model


def load_checkpoint(
    path: str | Path, map_location: str | torch.device = "cpu"
) -> tuple[EdgeGrasp, dict[str, Any]]:
    """Load a model in eval mode and the checkpoint dict it came from."""
    payload = read_checkpoint(path, map_location)
    model = model_from_checkpoint(payload).to(map_location)
    return model.eval(), payload
