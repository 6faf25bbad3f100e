"""``edgegrasp pretrain train``: the image encoder and its heads on a corpus, resumable.

Per step a batch of ``batch_size`` corpus images (shards streamed through a shuffle buffer), half of them
with extra RealSense-like depth noise in their geometric channels (``depth_noise``), mirrored and
colour-jittered, through :class:`ImagePretrainNet` (its encoder the ViT or the conv one, ``encoder``);
loss = BCE(Ĝ, object mask) + ``boundary_weight`` · BCE(boundary, object boundaries; positives weighted).
AdamW, linear warm-up then cosine decay. Every ``checkpoint_every`` steps (and at the end): ``last.pt``
(weights, optimiser, step, RNG: the resume point), ``image_encoder.pt`` (what a full model loads as
``image.pretrained``), the validation metrics of Ĝ on held-out scenes (ECE, precision / recall of
Ĝ > S1 and > S2) in ``metrics.jsonl``, and ``scalars.csv`` rows. Throughput (images/s) is logged.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from edgegrasp.errors import InputError
from edgegrasp.eval.calibration import expected_calibration_error, threshold_scores
from edgegrasp.models.checkpoint import NUMPY_RNG_GLOBALS
from edgegrasp.models.config import IMAGE_CHANNEL_SETS, EdgeGraspConfig
from edgegrasp.models.image_checkpoint import save_image_checkpoint
from edgegrasp.models.inputs import NORMAL_X_CHANNEL
from edgegrasp.models.registry import model_config
from edgegrasp.pretrain.config import TRAINING_OBJECTS, PretrainConfig
from edgegrasp.pretrain.corpus import corpus_input_config, corpus_shards, shard_images
from edgegrasp.pretrain.depth_noise import DepthNoise, noisy_geometry
from edgegrasp.pretrain.model import ImagePretrainNet
from edgegrasp.pretrain.targets import boundary_target, graspable_target
from edgegrasp.utils.atomic import atomic_write, write_text_atomic
from edgegrasp.utils.outputs import check_output_dir, output_errors
from edgegrasp.utils.provenance import code_version

log = logging.getLogger(__name__)

LAST_CHECKPOINT = "last.pt"
ENCODER_FILE = "image_encoder.pt"
METRICS_FILE = "metrics.jsonl"
SCALARS_FILE = "scalars.csv"
SHUFFLE_SHARDS = 6
"""Shards held in memory at once by the training stream (their images are shuffled together)."""
RGB_CHANNELS = 3


class ShardStream:
    """Endless shuffled (network image (C, H, W) of ``inputs``' channels, label (H, W) uint8) pairs from
    corpus shards: a seeded shuffle of the shards per pass, :data:`SHUFFLE_SHARDS` of them loaded,
    assembled (:func:`shard_images`, kept as float16) and shuffled together. With ``depth_noise``
    enabled, each image drawn gets it with its probability (:func:`noisy_geometry`: its geometric
    channels recomputed from the stored depth plus noise); disabled, no random number is drawn for it."""

    def __init__(self, shards: list[Path], rng: np.random.Generator, inputs,
                 depth_noise: DepthNoise | None = None) -> None:
        if not shards:
            raise InputError("pretrain: no training shards in the corpus")
        self.shards, self.rng, self.inputs = shards, rng, inputs
        geometric = IMAGE_CHANNEL_SETS[inputs.image_channels] > 0  # RGB alone: no channel to make noisy
        wanted = depth_noise is not None and depth_noise.enabled and geometric
        self.depth_noise = depth_noise if wanted else None
        self._images: np.ndarray | None = None
        self._labels: np.ndarray | None = None
        self._depth: np.ndarray | None = None
        self._intrinsics: np.ndarray | None = None
        self._order: list[int] = []
        self._queue: list[Path] = []

    def _refill(self) -> None:
        if len(self._queue) < SHUFFLE_SHARDS:
            self._queue += [self.shards[i] for i in self.rng.permutation(len(self.shards))]
        take, self._queue = self._queue[:SHUFFLE_SHARDS], self._queue[SHUFFLE_SHARDS:]
        parts = [np.load(p) for p in take]
        self._images = np.concatenate([shard_images(d, self.inputs).astype(np.float16) for d in parts])
        self._labels = np.concatenate([d["label"] for d in parts])
        if self.depth_noise is not None:
            self._depth = np.concatenate([d["depth"] for d in parts])
            self._intrinsics = np.concatenate([d["intrinsics"] for d in parts])
        self._order = list(self.rng.permutation(len(self._images)))

    def batch(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(n, C, H, W) float32 images and (n, H, W) int64 labels."""
        images, labels = [], []
        while len(images) < n:
            if not self._order:
                self._refill()
            k = self._order.pop()
            images.append(self._images[k] if self.depth_noise is None else self._noisy(k))
            labels.append(self._labels[k])
        return torch.from_numpy(np.stack(images)).float(), torch.from_numpy(np.stack(labels)).long()

    def _noisy(self, k: int) -> np.ndarray:
        """Image ``k``, with extra depth noise in its geometric channels when the draw says so."""
        image = self._images[k]
        if self.rng.random() >= self.depth_noise.probability:
            return image
        image = image.astype(np.float32)
        image[RGB_CHANNELS:] = noisy_geometry(self._depth[k], self._intrinsics[k], image[RGB_CHANNELS:],
                                              self.inputs, self.depth_noise, self.rng)
        return image


def augment(images: torch.Tensor, labels: torch.Tensor, cfg: PretrainConfig, inputs, g: torch.Generator):
    """Mirror (normal x negated) and jitter the RGB channels' contrast and brightness (in the
    normalised space: v' = a·v + b becomes x' = a·x + ((a − 1)·mean + b) / std)."""
    b = images.shape[0]
    flip = torch.rand(b, generator=g) < cfg.hflip_probability
    if flip.any():
        images[flip] = images[flip].flip(-1)
        labels[flip] = labels[flip].flip(-1)
        if images.shape[1] > RGB_CHANNELS:
            images[flip, NORMAL_X_CHANNEL] *= -1
    if cfg.color_jitter:
        a = 1 + (torch.rand(b, 1, 1, 1, generator=g) * 2 - 1) * cfg.color_jitter
        shift = (torch.rand(b, 1, 1, 1, generator=g) * 2 - 1) * cfg.color_jitter / 2
        mean = torch.tensor(inputs.image_mean).view(1, 3, 1, 1)
        std = torch.tensor(inputs.image_std).view(1, 3, 1, 1)
        images[:, :RGB_CHANNELS] = a * images[:, :RGB_CHANNELS] + ((a - 1) * mean + shift) / std
    return images, labels


def losses(
    out: dict[str, torch.Tensor], labels: torch.Tensor, cfg: PretrainConfig
) -> dict[str, torch.Tensor]:
    g = F.binary_cross_entropy_with_logits(out["graspable"], graspable_target(labels))
    pos = torch.tensor(cfg.boundary_pos_weight)
    e = F.binary_cross_entropy_with_logits(out["boundary"], boundary_target(labels), pos_weight=pos)
    return {"graspable": g, "boundary": e, "loss": g + cfg.boundary_weight * e}


def learning_rate(step: int, cfg: PretrainConfig) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = (step - cfg.warmup_steps) / max(cfg.steps - cfg.warmup_steps, 1)
    return cfg.lr * (cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * min(t, 1.0))))


