"""``fit``: a whole training run in a run folder, resumable, single process or DDP under ``torchrun``.

Run folder layout::

    RUN/config.yaml                 resolved TrainConfig (also inside every checkpoint)
    RUN/checkpoints/last.pt         every epoch, every loop.checkpoint_every_steps, and on interrupt
    RUN/checkpoints/epoch_NNN.pt    after each finished epoch (NNN = 0-based epoch)
    RUN/scalars.csv                 step,epoch,tag,value (train/*, epoch/*, val/<split>/*)
    RUN/tensorboard/                the same scalars, when tensorboard is installed
    RUN/loss_curve.png              training loss terms over steps
    RUN/val/epoch_NNN/              grasp dump, per-split eval reports, summary.json
"""

from __future__ import annotations

import io
import json
import logging
import os
import random
import signal
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from edgegrasp.errors import InputError
from edgegrasp.models.build import build_model
from edgegrasp.train.checkpoint import (
    LAST,
    TrainState,
    checkpoint_train_config,
    epoch_checkpoint_name,
    load_training_checkpoint,
    save_training_checkpoint,
)
from edgegrasp.train.config import TrainConfig
from edgegrasp.train.dataset import GraspNetTrainDataset
from edgegrasp.train.loop import CSV_NAME, EpochSampler, ScalarLog, train_one_epoch, validate
from edgegrasp.train.samples import collate_samples
from edgegrasp.train.task import GraspTask
from edgegrasp.utils.atomic import write_bytes_atomic, write_text_atomic
from edgegrasp.utils.config import apply_overrides, dump_yaml

log = logging.getLogger(__name__)

CHECKPOINT_DIR = "checkpoints"
LOSS_CURVE = "loss_curve.png"
CURVE_SMOOTHING_STEPS = 20
"""Window (steps) of the moving average drawn over the raw training loss."""


@dataclass(frozen=True)
class DistInfo:
    """This process's place in a ``torchrun`` job (world size 1 without one)."""

    rank: int = 0
    local_rank: int = 0
    world_size: int = 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


@dataclass
class FitResult:
    """What a run produced: the final state, the last checkpoint and the validation results per epoch."""

    run_dir: Path
    state: TrainState
    last_checkpoint: Path
    validation: dict[int, dict[str, dict]] = field(default_factory=dict)
    epoch_losses: dict[int, dict[str, float]] = field(default_factory=dict)


