"""The training loop: ``train_one_epoch`` and ``validate`` (shaped after torchvision's detection engine).

AMP on CUDA, a stop on a non-finite loss (naming the step and the terms), a tqdm bar showing the loss
terms, scalars to a CSV file (long format: ``step,epoch,tag,value``) and to TensorBoard when it is
importable. Validation dumps predicted grasps for the held-out splits and scores them with the GraspNet
AP of :mod:`edgegrasp.eval`.
"""

from __future__ import annotations

import csv
import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Sampler
from tqdm import tqdm

from edgegrasp.errors import EdgeGraspError
from edgegrasp.train.checkpoint import TrainState, set_rng_state
from edgegrasp.train.config import TrainConfig
from edgegrasp.train.samples import TrainBatch
from edgegrasp.train.task import DIAGNOSTICS

log = logging.getLogger(__name__)

LOSS_KEY = "loss"
"""Key of the total loss in the task's output."""
NOT_LOSS_TAGS = ("train/lr", *(f"train/{name}" for name in DIAGNOSTICS))
"""``train/*`` scalars that are not loss terms: the learning rate and the task's diagnostics."""
STEP_TIME_TAG = "time/step_s"
"""Scalar written every step: wall seconds from the end of the previous step (or the epoch's start) to
the end of this one, waiting for data included (``benchmarks/bench_train_step.py`` takes its median)."""
CSV_NAME = "scalars.csv"
TENSORBOARD_DIR = "tensorboard"


class NonFiniteLossError(EdgeGraspError):
    """Training stopped because the loss became NaN or infinite."""


class EpochSampler(Sampler[int]):
    """A seeded per-epoch permutation, split across DDP ranks, that can start part-way (for resuming).

    Args:
        size: dataset length.
        seed: base seed; epoch ``e`` shuffles with ``(seed, e)``.
        shuffle: permute (training) or keep the order.
        rank, world_size: this process's share (every ``world_size``-th index from ``rank``).
    """

    def __init__(
        self, size: int, seed: int, shuffle: bool = True, rank: int = 0, world_size: int = 1
    ) -> None:
        self.size, self.seed, self.shuffle = size, seed, shuffle
        self.rank, self.world_size = rank, world_size
        self.epoch, self.start = 0, 0

    def set_epoch(self, epoch: int, start: int = 0) -> None:
        """Use epoch ``epoch``'s order and skip its first ``start`` indices of this rank."""
        self.epoch, self.start = epoch, start

    def indices(self) -> list[int]:
        order = (
            np.random.default_rng([self.seed, self.epoch]).permutation(self.size)
            if self.shuffle
            else np.arange(self.size)
        )
        per_rank = math.ceil(self.size / self.world_size)
        padded = np.resize(order, per_rank * self.world_size)  # equal shares (DDP needs equal step counts)
        return padded[self.rank :: self.world_size].tolist()

    def __iter__(self) -> Iterator[int]:
        return iter(self.indices()[self.start :])

    def __len__(self) -> int:
        return max(len(self.indices()) - self.start, 0)


class ScalarLog:
    """Scalars to ``RUN/scalars.csv`` (appended, flushed per write) and TensorBoard if available."""

    def __init__(self, run_dir: Path, enabled: bool = True) -> None:
        self.enabled = enabled
        self.path = run_dir / CSV_NAME
        self.tb = None
        if not enabled:
            return
        new = not self.path.exists()
        self._file = self.path.open("a", newline="")
        self._csv = csv.writer(self._file)
        if new:
            self._csv.writerow(["step", "epoch", "tag", "value"])
        try:
            from torch.utils.tensorboard import SummaryWriter  # optional: needs the tensorboard package

            self.tb = SummaryWriter(str(run_dir / TENSORBOARD_DIR))
        except ImportError:
            log.info("tensorboard is not installed; scalars go to %s only", self.path)

    def write(self, step: int, epoch: int, scalars: dict[str, float]) -> None:
        if not self.enabled:
            return
        for tag, value in scalars.items():
            self._csv.writerow([step, epoch, tag, f"{value:.6g}"])
            if self.tb is not None:
                self.tb.add_scalar(tag, value, step)
        self._file.flush()

    def close(self) -> None:
        if self.enabled:
            self._file.close()
            if self.tb is not None:
                self.tb.close()


def _scalars(out: dict[str, torch.Tensor]) -> dict[str, float]:
    return {k: float(v.detach()) for k, v in out.items()}


