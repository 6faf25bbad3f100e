"""``fit``: a whole training run in a run folder, resumable, single process or DDP under ``torchrun``.

Run folder layout::

    RUN/config.yaml                 resolved TrainConfig (also inside every checkpoint)
    RUN/checkpoints/last.pt         every epoch, every loop.checkpoint_every_steps, and on interrupt
    RUN/checkpoints/epoch_NNN.pt    after each finished epoch (NNN = 0-based epoch)
    RUN/scalars.csv                 step,epoch,tag,value (train/*, epoch/*, val/<split>/*)
    RUN/tensorboard/                the same scalars, when tensorboard is installed
    RUN/loss_curve.png              training loss terms over steps
    RUN/val/epoch_NNN/              grasp dump, per-split eval reports, summary.json

Ctrl-C (SIGINT) or SIGTERM stops at the next step boundary and saves ``last.pt`` there
(:mod:`edgegrasp.train.interrupt`): ``--resume`` then gives the same weights, optimiser state and
scalars as a run never stopped (the resumed process computes with the thread count the run was
trained with, recorded in ``last.pt``: :func:`match_threads`). A run killed outright (SIGKILL) resumes
from its last checkpoint; the temporary files of the atomic writes it left (``.last.pt.*.tmp``) are
removed at the next start.
"""

from __future__ import annotations

import io
import json
import logging
import os
import random
import signal
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader

from edgegrasp.errors import EdgeGraspError, InputError
from edgegrasp.models.build import build_model
from edgegrasp.models.checkpoint import read_checkpoint
from edgegrasp.train.checkpoint import (
    LAST,
    TrainState,
    checkpoint_train_config,
    epoch_checkpoint_name,
    load_training_checkpoint,
    rng_state,
    save_training_checkpoint,
)
from edgegrasp.train.config import TrainConfig
from edgegrasp.train.dataset import GraspNetTrainDataset, MixedTrainDataset
from edgegrasp.train.interrupt import StopSignals, TrainingInterrupted, signal_name
from edgegrasp.train.loop import (
    CSV_NAME,
    NOT_LOSS_TAGS,
    EpochOutcome,
    EpochSampler,
    ScalarLog,
    train_one_epoch,
    validate,
)
from edgegrasp.train.samples import collate_samples
from edgegrasp.train.task import GraspTask
from edgegrasp.utils.atomic import write_bytes_atomic, write_text_atomic
from edgegrasp.utils.config import apply_overrides, dump_yaml

log = logging.getLogger(__name__)

