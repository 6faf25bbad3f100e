"""Which checkpoint and which device a :class:`~edgegrasp.predict.predictor.GraspPredictor` loads: the
shipped default checkpoint (``edgegrasp/assets/checkpoints/edgegrasp_small.pt``) when none is named, and a
device name (``cpu``, ``cuda``, ``cuda:N``, ``auto``) checked against this machine.
"""

from __future__ import annotations

from pathlib import Path

import torch

from edgegrasp.errors import DatasetError, InputError
from edgegrasp.utils.package_files import package_path

DEFAULT_CHECKPOINT_NAME = "edgegrasp_small.pt"
"""File name of the shipped checkpoint inside ``edgegrasp/assets/checkpoints/``."""
DEFAULT_CHECKPOINT_PARTS = ("assets", "checkpoints", DEFAULT_CHECKPOINT_NAME)
"""Its location relative to the installed ``edgegrasp`` package."""
AUTO_DEVICE = "auto"
"""Device name meaning "CUDA when available, else the CPU"."""


class CheckpointNotShippedError(DatasetError):
    """The default checkpoint is not inside this installation of the package."""


def default_checkpoint_path() -> Path:
    """Where the shipped checkpoint lives in this installation (it may not exist yet)."""
    return package_path(*DEFAULT_CHECKPOINT_PARTS)


def resolve_checkpoint(path: str | Path | None = None) -> Path:
    """``path``, or the shipped default checkpoint when None.

    Raises:
        CheckpointNotShippedError: ``path`` is None and no default checkpoint is installed.
        FileNotFoundError: ``path`` does not exist.
    """
    if path is None:
        default = default_checkpoint_path()
        if not default.is_file():
            raise CheckpointNotShippedError(
                f"the default checkpoint {DEFAULT_CHECKPOINT_NAME} is not shipped in this installation yet "
                f"(expected at {default}). Train one: `edgegrasp synth DATA --preset small`, "
                "`edgegrasp train --config small --dataset DATA --out RUN`, then pass "
                "--checkpoint RUN/checkpoints/last.pt (or GraspPredictor.from_checkpoint(PATH)), or install "
                "it as the default with `python scripts/ship_checkpoint.py RUN/checkpoints/last.pt`"
            )
        return default
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    return path


def resolve_device(device: str | torch.device) -> torch.device:
    """``"cpu"``, ``"cuda"``, ``"cuda:1"``, ``"auto"`` → a torch device that exists here.

    Raises:
        InputError: unknown name, or CUDA asked for but not available.
    """
    if str(device) == AUTO_DEVICE:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise InputError(f"unknown device {device!r} (use 'cpu', 'cuda', 'cuda:N' or 'auto')") from exc
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise InputError(f"device {device!r} asked for, but this torch has no usable CUDA; use 'cpu'")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise InputError(f"device {device!r}: only {torch.cuda.device_count()} CUDA device(s) present")
    elif dev.type != "cpu":
        raise InputError(f"device {device!r}: only 'cpu' and 'cuda' devices are supported")
    return dev


__all__ = [
    "AUTO_DEVICE",
    "DEFAULT_CHECKPOINT_NAME",
    "DEFAULT_CHECKPOINT_PARTS",
    "CheckpointNotShippedError",
    "default_checkpoint_path",
    "resolve_checkpoint",
    "resolve_device",
]
