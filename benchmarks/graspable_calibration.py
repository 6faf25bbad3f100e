"""How far Ĝ can be trusted: calibration and the S1 / S2 thresholds, on held-out synthetic views and on
real frames (issue 21's floors).

    python benchmarks/graspable_calibration.py [--encoder RUN/image_encoder.pt ...] [--checkpoint A.pt ...] \
        [--corpus DIR ...] [--dataset ROOT [--split NAME ...]] [--frame DIR ...] [--out DIR]

* Models: ``--encoder`` (an ``edgegrasp pretrain`` image-encoder checkpoint: its encoder, ViT or conv, and
  its Graspable Head), ``--checkpoint`` (a full model: its own image branch); default the shipped checkpoint.
* Synthetic: the validation shards of each ``--corpus`` (scenes the pretraining never saw; every shard of
  a held-out corpus, ``pretrain corpus --objects similar|novel``: objects it never saw either, as the
  test splits'): the truth is the object mask (Ĝ's own label); ECE (15 bins), precision / recall /
  coverage of Ĝ > S1 and Ĝ > S2, and the threshold-free average precision (AP).
* Test splits: with ``--dataset`` (a GraspNet-layout dataset, e.g. ``edgegrasp synth``'s), every
  ``--views-every``-th view of each scene of each ``--split`` (default the three test splits), scored as
  the corpora are: the truth is the frame's label image > 0 (the object mask), resized to the network
  image by nearest pixel centres.
* Real: every ``--frame`` (GraspNet layout; default the shared RealSense frame). "Object" is what
  ``bench_real_frame.py`` counts: depth inside the workspace more than 1 cm above the RANSAC table plane,
  the robot's base plate excluded (``edgegrasp.eval.real_frame.segment_objects``); "other" is every
  other workspace pixel with depth. Reported: the share of object pixels with Ĝ > S1 (floor ≥ 30 %) and
  of other pixels (floor ≤ 2 %), the same for S2, and for the excluded polygon's pixels (the base plate:
  outside the metric, but where an encoder that never saw such a plate as background is wrong), the ECE
  against the object mask; with ``--out`` a PNG
  per model and frame (Ĝ as a heat map, Ĝ > S1 outlined) and ``calibration.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
from bench_real_frame import frame_polygon, realsense_dir

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.data.splits import TEST_SUBSPLITS
from edgegrasp.eval.calibration import average_precision, expected_calibration_error, threshold_scores
from edgegrasp.eval.real_frame import RealFrameFiles, segment_objects
from edgegrasp.models.build import build_model
from edgegrasp.models.checkpoint import load_checkpoint
from edgegrasp.models.image_checkpoint import CONV_ARCHITECTURE_FIELDS, encoder_kind, read_image_checkpoint
from edgegrasp.models.inputs import network_image
from edgegrasp.models.registry import model_config
from edgegrasp.predict.checkpoint import default_checkpoint_path
from edgegrasp.pretrain.corpus import corpus_shards, shard_images
from edgegrasp.pretrain.targets import graspable_target
from edgegrasp.train.dataset import nearest_resize

HEAT_ALPHA = 0.55
"""Blend weight of the Ĝ heat map over the image in the PNGs."""


def model_with_encoder(path: Path):
    """A full model around an image-encoder checkpoint (only its image branch is used here): the file's
    channel set, and for a conv encoder its kind and architecture (a ViT file is the model's own ViT)."""
    payload = read_image_checkpoint(path)
    name = payload.get("model", "edgegrasp_small")
    image = {"pretrained": str(path)}
    if encoder_kind(payload) == "conv":
        image.update({k: payload["image"][k] for k in ("kind", *CONV_ARCHITECTURE_FIELDS)})
    over = {"input": {"image_channels": payload["input"]["image_channels"]}, "image": image}
    return build_model(model_config(name, over)).eval()


@torch.no_grad()
def graspable_map(model, image: np.ndarray) -> np.ndarray:
    """(C, H, W) network image → (H, W) Ĝ in [0, 1]."""
    x = torch.from_numpy(np.ascontiguousarray(image, np.float32))[None]
    logits = model.graspable_head(model.image_encoder(x).last, (x.shape[-2], x.shape[-1]))
    return torch.sigmoid(logits)[0, 0].numpy()


def scores(prob: np.ndarray, truth: np.ndarray, s1: float, s2: float) -> dict:
    t1, t2 = threshold_scores(prob, truth, (s1, s2))
    return {"ece": expected_calibration_error(prob, truth), "ap": average_precision(prob, truth),
            "s1": vars(t1), "s2": vars(t2)}


def synthetic(model, corpus: Path, max_images: int) -> dict:
    corpus_cfg, _, val = corpus_shards(corpus)
    cfg = model.cfg
    probs, truths = [], []
    for path in val:
        d = np.load(path)
        for image, label in zip(shard_images(d, cfg.input), d["label"]):
            probs.append(graspable_map(model, image).ravel())
            truths.append(graspable_target(torch.from_numpy(label[None]).long()).numpy().ravel() > 0)
            if len(probs) >= max_images:
                break
        if len(probs) >= max_images:
            break
    p, t = np.concatenate(probs), np.concatenate(truths)
    g = cfg.graspable
    return {
        "objects": corpus_cfg.objects,
        "images": len(probs),
        **scores(p, t, g.interior_threshold, g.graspable_threshold),
    }


def test_split(model, dataset: GraspNetDataset, split: str, views_every: int) -> dict:
    """Ĝ against the object mask on every ``views_every``-th view of the split's scenes."""
    cfg = model.cfg
    probs, truths = [], []
    for scene in dataset.scene_ids(split):
        for ann in dataset.ann_ids(scene)[::views_every]:
            frame = dataset.frame(scene, ann)
            prob = graspable_map(model, network_image(frame, cfg.input))
            probs.append(prob.ravel())
            truths.append(nearest_resize(frame.label > 0, prob.shape).ravel())
    if not probs:
        raise SystemExit(f"{dataset.root}: split {split!r} has no frames on disk")
    p, t = np.concatenate(probs), np.concatenate(truths)
    g = cfg.graspable
    return {"frames": len(probs), **scores(p, t, g.interior_threshold, g.graspable_threshold)}


def real(model, folder: Path) -> tuple[dict, np.ndarray, np.ndarray]:
    cfg = model.cfg
    frame = RealFrameFiles.from_folder(folder).read()
    seg = segment_objects(frame, frame_polygon(folder, None))
    prob = graspable_map(model, network_image(frame, cfg.input))
    size = prob.shape
    objects = nearest_resize(seg.objects, size)
    other = nearest_resize(seg.valid & ~seg.excluded & ~seg.objects, size)
    excluded = nearest_resize(seg.valid & seg.excluded, size)  # the robot's base plate: not in the metric
    g = cfg.graspable
    s1, s2 = g.interior_threshold, g.graspable_threshold
    row = {
        "object_pixels": int(objects.sum()),
        "other_pixels": int(other.sum()),
        "object_above_s1": float((prob[objects] > s1).mean()) if objects.any() else float("nan"),
        "other_above_s1": float((prob[other] > s1).mean()) if other.any() else float("nan"),
        "object_above_s2": float((prob[objects] > s2).mean()) if objects.any() else float("nan"),
        "other_above_s2": float((prob[other] > s2).mean()) if other.any() else float("nan"),
        "excluded_pixels": int(excluded.sum()),
        "excluded_above_s1": float((prob[excluded] > s1).mean()) if excluded.any() else float("nan"),
        "excluded_above_s2": float((prob[excluded] > s2).mean()) if excluded.any() else float("nan"),
    }
    considered = objects | other
    row.update(scores(prob[considered], objects[considered], s1, s2))
    return row, prob, frame.rgb


def picture(path: Path, rgb: np.ndarray, prob: np.ndarray, s1: float) -> None:
    """Ĝ as a heat map over the frame (resized to the network image), Ĝ > S1 outlined in white."""
    from matplotlib import colormaps
    from PIL import Image

    h, w = prob.shape
    base = np.asarray(Image.fromarray(rgb).resize((w, h), Image.Resampling.BILINEAR), np.float32)
    heat = colormaps["inferno"](prob)[..., :3] * 255
    out = (1 - HEAT_ALPHA) * base + HEAT_ALPHA * heat
    inside = prob > s1
    edge = inside & ~(
        np.roll(inside, 1, 0) & np.roll(inside, -1, 0) & np.roll(inside, 1, 1) & np.roll(inside, -1, 1)
    )
    out[edge] = 255
    Image.fromarray(out.clip(0, 255).astype(np.uint8)).resize((w * 2, h * 2), Image.Resampling.NEAREST).save(
        path
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--encoder", type=Path, action="append", default=[], help="pretrain image_encoder.pt")
    ap.add_argument("--checkpoint", type=Path, action="append", default=[], help="full model checkpoint")
    ap.add_argument(
        "--corpus",
        type=Path,
        action="append",
        default=[],
        help="corpus whose validation shards are scored (a held-out corpus of similar / novel objects: all)",
    )
    ap.add_argument("--dataset", type=Path, default=None, help="GraspNet-layout dataset: its test splits")
    ap.add_argument(
        "--split", action="append", default=None, help="with --dataset; repeatable (default: 3 test splits)"
    )
    ap.add_argument("--views-every", type=int, default=4, help="with --dataset: every N-th view (default 4)")
    ap.add_argument("--max-images", type=int, default=240, help="validation images at most")
    ap.add_argument("--frame", type=Path, action="append", default=[], help="real frame folder(s)")
    ap.add_argument("--out", type=Path, default=None, help="calibration.json and PNGs")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    models = [(p, model_with_encoder(p)) for p in args.encoder]
    models += [(p, load_checkpoint(p)[0]) for p in args.checkpoint]
    if not models:
        models = [(default_checkpoint_path(), load_checkpoint(default_checkpoint_path())[0])]
    frames = args.frame or [realsense_dir()]
    if args.views_every < 1:
        ap.error(f"--views-every must be >= 1, got {args.views_every}")
    dataset = GraspNetDataset(args.dataset) if args.dataset else None
    splits = args.split or list(TEST_SUBSPLITS)
    results = []
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
    for path, model in models:
        row: dict = {"model": str(path)}
        row["synthetic"] = {}
        for corpus in args.corpus:
            scored = synthetic(model, corpus, args.max_images)
            row["synthetic"][f"{corpus.name} ({scored['objects']} objects)"] = scored
        if dataset is not None:
            row["test_splits"] = {
                split: test_split(model, dataset, split, args.views_every) for split in splits
            }
        row["real"] = {}
        for folder in frames:
            r, prob, rgb = real(model, folder)
            row["real"][folder.name] = r
            if args.out:
                picture(
                    args.out / f"{path.parent.name}_{path.stem}__{folder.name}.png",
                    rgb,
                    prob,
                    model.cfg.graspable.interior_threshold,
                )
        results.append(row)
        print(json.dumps(row, indent=1))
    if args.out:
        (args.out / "calibration.json").write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
