"""Pretraining throughput of the two image encoders (issue 21: the ``small`` ViT against the convolutional
encoder, ``image.kind: conv``), measured side by side in one process.

    python benchmarks/bench_pretrain_encoders.py [--model edgegrasp_small] [--steps 6] [--batch-size 16] \
        [--threads 2] [--channels rgb_geometry_plane] [--conv-widths 32,64,128,256] [--conv-blocks 0,1,1,1]

Each step is one ``edgegrasp pretrain train`` step without the data stream: forward of
:class:`~edgegrasp.pretrain.model.ImagePretrainNet` (encoder, Graspable Head, boundary head) on a batch of
network images at the model's size (``small``: 224 × 400), the pretraining losses
(``pretrain.loop.losses``), backward and AdamW. The images are random normal values and the labels a few
random rectangles: the cost does not depend on them. The two nets alternate step by step after one
warm-up step each, so machine load falls on both alike; the medians, images/s and their ratio are
printed with the parameter counts. Throughput is not learning: which encoder learns more per CPU-second
is measured by equal wall-clock pretraining runs of both, scored by ``graspable_calibration.py``
(docs/pretrain.md).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import torch

from edgegrasp.models.registry import model_config
from edgegrasp.pretrain.config import PretrainConfig
from edgegrasp.pretrain.loop import losses
from edgegrasp.pretrain.model import ImagePretrainNet

LABEL_BOXES = 4
"""Random object rectangles per label image."""


def labels(batch: int, height: int, width: int, g: torch.Generator) -> torch.Tensor:
    """(batch, H, W) int64 labels: ``LABEL_BOXES`` random rectangles of ids 1.. on background 0."""
    out = torch.zeros(batch, height, width, dtype=torch.long)
    for b in range(batch):
        for i in range(LABEL_BOXES):
            y, x = (int(v) for v in torch.randint(0, min(height, width) // 2, (2,), generator=g))
            out[b, y : y + height // 3, x : x + width // 4] = i + 1
    return out


def step(net: ImagePretrainNet, opt, images, target, cfg: PretrainConfig) -> float:
    t = time.perf_counter()
    terms = losses(net(images), target, cfg)
    opt.zero_grad(set_to_none=True)
    terms["loss"].backward()
    opt.step()
    return time.perf_counter() - t


def nets(args) -> dict[str, ImagePretrainNet]:
    common = [f"input.image_channels={args.channels}"]
    conv = [*common, "image.kind=conv"]
    if args.conv_widths:
        conv.append(f"image.conv_widths=[{args.conv_widths}]")
    if args.conv_blocks:
        conv.append(f"image.conv_blocks=[{args.conv_blocks}]")
    torch.manual_seed(0)
    return {"vit": ImagePretrainNet(model_config(args.model, common)),
            "conv": ImagePretrainNet(model_config(args.model, conv))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="edgegrasp_small")
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--channels", default=PretrainConfig().image_channels, help="input.image_channels")
    ap.add_argument("--conv-widths", default=None,
                    help="image.conv_widths, comma-separated (default: the model's)")
    ap.add_argument("--conv-blocks", default=None,
                    help="image.conv_blocks, comma-separated (default: the model's)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = PretrainConfig(batch_size=args.batch_size)
    models = nets(args)
    opts = {k: torch.optim.AdamW(m.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
            for k, m in models.items()}
    inputs = models["vit"].cfg.input
    g = torch.Generator().manual_seed(0)
    shape = (args.batch_size, inputs.num_image_channels, inputs.image_height, inputs.image_width)
    images = torch.randn(shape, generator=g)
    target = labels(args.batch_size, inputs.image_height, inputs.image_width, g)
    times: dict[str, list[float]] = {k: [] for k in models}
    for k, m in models.items():
        m.train()
        step(m, opts[k], images, target, cfg)  # warm-up
    for _ in range(args.steps):
        for k, m in models.items():
            times[k].append(step(m, opts[k], images, target, cfg))
    rate = {k: args.batch_size / statistics.median(v) for k, v in times.items()}
    for k, m in models.items():
        enc = sum(p.numel() for p in m.encoder.parameters())
        total = sum(p.numel() for p in m.parameters())
        print(
            f"{k:4s}: median {statistics.median(times[k]):.3f} s/step over {args.steps} "
            f"(min {min(times[k]):.3f}), {rate[k]:.2f} images/s; encoder {enc / 1e6:.3f} M parameters "
            f"({total / 1e6:.3f} M with the heads)"
        )
    conv = models["conv"].cfg.image
    print(
        f"conv / vit images/s: {rate['conv'] / rate['vit']:.3f}  ({args.threads} threads, {args.model}, "
        f"{shape[3]}x{shape[2]}x{shape[1]}, batch {args.batch_size}; conv widths {list(conv.conv_widths)}, "
        f"blocks {list(conv.conv_blocks)}; load average {os.getloadavg()[0]:.2f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