def training_inputs(corpus_cfg, cfg: PretrainConfig):
    """The input config the encoder is trained for: the corpus model's, with the run's channel set."""
    return corpus_input_config(corpus_cfg, cfg.image_channels)


@torch.no_grad()
def validate(net: ImagePretrainNet, shards: list[Path], max_images: int, mcfg: EdgeGraspConfig) -> dict:
    """Ĝ on held-out images: ECE and precision / recall / coverage of Ĝ > S1 and Ĝ > S2."""
    if not shards or max_images <= 0:
        return {}
    net.eval()
    probs, truths, seen = [], [], 0
    for path in shards:
        d = np.load(path)
        for k in range(0, len(d["label"]), 8):
            images = torch.from_numpy(shard_images(d, mcfg.input, slice(k, k + 8)))
            labels = torch.from_numpy(d["label"][k : k + 8]).long()
            probs.append(torch.sigmoid(net(images)["graspable"]).numpy().ravel())
            truths.append(graspable_target(labels).numpy().ravel() > 0)
            seen += len(images)
            if seen >= max_images:
                break
        if seen >= max_images:
            break
    net.train()
    p, t = np.concatenate(probs), np.concatenate(truths)
    s1, s2 = mcfg.graspable.interior_threshold, mcfg.graspable.graspable_threshold
    scores = {f"s{i}": asdict(s) for i, s in zip((1, 2), threshold_scores(p, t, (s1, s2)))}
    return {"images": seen, "ece": expected_calibration_error(p, t), **scores}


