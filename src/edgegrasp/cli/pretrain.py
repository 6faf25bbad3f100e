"""``edgegrasp pretrain``: image-only pretraining of the image branch (corpus, then training).

Example::

    edgegrasp pretrain corpus /data/corpus --scenes 400 --views 24 --workers 2
    edgegrasp pretrain train --corpus /data/corpus --out runs/pre --steps 2000
    edgegrasp train --config small --dataset /data/synth --out runs/full \\
        model.input.image_channels=rgb_geometry_plane model.image.pretrained=runs/pre/image_encoder.pt
"""

from __future__ import annotations

import argparse
from pathlib import Path

from edgegrasp.cli.runtime_args import add_workers_argument
from edgegrasp.models.config import IMAGE_CHANNEL_SETS, IMAGE_ENCODER_KINDS
from edgegrasp.pretrain.config import CORPUS_LOOKS, CORPUS_OBJECT_POOLS, CorpusConfig, PretrainConfig
from edgegrasp.pretrain.depth_noise import DepthNoise

HELP = "pretrain the image encoder on rendered views (then freeze it in a full model)"
DESCRIPTION = "Image-only pretraining of the image branch: render a corpus, train the encoder."


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("pretrain", help=HELP, description=DESCRIPTION)
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    _add_corpus_parser(sub)
    _add_train_parser(sub)


def _add_corpus_parser(sub: argparse._SubParsersAction) -> None:
    c = sub.add_parser("corpus", help="render a corpus of settled scenes' views (sharded, resumable)")
    d = CorpusConfig()
    c.add_argument("out", type=Path, help="corpus folder")
    c.add_argument("--scenes", type=int, default=d.scenes, help=f"scenes / shards (default {d.scenes})")
    c.add_argument("--views", type=int, default=d.views, help=f"views per scene (default {d.views})")
    c.add_argument(
        "--resolution", default=f"{d.width}x{d.height}", help="render size WxH (default %(default)s)"
    )
    c.add_argument("--synth-preset", default=d.synth_preset, help="synth recipe (default %(default)s)")
    c.add_argument("--appearance", default=d.appearance, choices=("random", "plain"))
    c.add_argument(
        "--model", default=d.model, help="model whose network images are stored (default %(default)s)"
    )
    c.add_argument("--household-dir", default=None, help="extra meshes, as synth --household-dir")
    c.add_argument("--mesh-dir", default=None, help="other meshes, as synth --mesh-dir")
    c.add_argument("--look", type=int, default=d.look, choices=CORPUS_LOOKS,
                   help="look version: 1 without, 2 with robot-cell parts (profiles, base plates) "
                        "(default %(default)s; growing a corpus takes its own)")
    c.add_argument("--first-scene", type=int, default=d.first_scene,
                   help="number of the first scene: another corpus of one recipe with other scenes starts "
                        "past the first one's --scenes (default %(default)s)")
    c.add_argument(
        "--objects",
        default=d.objects,
        choices=CORPUS_OBJECT_POOLS,
        help="library pool: seen (training corpus, default) or similar / novel (held-out, calibration only)",
    )
    add_workers_argument(c, "object or scene")
    c.add_argument("--no-progress", action="store_true")
    c.set_defaults(func=run_corpus)


def _add_train_parser(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser("train", help="train the encoder + dense heads on a corpus (resumable)")
    e = PretrainConfig()
    t.add_argument("--corpus", required=True, type=Path, action="append",
                   help="corpus folder; repeat it to train on several corpora of one model together")
    t.add_argument("--out", required=True, type=Path, help="run folder (image_encoder.pt, last.pt, metrics)")
    t.add_argument("--steps", type=int, default=e.steps)
    t.add_argument("--batch-size", type=int, default=e.batch_size)
    t.add_argument("--lr", type=float, default=e.lr)
    t.add_argument("--checkpoint-every", type=int, default=e.checkpoint_every)
    t.add_argument("--val-images", type=int, default=e.val_images)
    t.add_argument("--threads", type=int, default=e.threads, help="torch threads (0: default)")
    t.add_argument("--seed", type=int, default=e.seed)
    t.add_argument(
        "--channels",
        default=e.image_channels,
        choices=tuple(IMAGE_CHANNEL_SETS),
        help="the network image's channels, input.image_channels (default %(default)s)",
    )
    t.add_argument(
        "--encoder",
        default=e.encoder,
        choices=IMAGE_ENCODER_KINDS,
        help="the image encoder, image.kind: the model's ViT or the convolutional one (default %(default)s)",
    )
    t.add_argument("--depth-noise-probability", type=float, default=e.depth_noise.probability,
                   help="share of images whose geometric channels get extra RealSense-like depth noise "
                        "(0: the rendered channels alone; default %(default)s)")
    t.add_argument("--depth-noise-max-scale", type=float, default=e.depth_noise.max_scale,
                   help="largest s of the noise sigma(z) = s z^2, metres at 1 m (default %(default)s)")
    t.add_argument("--resume", action="store_true", help="continue the run in --out")
    t.add_argument("--no-progress", action="store_true")
    t.set_defaults(func=run_train)


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--resolution must be WxH (e.g. 640x360), got {text!r}") from None
    return w, h


_CORPUS_FLAGS = (
    "synth_preset", "appearance", "scenes", "views", "model", "household_dir", "mesh_dir", "objects", "look",
    "first_scene",
)
"""``CorpusConfig`` fields that ``pretrain corpus`` takes from the flag of the same name."""
_TRAIN_FLAGS = ("steps", "batch_size", "lr", "checkpoint_every", "val_images", "threads", "seed", "encoder")
"""``PretrainConfig`` fields that ``pretrain train`` takes from the flag of the same name."""


def run_corpus(args: argparse.Namespace) -> int:
    from edgegrasp.pretrain.corpus import make_corpus

    w, h = _resolution(args.resolution)
    cfg = CorpusConfig(width=w, height=h, **{name: getattr(args, name) for name in _CORPUS_FLAGS})
    r = make_corpus(args.out, cfg, workers=args.workers, progress=not args.no_progress)
    print(
        f"corpus: {r['scenes_made']} scene(s) made ({r['views_made']} views, "
        f"{r['views_per_s']:.2f} views/s), {r['scenes_skipped']} already there, {r['objects']} objects; "
        f"{args.out}"
    )
    return 0


def run_train(args: argparse.Namespace) -> int:
    from edgegrasp.pretrain.loop import ENCODER_FILE, pretrain

    noise = DepthNoise(probability=args.depth_noise_probability, max_scale=args.depth_noise_max_scale)
    cfg = PretrainConfig(image_channels=args.channels, depth_noise=noise,
                         **{name: getattr(args, name) for name in _TRAIN_FLAGS})
    m = pretrain(args.corpus, args.out, cfg, resume=args.resume, progress=not args.no_progress)
    nan = float("nan")
    s1, s2 = m.get("s1", {}), m.get("s2", {})
    print(
        f"pretrain: step {m.get('step')}; validation Ĝ: ECE {m.get('ece', nan):.4f}, "
        f"> S1 precision {s1.get('precision', nan):.3f} recall {s1.get('recall', nan):.3f}, "
        f"> S2 precision {s2.get('precision', nan):.3f} recall {s2.get('recall', nan):.3f}; "
        f"encoder: {args.out / ENCODER_FILE}"
    )
    return 0