@dataclass
class EpochOutcome:
    """What :func:`train_one_epoch` did.

    Attributes:
        losses: mean of each loss term over the steps run (``loss`` = the weighted total).
        diagnostics: mean of each of the task's diagnostics (:data:`edgegrasp.train.task.DIAGNOSTICS`).
        complete: the epoch reached its end (False: stopped part-way by ``should_stop``).
    """

    losses: dict[str, float]
    diagnostics: dict[str, float]
    complete: bool


class _Means:
    """Running sums of per-step scalars (``sums`` over ``count`` steps: a resumed epoch's so far)."""

    def __init__(self, sums: dict[str, float] | None = None, count: int = 0) -> None:
        self.sums: dict[str, float] = dict(sums or {})
        self.count = count if self.sums else 0

    def add(self, values: dict[str, float]) -> None:
        self.count += 1
        for k, v in values.items():
            self.sums[k] = self.sums.get(k, 0.0) + v

    def means(self) -> dict[str, float]:
        return {k: v / max(self.count, 1) for k, v in self.sums.items()}


def _optimiser_step(task, optimizer, scaler, loss: torch.Tensor, grad_clip_norm: float) -> None:
    optimizer.zero_grad(set_to_none=True)
    scaler.scale(loss).backward()
    if grad_clip_norm > 0:
        scaler.unscale_(optimizer)
        torch.nn.utils.clip_grad_norm_(task.parameters(), grad_clip_norm)
    scaler.step(optimizer)
    scaler.update()


def _check_finite(loss: torch.Tensor, out: dict[str, torch.Tensor], state: TrainState, batch) -> None:
    if not torch.isfinite(loss):
        terms = ", ".join(f"{k}={v:.4g}" for k, v in _scalars(out).items())
        raise NonFiniteLossError(
            f"non-finite loss at step {state.step} (epoch {state.epoch}, "
            f"frames {list(batch.frames)}): {terms}"
        )


def epoch_end_step(state: TrainState, loader, cfg: TrainConfig) -> int:
    """The ``epoch_step`` at which the current epoch ends (its loader runs out, or the step limit)."""
    end = state.epoch_step + len(loader)
    return min(end, cfg.loop.max_steps_per_epoch) if cfg.loop.max_steps_per_epoch else end


def _train_step(
    task, batch: TrainBatch, optimizer, scaler, device, state: TrainState, cfg: TrainConfig
) -> tuple[dict[str, float], dict[str, float]]:
    """One optimiser step on ``batch`` (AMP on CUDA), counted in ``state``: (loss terms, diagnostics).

    Raises:
        NonFiniteLossError: the total loss is NaN or infinite (nothing is stepped with it).
    """
    batch = batch.to(device)
    amp = cfg.loop.amp and device.type == "cuda"
    with torch.autocast(device_type=device.type, dtype=torch.float16, enabled=amp):
        out, diag = task(batch, with_diagnostics=True)
    loss = out[LOSS_KEY]
    _check_finite(loss, out, state, batch)
    _optimiser_step(task, optimizer, scaler, loss, cfg.optim.grad_clip_norm)
    state.step += 1
    state.epoch_step += 1
    return _scalars(out), _scalars(diag)


def _log_step(
    scalars: ScalarLog,
    state: TrainState,
    cfg: TrainConfig,
    lr: float,
    seconds: float,
    values: dict[str, float],
) -> None:
    """The step's time every step; its loss terms, diagnostics and learning rate every ``loop.log_every``."""
    scalars.write(state.step, state.epoch, {STEP_TIME_TAG: seconds})
    if state.step % cfg.loop.log_every == 0:
        logged = {f"train/{k}": v for k, v in values.items()} | {"train/lr": lr}
        scalars.write(state.step, state.epoch, logged)


def _epoch_batches(loader, state: TrainState, end: int, progress: bool, restore_rng: dict | None) -> tqdm:
    """The epoch's batches behind a progress bar; ``restore_rng`` is set once the loader's iterator exists
    (making it draws the loader's base seed from torch's generator)."""
    batches = iter(loader)
    if restore_rng is not None:
        set_rng_state(restore_rng)
    return tqdm(
        batches,
        desc=f"epoch {state.epoch}",
        unit="step",
        disable=not progress,
        initial=state.epoch_step,
        total=end,
    )