def _save(out: Path, net, opt, step: int, cfg: PretrainConfig, model_name: str, metrics: dict) -> None:
    state = {
        "step": step,
        "net": net.state_dict(),
        "optimizer": opt.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "pretrain_config": asdict(cfg),
        "model": model_name,
    }
    with atomic_write(out / LAST_CHECKPOINT, "wb") as f:
        torch.save(state, f)
    mcfg = net.cfg
    save_image_checkpoint(
        out / ENCODER_FILE,
        mcfg.image,
        mcfg.input,
        net.encoder.checkpoint_state(),
        net.graspable_head.state_dict(),
        {"channels": mcfg.graspable.channels, "num_blocks": mcfg.graspable.num_blocks},
        extra={
            "step": step,
            "metrics": json.dumps(metrics),
            "code_version": code_version(),
            "model": model_name,
        },
    )


EXTENSIBLE_SETTINGS = ("steps", "checkpoint_every", "threads")
"""Settings a resume may change: more ``steps`` continue a finished run (the warm-up and cosine decay
re-planned over the new total: a warm restart from the step reached), the checkpoint interval, and the
torch threads (how the same arithmetic is scheduled on this machine, e.g. 1 thread where another job
shares a 2-core box: two threads fighting a third process for two cores ran 4-5x slower here)."""
SETTINGS_ADDED = {"encoder": "vit", "depth_noise": asdict(DepthNoise(probability=0.0))}
"""Settings added after runs were made, with the value those runs had (a run without one resumes as it)."""
FLAT_DEPTH_NOISE = "depth_noise_"
"""Prefix of the depth-noise settings as flat fields (runs of commit f191879 stored them so)."""


def _stored_settings(stored: dict) -> dict:
    """A run's recorded settings in today's form: added settings at their old values, flat depth-noise
    fields folded into ``depth_noise``."""
    stored = {**SETTINGS_ADDED, **stored}
    flat = {k[len(FLAT_DEPTH_NOISE):]: stored.pop(k) for k in list(stored) if k.startswith(FLAT_DEPTH_NOISE)}
    if flat:
        stored["depth_noise"] = flat
    return stored


def _resume(out: Path, net, opt, cfg: PretrainConfig, resume: bool) -> int:
    """The step to start from: 0, or the run's ``last.pt`` loaded into ``net`` and ``opt``."""
    last = out / LAST_CHECKPOINT
    if not last.is_file():
        return 0
    if not resume:
        raise InputError(f"{out}: holds a pretraining run; pass --resume to continue it or use another --out")
    with torch.serialization.safe_globals(list(NUMPY_RNG_GLOBALS)):
        state = torch.load(last, map_location="cpu", weights_only=True)
    stored, given = _stored_settings(state["pretrain_config"]), asdict(cfg)
    step = int(state["step"])
    if stored.get("threads") != given["threads"]:
        log.warning("pretrain: resuming at step %d with threads=%s (the run used %s): the same arithmetic, "
                    "rounded differently from here on", step, given["threads"], stored.get("threads"))
    for key in EXTENSIBLE_SETTINGS:  # a run may go on past its planned end: the schedule is re-planned
        stored.pop(key, None), given.pop(key)
    if stored != given:
        differ = ", ".join(f"{k}: run {stored.get(k)!r}, given {given.get(k)!r}"
                           for k in sorted(stored.keys() | given.keys()) if stored.get(k) != given.get(k))
        raise InputError(f"{out}: resume with the run's own settings ({differ}; only "
                         f"{list(EXTENSIBLE_SETTINGS)} may change)")
    if cfg.steps < step:
        raise InputError(f"{out}: the run is at step {step}; --steps {cfg.steps} would end it before that")
    net.load_state_dict(state["net"])
    opt.load_state_dict(state["optimizer"])
    torch.set_rng_state(state["torch_rng"])
    return step


