"""How well a checkpoint's first stage finds the objects on a dataset's test frames.

    python benchmarks/seed_stage_accuracy.py --dataset DATA --split test_novel \
        --checkpoint A.pt [--checkpoint B.pt ...] [--views-every 4] [--json out.json]

Per checkpoint and split, over the frames of the split (every ``--views-every``-th view of each scene),
with the training loader's inputs (GraspNet's workspace mask from the label image, the model's own
point sampling and image size):

* point objectness (every variant): accuracy, precision and recall of ``argmax(objectness_logits)`` at
  the sampled points against "label image > 0" at their pixels;
* the graspable map Ĝ (variants with the image branch): precision, recall and IoU of ``Ĝ > S2`` and
  ``Ĝ > S1`` (the model's ``graspable_threshold`` / ``interior_threshold``) against the label mask
  nearest-resized to the network image (the training target of Ĝ), and the share of the image above S2.

The study's analysis (docs/study.md) uses it to tell a weak image branch from a weak grasp head.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.models.inputs import collate_inputs, prepare_frame
from edgegrasp.predict.predictor import GraspPredictor
from edgegrasp.train.dataset import nearest_resize

SAMPLING_SEED = 0
"""Seed of the point sampling (the same points for every checkpoint)."""


def _ratios(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    tp = float(np.sum(pred & truth))
    fp, fn = float(np.sum(pred & ~truth)), float(np.sum(~pred & truth))
    return {
        "precision": tp / (tp + fp) if tp + fp else float("nan"),
        "recall": tp / (tp + fn) if tp + fn else float("nan"),
        "iou": tp / (tp + fp + fn) if tp + fp + fn else float("nan"),
    }


def evaluate(predictor: GraspPredictor, dataset: GraspNetDataset, frames: list[tuple[int, int]]) -> dict:
    """Pooled counts over ``frames`` → the metrics of the module docstring (NaN where undefined)."""
    model, cfg = predictor.model, predictor.model.cfg
    s2, s1 = cfg.graspable.graspable_threshold, cfg.graspable.interior_threshold
    obj_pred, obj_true, g2, g1, g_true = [], [], [], [], []
    for scene, ann in tqdm(frames, unit="frame", leave=False):
        frame = dataset.frame(scene, ann)
        workspace = dataset.workspace_mask(scene, ann, frame)
        frame = frame.with_mask(workspace if workspace.any() else None)
        prepared = prepare_frame(frame, cfg.input, np.random.default_rng(SAMPLING_SEED))
        with torch.inference_mode():
            seeds, _ = model(collate_inputs([prepared]).to(predictor.device))
        rows, cols = prepared.source_pixels[:, 0], prepared.source_pixels[:, 1]
        obj_true.append(frame.label[rows, cols] > 0)
        obj_pred.append(seeds.objectness_logits[0].argmax(dim=0).cpu().numpy() == 1)
        if seeds.graspable_logits is not None:
            g = torch.sigmoid(seeds.graspable_logits[0, 0]).float().cpu().numpy()
            g_true.append(nearest_resize(frame.label > 0, g.shape).ravel())
            g2.append((g > s2).ravel())
            g1.append((g > s1).ravel())
    pred, truth = np.concatenate(obj_pred), np.concatenate(obj_true)
    objectness = {"accuracy": float(np.mean(pred == truth)), **_ratios(pred, truth)}
    out = {"frames": len(frames), "objectness": objectness}
    if g_true:
        truth = np.concatenate(g_true)
        above2, above1 = np.concatenate(g2), np.concatenate(g1)
        out["graspable_S2"] = {**_ratios(above2, truth), "share_above": float(above2.mean())}
        out["graspable_S1"] = _ratios(above1, truth)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", type=Path, required=True)
    p.add_argument("--split", action="append", default=None, help="repeatable (default: the 3 test splits)")
    p.add_argument("--checkpoint", type=Path, action="append", required=True, help="repeatable")
    p.add_argument("--views-every", type=int, default=4, help="every N-th view of each scene (default 4)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    if args.views_every < 1:
        p.error("--views-every must be >= 1")
    torch.set_num_threads(args.threads)
    dataset = GraspNetDataset(args.dataset)
    on_disk = set(dataset.scenes_on_disk())
    splits = args.split or ["test_seen", "test_similar", "test_novel"]
    results: dict[str, dict] = {}
    for ckpt in args.checkpoint:
        predictor = GraspPredictor.from_checkpoint(ckpt)
        for split in splits:
            frames = [(s, a) for s in dataset.scene_ids(split) if s in on_disk
                      for a in dataset.ann_ids(s)[:: args.views_every]]  # fmt: skip
            r = results.setdefault(str(ckpt), {})[split] = evaluate(predictor, dataset, frames)
            o, g = r["objectness"], r.get("graspable_S2")
            line = (f"{ckpt.parent.parent.name if ckpt.name == 'last.pt' else ckpt.stem:28s} {split:13s} "
                    f"{r['frames']:4d} frames  objectness acc {o['accuracy']:.3f} P {o['precision']:.3f} "
                    f"R {o['recall']:.3f}")  # fmt: skip
            if g:
                line += (f"  G>S2 IoU {g['iou']:.3f} P {g['precision']:.3f} R {g['recall']:.3f} "
                         f"area {g['share_above']:.2f}")
                line += f"  G>S1 IoU {r['graspable_S1']['iou']:.3f}"
            print(line, flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