def train_one_epoch(
    task: torch.nn.Module,
    loader,
    optimizer: torch.optim.Optimizer,
    scaler: torch.amp.GradScaler,
    device: torch.device,
    state: TrainState,
    cfg: TrainConfig,
    scalars: ScalarLog,
    on_checkpoint: Callable[[], None] | None = None,
    progress: bool = True,
    should_stop: Callable[[], bool] | None = None,
    restore_rng: dict[str, Any] | None = None,
) -> EpochOutcome:
    """One pass over ``loader`` (from ``state.epoch_step`` on); updates ``state``.

    Args:
        task: the :class:`edgegrasp.train.task.GraspTask` (possibly DDP-wrapped).
        on_checkpoint: called every ``loop.checkpoint_every_steps`` steps (saves ``last.pt``).
        should_stop: asked after every step that does not end the epoch; True stops there (a step
            boundary: optimiser, scaler, counters and RNG states agree).
        restore_rng: RNG states (:func:`edgegrasp.train.checkpoint.rng_state`) to set once the loader's
            iterator exists. Resuming part-way through an epoch passes the checkpoint's: the loader draws
            its base seed from torch's generator when its iterator is made, which the checkpointed run
            did at the start of the epoch, before the states were saved.
    Raises:
        NonFiniteLossError: the total loss is NaN or infinite (nothing is stepped with it).
    """
    task.train()
    # the steps of this epoch run before a resume count in its averages (``TrainState.loss_sums``)
    losses = _Means(state.loss_sums, state.epoch_step)
    diagnostics = _Means(state.diagnostic_sums, state.epoch_step)
    end = epoch_end_step(state, loader, cfg)
    bar = _epoch_batches(loader, state, end, progress, restore_rng)
    complete = state.epoch_step >= end
    last_step_end = time.perf_counter()
    for batch in [] if complete else bar:
        values, diag_values = _train_step(task, batch, optimizer, scaler, device, state, cfg)
        losses.add(values)
        diagnostics.add(diag_values)
        state.loss_sums, state.diagnostic_sums = dict(losses.sums), dict(diagnostics.sums)
        bar.set_postfix({k: f"{v:.3g}" for k, v in values.items()})
        now = time.perf_counter()
        lr = optimizer.param_groups[0]["lr"]
        _log_step(scalars, state, cfg, lr, now - last_step_end, values | diag_values)
        last_step_end = now
        every = cfg.loop.checkpoint_every_steps
        if on_checkpoint is not None and every and state.step % every == 0:
            on_checkpoint()
        complete = state.epoch_step >= end
        if complete or (should_stop is not None and should_stop()):
            break
    bar.close()
    return EpochOutcome(losses.means(), diagnostics.means(), complete)


def validate(
    model,
    dataset_root: str | Path,
    cfg: TrainConfig,
    out_dir: Path,
    device: torch.device,
    progress: bool = True,
) -> dict[str, dict]:
    """GraspNet AP of ``model`` on each validation split present on disk.

    Predictions go through :class:`edgegrasp.predict.predictor.GraspPredictor` without the collision filter
    (paper V.A.2: "without any post-processing, such as collision detection"), are dumped in
    graspnetAPI's layout under ``out_dir/dump`` and scored by :func:`edgegrasp.eval.runner.evaluate_dump`.

    Returns:
        ``{split: APSummary.to_dict()}`` (AP, AP0.8, AP0.4, per-μ AP, frames); splits without scenes on
        disk are skipped with a log line.
    """
    from edgegrasp.data.graspnet import GraspNetDataset
    from edgegrasp.eval.runner import evaluate_dump
    from edgegrasp.predict.config import PredictorConfig
    from edgegrasp.predict.dump import dump_split
    from edgegrasp.predict.predictor import GraspPredictor

    dataset = GraspNetDataset(dataset_root, cfg.data.camera)
    splits = dataset.splits()
    on_disk = set(dataset.scenes_on_disk())
    predictor = GraspPredictor(
        model, device=device, config=PredictorConfig(collision_thresh=None, top_k=None)
    )
    results = {}
    for split in cfg.data.val_splits:
        scenes = [s for s in splits.get(split, []) if s in on_disk]
        if not scenes:
            log.info("validation: split %r has no scene on disk; skipped", split)
            continue
        dump_split(
            predictor, dataset, out_dir / "dump", split, scene_ids=scenes, overwrite=True, progress=progress
        )
        report = evaluate_dump(dataset, out_dir / "dump", split, scene_ids=scenes, progress=progress)
        report.save(out_dir / f"{split}.json")
        results[split] = report.summary().to_dict()
    model.train()
    return results