def _log_row(path: Path, step: int, terms: dict, lr: float, rate: float) -> None:
    with open(path, "a") as f:
        f.write(
            f"{step},{terms['loss'].item():.5f},{terms['graspable'].item():.5f},"
            f"{terms['boundary'].item():.5f},{lr:.3e},{rate:.2f}\n"
        )


def _train_step(net, opt, stream: ShardStream, cfg: PretrainConfig, inputs, gen, step: int):
    """One optimiser step on a fresh augmented batch; returns (loss terms, learning rate)."""
    images, labels = augment(*stream.batch(cfg.batch_size), cfg, inputs, gen)
    lr = learning_rate(step, cfg)
    for group in opt.param_groups:
        group["lr"] = lr
    terms = losses(net(images), labels, cfg)
    opt.zero_grad(set_to_none=True)
    terms["loss"].backward()
    opt.step()
    return terms, lr


def _write_run_info(out: Path, corpus_dirs, corpus_cfgs, cfg: PretrainConfig, n_train: int, n_val: int
                    ) -> None:
    info = {
        "corpus": str(Path(corpus_dirs[0]).resolve()),
        "corpus_config": asdict(corpus_cfgs[0]),
        "corpora": [str(Path(d).resolve()) for d in corpus_dirs],
        "corpus_configs": [asdict(c) for c in corpus_cfgs],
        "pretrain": asdict(cfg),
        "train_shards": n_train,
        "val_shards": n_val,
        "threads": torch.get_num_threads(),
    }
    write_text_atomic(out / "run_info.json", json.dumps(info, indent=1))


def _as_corpus_dirs(corpus_dir) -> list[Path]:
    """One corpus folder or several, as a list."""
    if isinstance(corpus_dir, (str, Path)):
        return [Path(corpus_dir)]
    dirs = [Path(d) for d in corpus_dir]
    if not dirs:
        raise InputError("pretrain: no corpus given")
    return dirs


def _training_corpus(corpus_dirs: list[Path]):
    """The corpora's configs, training and validation shards (all corpora's, in the order given).

    Raises:
        InputError: a held-out corpus (of the test splits' objects), one without a training shard yet,
            or corpora whose network images differ (made for other models).
    """
    cfgs, train_shards, val_shards = [], [], []
    for corpus_dir in corpus_dirs:
        corpus_cfg, train, val = corpus_shards(corpus_dir)
        if corpus_cfg.objects != TRAINING_OBJECTS:
            raise InputError(
                f"{corpus_dir}: a held-out corpus of {corpus_cfg.objects} objects (for calibration only); "
                f"pretrain on a corpus of {TRAINING_OBJECTS} objects"
            )
        if not train:
            raise InputError(f"{corpus_dir}: no training shard yet (every shard so far is a validation one)")
        if cfgs and corpus_cfg.model != cfgs[0].model:
            raise InputError(
                f"{corpus_dir}: its network images are {corpus_cfg.model}'s, those of {corpus_dirs[0]} are "
                f"{cfgs[0].model}'s; pretrain on corpora made for one model"
            )
        cfgs.append(corpus_cfg)
        train_shards += train
        val_shards += val
    return cfgs, train_shards, val_shards


