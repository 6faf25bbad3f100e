"""Training checkpoints: a model checkpoint (weights + resolved model config, loadable by
:func:`edgegrasp.models.checkpoint.load_checkpoint`) plus what resuming needs.

Extra keys: ``train_config`` (the resolved :class:`TrainConfig` as a dict), ``optimizer``,
``scheduler``, ``scaler`` (AMP), ``state`` (epoch, global step, steps done in the current epoch) and
``rng`` (torch, CUDA, numpy and Python generator states).
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from edgegrasp.errors import EdgeGraspError, InputError
from edgegrasp.models.checkpoint import read_checkpoint, save_checkpoint
from edgegrasp.train.config import TrainConfig, resolve_train_config
from edgegrasp.utils.config import config_to_dict

LAST = "last.pt"
"""Checkpoint rewritten every epoch, every ``loop.checkpoint_every_steps`` and on interrupt."""


@dataclass
class TrainState:
    """Where training is.

    Attributes:
        epoch: the current epoch (0-based); equals the number of finished epochs at an epoch boundary.
        step: optimiser steps done in total.
        epoch_step: optimiser steps done in the current epoch (0 at an epoch boundary).
        loss_sums: sum of each loss term over the current epoch's steps so far (its ``epoch/*`` means
            are these over ``epoch_step``): a run resumed part-way through an epoch logs the same
            epoch averages as one never stopped. Empty at an epoch boundary and in older checkpoints.
        diagnostic_sums: the same for the task's diagnostics.
        num_threads: torch's intra-op CPU threads the run computed with (0: not recorded, older
            checkpoints). CPU kernels split their sums by thread, so another count rounds differently
            (~1e-6 after a step of the tiny model); a resume takes this count (see ``edgegrasp.train.run``).
    """

    epoch: int = 0
    step: int = 0
    epoch_step: int = 0
    loss_sums: dict[str, float] = field(default_factory=dict)
    diagnostic_sums: dict[str, float] = field(default_factory=dict)
    num_threads: int = 0


def epoch_checkpoint_name(epoch: int) -> str:
    """``epoch_NNN.pt`` for the checkpoint written after finishing epoch ``epoch`` (0-based)."""
    return f"epoch_{epoch:03d}.pt"


def rng_state() -> dict[str, Any]:
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save_training_checkpoint(
    path: str | Path, model, optimizer, scheduler, scaler, state: TrainState, cfg: TrainConfig
) -> Path:
    """Write everything needed to resume (atomically)."""
    extra = {
        "train_config": config_to_dict(cfg),
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        "scaler": scaler.state_dict(),
        "state": asdict(state),
        "rng": rng_state(),
    }
    return save_checkpoint(path, model, extra=extra)


TRAINING_KEYS = ("train_config", "optimizer", "scheduler", "scaler", "state", "rng")
"""What a training checkpoint holds beyond a model checkpoint's keys."""


def read_training_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """The raw dict of a training checkpoint.

    Raises:
        InputError: the file cannot be read as a checkpoint (truncated by a full disk, copied in part,
            another format: torch's own message, named after the file) or lacks a training key; for a
            run's ``last.pt`` the message names the epoch checkpoints beside it that could replace it.
    """
    path = Path(path)
    try:
        payload = read_checkpoint(path, map_location)
    except (EdgeGraspError, FileNotFoundError) as exc:
        raise InputError(f"{exc}{_replacements(path)}") from exc
    except Exception as exc:  # torch.load / zip / pickle errors of a damaged file: name the file
        raise InputError(
            f"{path}: cannot be read as a training checkpoint ({unreadable_reason(exc)}){_replacements(path)}"
        ) from exc
    missing = [key for key in TRAINING_KEYS if key not in payload]
    if missing:
        raise InputError(f"{path}: a model checkpoint, not a training checkpoint (no {', '.join(missing)})")
    return payload


def unreadable_reason(exc: BaseException) -> str:
    """``"Type: first line"`` of the error torch.load / zip / pickle raised on a damaged file (200 chars)."""
    first = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {first[:200]}"


def _replacements(path: Path) -> str:
    """For a damaged ``last.pt``: the epoch checkpoints beside it, newest first (copy one to last.pt)."""
    if path.name != LAST:
        return ""
    epochs = sorted(path.parent.glob("epoch_*.pt"), reverse=True)
    if not epochs:
        return ""
    names = ", ".join(p.name for p in epochs[:3])
    return f"; to resume from the end of an earlier epoch, copy one of {names} to {path}"


def load_training_checkpoint(
    path: str | Path, model, optimizer, scheduler, scaler, map_location: str | torch.device = "cpu"
) -> TrainState:
    """Restore model, optimiser, scheduler, AMP scaler and RNG states; returns the training state."""
    payload = read_training_checkpoint(path, map_location)
    module = model.module if hasattr(model, "module") else model
    module.load_state_dict(payload["state_dict"], strict=True)
    optimizer.load_state_dict(payload["optimizer"])
    scheduler.load_state_dict(payload["scheduler"])
    scaler.load_state_dict(payload["scaler"])
    set_rng_state(payload["rng"])
    return TrainState(**payload["state"])


def checkpoint_train_config(path: str | Path) -> TrainConfig:
    """The resolved training config stored in a training checkpoint."""
    return resolve_train_config(read_training_checkpoint(path)["train_config"])