def init_distributed() -> DistInfo:
    """Join the process group when ``WORLD_SIZE`` > 1 (set by ``torchrun``)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    import torch.distributed as dist

    backend = "nccl" if torch.cuda.is_available() else "gloo"
    dist.init_process_group(backend)
    info = DistInfo(dist.get_rank(), int(os.environ.get("LOCAL_RANK", "0")), dist.get_world_size())
    if torch.cuda.is_available():
        torch.cuda.set_device(info.local_rank)
    return info


def pick_device(dist: DistInfo, device: str | None) -> torch.device:
    if device:
        return torch.device(device)
    return torch.device(f"cuda:{dist.local_rank}") if torch.cuda.is_available() else torch.device("cpu")


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def plot_loss_curve(csv_path: Path, png_path: Path) -> Path | None:
    """Draw the ``train/*`` terms of the scalars CSV over steps (log scale) into a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series: dict[str, list[tuple[int, float]]] = {}
    with csv_path.open() as f:
        next(f, None)
        for line in f:
            step, _, tag, value = line.rstrip("\n").split(",")
            if tag.startswith("train/") and tag not in ("train/lr", "train/seeds_valid"):
                series.setdefault(tag[len("train/") :], []).append((int(step), float(value)))
    if not series:
        return None
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, points in sorted(series.items()):
        steps, values = np.array(points).T
        if name == "loss":
            ax.plot(steps, values, color="0.75", lw=0.8, label="loss (raw)")
            k = min(CURVE_SMOOTHING_STEPS, len(values))
            smooth = np.convolve(values, np.ones(k) / k, mode="valid")
            ax.plot(steps[k - 1 :], smooth, color="k", lw=2, label=f"loss ({k}-step mean)")
        else:
            ax.plot(steps, values, lw=1, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss term (unweighted; total weighted)")
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    buffer = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buffer, format="png", dpi=120)
    plt.close(fig)
    return write_bytes_atomic(png_path, buffer.getvalue())


def resolve_run_config(
    cfg: TrainConfig | None, run_dir: Path, resume: bool, overrides: list[str]
) -> TrainConfig:
    """The config of a run: on ``resume`` the one stored in ``last.pt`` (plus ``overrides``), else ``cfg``.

    Raises:
        InputError: resuming without a checkpoint, or starting over an existing run.
    """
    last = run_dir / CHECKPOINT_DIR / LAST
    if resume:
        if not last.is_file():
            raise InputError(f"--resume: no checkpoint at {last}")
        return apply_overrides(checkpoint_train_config(last), overrides)
    if last.exists():
        raise InputError(f"{run_dir} already holds a run ({last}); pass --resume or choose another --out")
    if cfg is None:
        raise InputError("no training config given")
    return cfg


def fit(
    cfg: TrainConfig,
    dataset_root: str | Path,
    run_dir: str | Path,
    resume: bool = False,
    device: str | None = None,
    progress: bool = True,
) -> FitResult:
    """Train ``cfg`` on the dataset at ``dataset_root`` into ``run_dir`` (see the module docstring).

    Args:
        cfg: resolved training config (on ``resume`` pass the checkpoint's, see :func:`resolve_run_config`).
        dataset_root: GraspNet-layout dataset.
        run_dir: run folder.
        resume: continue from ``run_dir/checkpoints/last.pt`` (same epoch and step, same sampling).
        device: ``cpu`` / ``cuda[:N]``; None picks CUDA when available.
        progress: tqdm bars.
    """
    run_dir = Path(run_dir)
    dist = init_distributed()
    dev = pick_device(dist, device)
    seed_everything(cfg.loop.seed + dist.rank)
    if cfg.loop.num_threads:
        torch.set_num_threads(cfg.loop.num_threads)
    ckpt_dir = run_dir / CHECKPOINT_DIR
    last = ckpt_dir / LAST
    if dist.is_main:
        write_text_atomic(run_dir / "config.yaml", dump_yaml(cfg))

    train_set = GraspNetTrainDataset(
        dataset_root,
        cfg,
        cfg.data.train_split,
        augment=cfg.augment.enabled,
        max_frames=cfg.data.max_train_frames,
    )
    sampler = EpochSampler(
        len(train_set), cfg.loop.seed, shuffle=True, rank=dist.rank, world_size=dist.world_size
    )
    loader = DataLoader(
        train_set,
        batch_size=cfg.optim.batch_size,
        sampler=sampler,
        num_workers=cfg.data.num_workers,
        collate_fn=collate_samples,
    )
    model = build_model(cfg.model)
    if cfg.loop.init_checkpoint and not resume:
        from edgegrasp.train.warm_start import warm_start

        warm_start(model, cfg.loop.init_checkpoint)
    model = model.to(dev)
    task = GraspTask(model, cfg).to(dev)
    wrapped = task
    if dist.world_size > 1:
        from torch.nn.parallel import DistributedDataParallel

        wrapped = DistributedDataParallel(
            task, device_ids=[dist.local_rank] if dev.type == "cuda" else None, find_unused_parameters=True
        )
    params = [p for p in task.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=cfg.optim.lr, weight_decay=cfg.optim.weight_decay)
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=cfg.optim.lr_decay)
    scaler = torch.amp.GradScaler("cuda", enabled=cfg.loop.amp and dev.type == "cuda")
    state = TrainState()
    if resume:
        state = load_training_checkpoint(last, model, optimizer, scheduler, scaler, map_location=dev)
        log.info("resumed %s at epoch %d, step %d", last, state.epoch, state.step)
    scalars = ScalarLog(run_dir, enabled=dist.is_main)
    result = FitResult(run_dir, state, last)

    def save_last() -> None:
        if dist.is_main:
            save_training_checkpoint(last, model, optimizer, scheduler, scaler, state, cfg)

    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)  # a batch scheduler's stop = Ctrl-C
    try:
        while state.epoch < cfg.optim.epochs:
            train_set.set_epoch(state.epoch)
            sampler.set_epoch(state.epoch, start=state.epoch_step * cfg.optim.batch_size)
            task.teacher_masks = state.epoch < cfg.loop.teacher_masks_epochs
            means = train_one_epoch(
                wrapped,
                loader,
                optimizer,
                scaler,
                dev,
                state,
                cfg,
                scalars,
                on_checkpoint=save_last,
                progress=progress and dist.is_main,
            )
            finished = state.epoch
            scheduler.step()
            state.epoch, state.epoch_step = finished + 1, 0
            result.epoch_losses[finished] = means
            if not dist.is_main:
                continue
            scalars.write(state.step, finished, {f"epoch/{k}": v for k, v in means.items()})
            save_last()
            save_training_checkpoint(
                ckpt_dir / epoch_checkpoint_name(finished), model, optimizer, scheduler, scaler, state, cfg
            )
            plot_loss_curve(run_dir / CSV_NAME, run_dir / LOSS_CURVE)
            if cfg.data.val_splits and cfg.loop.val_every and (finished + 1) % cfg.loop.val_every == 0:
                out = run_dir / "val" / f"epoch_{finished:03d}"
                aps = validate(model, dataset_root, cfg, out, dev, progress=progress)
                write_text_atomic(out / "summary.json", json.dumps(aps, indent=1) + "\n")
                result.validation[finished] = aps
                scalars.write(
                    state.step,
                    finished,
                    {f"val/{s}/{k}": v for s, r in aps.items() for k, v in r.items() if isinstance(v, float)},
                )
    except KeyboardInterrupt:
        log.warning("interrupted at epoch %d step %d; saving %s", state.epoch, state.step, last)
        save_last()
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
        scalars.close()
        if dist.world_size > 1:
            import torch.distributed as tdist

            tdist.destroy_process_group()
    return result