def _checkpoint(out: Path, net, opt, step: int, cfg: PretrainConfig, model_name: str, val_shards, mcfg
                ) -> dict:
    """Validate, append the metrics to ``METRICS_FILE`` and save the resume point; returns the metrics."""
    metrics = {"step": step, **validate(net, val_shards, cfg.val_images, mcfg)}
    with open(out / METRICS_FILE, "a") as f:
        f.write(json.dumps(metrics) + "\n")
    _save(out, net, opt, step, cfg, model_name, metrics)
    return metrics


def _build_net(corpus_cfg, cfg: PretrainConfig):
    """The pretraining inputs, model config, seeded network and its AdamW optimiser for a corpus."""
    inputs = training_inputs(corpus_cfg, cfg)
    mcfg = model_config(corpus_cfg.model, [f"input.image_channels={inputs.image_channels}",
                                           f"image.kind={cfg.encoder}"])
    torch.manual_seed(cfg.seed)
    net = ImagePretrainNet(mcfg)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    return inputs, mcfg, net, opt


def _start_scalars(out: Path) -> Path:
    """The run's scalars CSV, with its header written when it does not exist yet (a resume appends)."""
    scalars = out / SCALARS_FILE
    if not scalars.is_file():
        write_text_atomic(scalars, "step,loss,graspable,boundary,lr,images_per_s\n")
    return scalars


def pretrain(
    corpus_dir: str | Path | Sequence[str | Path],
    out_dir: str | Path,
    cfg: PretrainConfig,
    resume: bool = False,
    progress: bool = True,
) -> dict:
    """Pretrain the image encoder of the corpus's model on the corpus; returns the final metrics.

    Args:
        corpus_dir: a corpus folder, or several made for one model (their training shards are streamed
            together and their validation shards validate; a resumed run may be given more corpora:
            the shards are streamed from the resume point on).

    Raises:
        InputError: no corpus / shards; corpora of other models; an existing run without ``resume``;
            another config on resume.
        OutputError: ``out_dir`` cannot be written.
    """
    from tqdm import tqdm

    corpus_dirs = _as_corpus_dirs(corpus_dir)
    corpus_cfgs, train_shards, val_shards = _training_corpus(corpus_dirs)
    corpus_cfg = corpus_cfgs[0]  # the model and its input recipe, shared by every corpus
    out = check_output_dir(out_dir, "--out")
    with output_errors(out):
        out.mkdir(parents=True, exist_ok=True)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    inputs, mcfg, net, opt = _build_net(corpus_cfg, cfg)
    step = _resume(out, net, opt, cfg, resume)
    rng = np.random.default_rng([cfg.seed, step])  # a resumed stream is a new seeded one
    gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + step)
    stream = ShardStream(train_shards, rng, inputs, cfg.depth_noise)
    _write_run_info(out, corpus_dirs, corpus_cfgs, cfg, len(train_shards), len(val_shards))
    scalars = _start_scalars(out)
    net.train()
    bar = tqdm(total=cfg.steps, initial=step, desc="pretrain", unit="step", disable=not progress)
    metrics: dict = {}
    t_window, n_window = time.perf_counter(), 0
    try:
        while step < cfg.steps:
            terms, lr = _train_step(net, opt, stream, cfg, inputs, gen, step)
            step += 1
            n_window += cfg.batch_size
            bar.update(1)
            if step % 10 == 0 or step == cfg.steps:
                rate = n_window / (time.perf_counter() - t_window)
                t_window, n_window = time.perf_counter(), 0
                bar.set_postfix(loss=f"{terms['loss'].item():.3f}", img_s=f"{rate:.1f}")
                _log_row(scalars, step, terms, lr, rate)
            if step % cfg.checkpoint_every == 0 or step == cfg.steps:
                metrics = _checkpoint(out, net, opt, step, cfg, corpus_cfg.model, val_shards, mcfg)
                t_window, n_window = time.perf_counter(), 0  # validation is not training time
    finally:
        bar.close()
    return metrics