CHECKPOINT_DIR = "checkpoints"
LOSS_CURVE = "loss_curve.png"
CURVE_SMOOTHING_STEPS = 20
"""Window (steps) of the moving average drawn over the raw training loss."""
STALE_TEMPORARY_GLOB = ".*.*.tmp"
"""Names of :func:`edgegrasp.utils.atomic.atomic_write`'s temporaries (``.NAME.XXXX.tmp``)."""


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
    epoch_diagnostics: dict[int, dict[str, float]] = field(default_factory=dict)

    def summary(self) -> str:
        """One line: the epochs and steps trained and the last checkpoint."""
        return f"trained {self.state.epoch} epoch(s), {self.state.step} steps -> {self.last_checkpoint}"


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
            if tag.startswith("train/") and tag not in NOT_LOSS_TAGS:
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
    cfg: TrainConfig | None, run_dir: Path, resume: bool, overrides: Mapping[str, Any] | Sequence[str] = ()
) -> TrainConfig:
    """The config of a run: on ``resume`` the one stored in ``last.pt`` (plus ``overrides``: a nested
    mapping of typed values or ``a.b=value`` strings), else ``cfg``.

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


def remove_stale_temporaries(run_dir: Path) -> list[Path]:
    """Delete the temporaries of atomic writes that a killed run left (``.NAME.*.tmp``, e.g.
    ``checkpoints/.last.pt.x1y2.tmp`` after SIGKILL) in the run folder and its checkpoints folder."""
    stale = [
        path
        for folder in (run_dir, run_dir / CHECKPOINT_DIR)
        if folder.is_dir()
        for path in sorted(folder.glob(STALE_TEMPORARY_GLOB))
        if path.is_file()
    ]
    for path in stale:
        path.unlink(missing_ok=True)
    if stale:
        log.info(
            "removed %d temporary file(s) left by an interrupted write in %s: %s",
            len(stale),
            run_dir,
            ", ".join(str(p.relative_to(run_dir)) for p in stale),
        )
    return stale


def build_data(
    cfg: TrainConfig, dataset_root: str | Path, dist: DistInfo
) -> tuple[GraspNetTrainDataset | MixedTrainDataset, EpochSampler, DataLoader]:
    """The training frames (of ``dataset_root`` and ``data.extra_train_datasets``), this rank's
    resumable sampler and the loader over them."""

    def frames(root, k: int) -> GraspNetTrainDataset:
        cache_dir = cfg.data.cache_dir
        if k and cache_dir is not None:
            cache_dir = str(Path(cache_dir) / f"extra_{k}")
        return GraspNetTrainDataset(
            root,
            cfg,
            cfg.data.train_split,
            augment=cfg.augment.enabled,
            max_frames=cfg.data.max_train_frames,
            cache_dir=cache_dir,
            seed_key=(k,) if k else (),
        )

    roots = [dataset_root, *cfg.data.extra_train_datasets]
    parts = [frames(root, k) for k, root in enumerate(roots)]
    train_set = parts[0] if len(parts) == 1 else MixedTrainDataset(parts)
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
    return train_set, sampler, loader


def build_task(
    cfg: TrainConfig, dev: torch.device, dist: DistInfo, resume: bool
) -> tuple[torch.nn.Module, GraspTask, torch.nn.Module]:
    """The network (warm-started from ``loop.init_checkpoint`` on a new run), the task around it and
    the module a step calls (the task, or its ``DistributedDataParallel`` wrapper)."""
    model = build_model(cfg.model)
    if cfg.loop.init_checkpoint and not resume:
        from edgegrasp.train.warm_start import warm_start

        warm_start(model, cfg.loop.init_checkpoint)
    model = model.to(dev)
    task = GraspTask(model, cfg).to(dev)
    if dist.world_size == 1:
        return model, task, task
    from torch.nn.parallel import DistributedDataParallel

    wrapped = DistributedDataParallel(
        task, device_ids=[dist.local_rank] if dev.type == "cuda" else None, find_unused_parameters=True
    )
    return model, task, wrapped


def build_optimisation(
    cfg: TrainConfig, task: GraspTask, dev: torch.device
) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LRScheduler, torch.amp.GradScaler]:
    """Adam over the trainable parameters, the per-epoch exponential decay and the AMP scaler."""
    params = [p for p in task.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=cfg.optim.lr, weight_decay=cfg.optim.weight_decay)
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=cfg.optim.lr_decay)
    scaler = torch.amp.GradScaler("cuda", enabled=cfg.loop.amp and dev.type == "cuda")
    return optimizer, scheduler, scaler


def match_threads(state: TrainState, cfg: TrainConfig) -> None:
    """Compute a resumed run with the thread count it was trained with (``TrainState.num_threads``).

    torch's CPU kernels split reductions (convolutions, matrix products, sums) by thread, so the same step
    rounds differently with another thread count: a run stopped in a shell with ``OMP_NUM_THREADS=2`` and
    resumed in one with ``OMP_NUM_THREADS=1`` (or on a machine with other cores) drifted from the
    uninterrupted run by ~1e-6 from the first resumed step (issue 25). Unless ``loop.num_threads`` pins a
    count, the recorded one is set; a pinned count that differs is kept, with a warning.
    """
    recorded, now = state.num_threads, torch.get_num_threads()
    if not recorded or recorded == now:
        return
    if cfg.loop.num_threads:
        log.warning(
            "resuming with loop.num_threads=%d; the run computed with %d thread(s) until step %d: CPU "
            "kernels round differently with another thread count, so the weights will differ slightly "
            "from an uninterrupted run's",
            now,
            recorded,
            state.step,
        )
        return
    torch.set_num_threads(recorded)
    log.info(
        "resuming with the run's %d CPU thread(s) (this process would use %d), so that it computes as the "
        "uninterrupted run did; loop.num_threads=N pins another count",
        recorded,
        now,
    )


def stop_agreed(stop: StopSignals, dist: DistInfo, dev: torch.device) -> bool:
    """Whether any rank was asked to stop (every rank calls this after the same steps: one all-reduce
    under DDP, so that all of them stop at the same step boundary)."""
    if dist.world_size == 1:
        return stop.requested
    import torch.distributed as tdist

    flag = torch.tensor([1.0 if stop.requested else 0.0], device=dev if dev.type == "cuda" else "cpu")
    tdist.all_reduce(flag, op=tdist.ReduceOp.MAX)
    return bool(flag.item())


@dataclass
class TrainingRun:
    """Everything one run holds, and its phases: steps, the end of an epoch, validation."""

    cfg: TrainConfig
    dataset_root: Path
    run_dir: Path
    dist: DistInfo
    device: torch.device
    progress: bool
    train_set: GraspNetTrainDataset | MixedTrainDataset
    sampler: EpochSampler
    loader: DataLoader
    model: torch.nn.Module
    task: GraspTask
    wrapped: torch.nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    scaler: torch.amp.GradScaler
    state: TrainState
    scalars: ScalarLog
    result: FitResult
    resume_rng: dict | None = None
    """RNG states to set once the first epoch's loader exists (resuming part-way through an epoch)."""

    @property
    def last(self) -> Path:
        return self.run_dir / CHECKPOINT_DIR / LAST

    @classmethod
    def start(
        cls,
        cfg: TrainConfig,
        dataset_root: str | Path,
        run_dir: Path,
        dist: DistInfo,
        dev: torch.device,
        resume: bool,
        progress: bool,
    ) -> TrainingRun:
        """Seed, write ``config.yaml``, build data, model and optimiser, restore ``last.pt`` on resume."""
        seed_everything(cfg.loop.seed + dist.rank)
        if cfg.loop.num_threads:
            torch.set_num_threads(cfg.loop.num_threads)
        if dist.is_main:
            remove_stale_temporaries(run_dir)
            write_text_atomic(run_dir / "config.yaml", dump_yaml(cfg))
        train_set, sampler, loader = build_data(cfg, dataset_root, dist)
        model, task, wrapped = build_task(cfg, dev, dist, resume)
        optimizer, scheduler, scaler = build_optimisation(cfg, task, dev)
        state, resume_rng = TrainState(), None
        last = run_dir / CHECKPOINT_DIR / LAST
        if resume:
            state = load_training_checkpoint(last, model, optimizer, scheduler, scaler, map_location=dev)
            resume_rng = rng_state() if state.epoch_step else None
            log.info("resumed %s at epoch %d, step %d", last, state.epoch, state.step)
            match_threads(state, cfg)
        state.num_threads = torch.get_num_threads()
        scalars = ScalarLog(run_dir, enabled=dist.is_main)
        return cls(
            cfg=cfg,
            dataset_root=Path(dataset_root),
            run_dir=run_dir,
            dist=dist,
            device=dev,
            progress=progress,
            train_set=train_set,
            sampler=sampler,
            loader=loader,
            model=model,
            task=task,
            wrapped=wrapped,
            optimizer=optimizer,
            scheduler=scheduler,
            scaler=scaler,
            state=state,
            scalars=scalars,
            result=FitResult(run_dir, state, last),
            resume_rng=resume_rng,
        )

    def save_last(self) -> None:
        if self.dist.is_main:
            self.save(self.last)

    def save(self, path: Path) -> None:
        save_training_checkpoint(
            path, self.model, self.optimizer, self.scheduler, self.scaler, self.state, self.cfg
        )

    def train(self, stop: StopSignals) -> None:
        """Epochs until ``optim.epochs``.

        Raises:
            TrainingInterrupted: on SIGINT / SIGTERM (see :mod:`edgegrasp.train.interrupt`).
        """
        cfg, state = self.cfg, self.state
        while state.epoch < cfg.optim.epochs:
            with stop.deferred():
                outcome = self.train_epoch(stop)
                if not outcome.complete:
                    self.save_last()
                    raise self.interrupted(stop, saved=True)
                finished = self.finish_epoch(outcome)
                stopping = stop_agreed(stop, self.dist, self.device)
            if stopping:
                if self.validation_due(finished):
                    log.warning(
                        "validation of epoch %d skipped (stopping); score checkpoints/%s with "
                        "edgegrasp dump and eval",
                        finished,
                        epoch_checkpoint_name(finished),
                    )
                raise self.interrupted(stop, saved=True)
            if self.dist.is_main and self.validation_due(finished):
                self.validate_epoch(finished, stop)

    def train_epoch(self, stop: StopSignals) -> EpochOutcome:
        """The steps of the current epoch, up to its end or a requested stop."""
        cfg, state = self.cfg, self.state
        self.train_set.set_epoch(state.epoch)
        self.sampler.set_epoch(state.epoch, start=state.epoch_step * cfg.optim.batch_size)
        self.task.teacher_masks = state.epoch < cfg.loop.teacher_masks_epochs
        restore, self.resume_rng = self.resume_rng, None
        return train_one_epoch(
            self.wrapped,
            self.loader,
            self.optimizer,
            self.scaler,
            self.device,
            state,
            cfg,
            self.scalars,
            on_checkpoint=self.save_last,
            progress=self.progress and self.dist.is_main,
            should_stop=lambda: stop_agreed(stop, self.dist, self.device),
            restore_rng=restore,
        )

    def finish_epoch(self, outcome: EpochOutcome) -> int:
        """Schedule, count, and (main process) log the epoch, write ``last.pt``, ``epoch_NNN.pt`` and the
        loss curve; returns the finished epoch."""
        state = self.state
        finished = state.epoch
        self.scheduler.step()
        state.epoch, state.epoch_step = finished + 1, 0
        state.loss_sums, state.diagnostic_sums = {}, {}
        self.result.epoch_losses[finished] = outcome.losses
        self.result.epoch_diagnostics[finished] = outcome.diagnostics
        if self.dist.is_main:
            means = outcome.losses | outcome.diagnostics
            self.scalars.write(state.step, finished, {f"epoch/{k}": v for k, v in means.items()})
            self.save_last()
            self.save(self.run_dir / CHECKPOINT_DIR / epoch_checkpoint_name(finished))
            plot_loss_curve(self.run_dir / CSV_NAME, self.run_dir / LOSS_CURVE)
        return finished

    def validation_due(self, finished: int) -> bool:
        loop = self.cfg.loop
        return bool(self.cfg.data.val_splits and loop.val_every and (finished + 1) % loop.val_every == 0)

    def validate_epoch(self, finished: int, stop: StopSignals) -> None:
        """GraspNet AP of the held-out splits into ``val/epoch_NNN/`` and the scalars. A signal stops it
        at once (the epoch's checkpoints are written)."""
        out = self.run_dir / "val" / f"epoch_{finished:03d}"
        aps = validate(self.model, self.dataset_root, self.cfg, out, self.device, progress=self.progress)
        with stop.deferred():
            write_text_atomic(out / "summary.json", json.dumps(aps, indent=1) + "\n")
            self.result.validation[finished] = aps
            self.scalars.write(
                self.state.step,
                finished,
                {f"val/{s}/{k}": v for s, r in aps.items() for k, v in r.items() if isinstance(v, float)},
            )

    def interrupted(self, stop: StopSignals, saved: bool) -> TrainingInterrupted:
        """The exception that ends an interrupted run (``saved``: ``last.pt`` holds this very state)."""
        signum = stop.signal_number or signal.SIGINT
        if saved:
            if self.dist.is_main:
                log.warning(
                    "%s: stopped at epoch %d step %d; saved %s",
                    signal_name(signum),
                    self.state.epoch,
                    self.state.step,
                    self.last,
                )
            return TrainingInterrupted(signum, self.last, self.state.step, saved=True)
        step = _checkpoint_step(self.last)
        return TrainingInterrupted(signum, self.last if step is not None else None, step, saved=False)


def _checkpoint_step(path: Path) -> int | None:
    """The step a training checkpoint holds, or None when there is none (or it cannot be read)."""
    if not path.is_file():
        return None
    try:
        return int(read_checkpoint(path)["state"]["step"])
    except (EdgeGraspError, OSError, RuntimeError, KeyError, TypeError, ValueError):
        return None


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
    Raises:
        TrainingInterrupted: SIGINT (Ctrl-C) or SIGTERM stopped the run; ``last.pt`` holds the step
            boundary it stopped at (:mod:`edgegrasp.train.interrupt`), and ``resume=True`` continues
            bit-identically to a run that was never stopped.
    """
    run_dir = Path(run_dir)
    dist = init_distributed()
    try:
        with StopSignals() as stop:
            dev = pick_device(dist, device)
            run = TrainingRun.start(cfg, dataset_root, run_dir, dist, dev, resume, progress)
            try:
                run.train(stop)
            except TrainingInterrupted:
                raise
            except KeyboardInterrupt as exc:  # at once: a second signal, or one outside the steps
                raise run.interrupted(stop, saved=False) from exc
            finally:
                run.scalars.close()
    finally:
        if dist.world_size > 1:
            import torch.distributed as tdist

            tdist.destroy_process_group()
    return run.result
