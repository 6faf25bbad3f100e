"""A full-model training step with the image encoder trainable (today's ``small``) against the same step
with a pretrained, frozen encoder (issue 21), measured side by side in one process.

    python benchmarks/bench_frozen_step.py [--model edgegrasp_small] [--steps 6] [--threads 2] \
        [--encoder E.pt] [--channels rgb_geometry_plane] [--kind vit|conv]

Each step: forward, ``GraspTask`` losses, backward, AdamW step, on one hand-made box frame at the model's
full size (no data loading, so this isolates the network's cost; ``bench_train_step.py`` times the whole
``edgegrasp train`` loop on a dataset). The two models alternate step by step after one warm-up step each,
so machine load falls on both alike; the medians and their ratio are printed. Without ``--encoder`` the
frozen model loads a config-built (random) encoder saved in the pretrain format: the timing does not
depend on the weights.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

from edgegrasp.models.build import build_model
from edgegrasp.models.config import IMAGE_ENCODER_KINDS
from edgegrasp.models.image_checkpoint import save_image_checkpoint
from edgegrasp.models.registry import model_config
from edgegrasp.train.config import TrainConfig
from edgegrasp.train.task import GraspTask

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers.box_frames import box_frame, train_batch_from_frames  # noqa: E402

DEFAULT_CHANNELS = "rgb_geometry"


def random_encoder(name: str, path: Path, overrides: list[str]) -> Path:
    model = build_model(model_config(name, overrides), use_pretrained=False)
    cfg = model.cfg
    save_image_checkpoint(
        path,
        cfg.image,
        cfg.input,
        model.image_encoder.checkpoint_state(),
        model.graspable_head.state_dict(),
        {"channels": cfg.graspable.channels, "num_blocks": cfg.graspable.num_blocks},
        extra={"model": name},
    )
    return path


def step(model, opt, batch) -> float:
    t = time.perf_counter()
    task = GraspTask(model, TrainConfig(model=model.cfg))
    out = task(batch, generator=torch.Generator().manual_seed(0))
    opt.zero_grad(set_to_none=True)
    out["loss"].backward()
    opt.step()
    return time.perf_counter() - t


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="edgegrasp_small")
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--encoder", type=Path, default=None, help="a pretrain image_encoder.pt (else random)")
    ap.add_argument("--channels", default=DEFAULT_CHANNELS,
                    help="input.image_channels of both models (an --encoder's own set)")
    ap.add_argument("--kind", default="vit", choices=IMAGE_ENCODER_KINDS,
                    help="image.kind of both models (an --encoder's own kind)")
    args = ap.parse_args(argv)
    channels = [f"input.image_channels={args.channels}", f"image.kind={args.kind}"]
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        enc = args.encoder or random_encoder(args.model, Path(tmp) / "enc.pt", channels)
        models = {
            "trainable": build_model(model_config(args.model, channels)),
            "frozen": build_model(model_config(args.model, [*channels, f"image.pretrained={enc}"])),
        }
    opts = {
        k: torch.optim.AdamW([p for p in m.parameters() if p.requires_grad], lr=1e-4)
        for k, m in models.items()
    }
    trainable = {k: sum(p.numel() for p in m.parameters() if p.requires_grad) for k, m in models.items()}
    cfg = models["frozen"].cfg
    batch = train_batch_from_frames(cfg, [box_frame(seed=0)])
    times: dict[str, list[float]] = {k: [] for k in models}
    for k, m in models.items():
        m.train()
        step(m, opts[k], batch)  # warm-up
    for _ in range(args.steps):
        for k, m in models.items():
            times[k].append(step(m, opts[k], batch))
    med = {k: statistics.median(v) for k, v in times.items()}
    for k in models:
        print(
            f"{k:9s}: median {med[k]:.3f} s/step over {args.steps} (min {min(times[k]):.3f}), "
            f"{trainable[k] / 1e6:.2f} M trainable parameters"
        )
    print(
        f"frozen / trainable: {med['frozen'] / med['trainable']:.3f}  ({args.threads} threads, {args.model}, "
        f"image.kind {args.kind})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
