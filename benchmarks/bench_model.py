"""Model speed and size: ``small`` training iteration and inference at batch 1, 25,000 points; ``paper`` size.

    python benchmarks/bench_model.py [--model edgegrasp_small] [--repeats 5] [--threads 2] [--json out.json]

Input: the real RealSense frame (``EDGEGRASP_REALSENSE_EXAMPLE`` or ``<repo>/../shared/data/
realsense_example``) restricted to its workspace mask, sampled to N = 25,000 points; without it, a
synthetic table-top frame. Training labels are synthetic but of realistic size (3,000 label points,
i.e. 10 objects × 300, with μ on 8 % of their grid); the voxelised interior (Ĝ > S1) and the graspable
points (Ĝ > S2) are the object mask (the nearer 60 % of the points), as a trained Ĝ would give, and every
graspable point is a seed candidate, so every stage runs at full size.

Reported (median and best of ``--repeats`` after one warm-up):
  * training iteration: ``GraspTask`` forward (seeds → matching → grasps → losses) + backward + Adam step;
  * inference: ``EdgeGrasp.forward`` under ``torch.inference_mode`` + ``decode_grasps``;
  * parameter counts of the ``paper`` model (DINOv2 ViT-B/14 architecture, frozen) — total and trainable;
  * on CUDA (when present): the ``paper`` model's inference latency.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.models import build_model, create_model, decode_grasps, model_config, prepare_frame
from edgegrasp.models.inputs import collate_inputs
from edgegrasp.train.config import load_train_config
from edgegrasp.train.samples import GraspLabelSet, TrainSample, collate_samples
from edgegrasp.train.task import GraspTask

LABEL_POINTS = 3_000
"""Label grasp points per frame (10 objects × 300 points)."""
GRASP_SHARE = 0.08
"""Share of (view, angle, depth) entries that are grasps in the synthetic labels."""
LABEL_WIDTH_M = 0.05
OBJECT_SHARE = 0.6
"""Share of the sampled points that stand in for objects (graspable, interior, seed candidates)."""


def realsense_dir() -> Path:
    env = os.environ.get("EDGEGRASP_REALSENSE_EXAMPLE")
    return (
        Path(env)
        if env
        else Path(__file__).resolve().parents[1].parent / "shared" / "data" / "realsense_example"
    )


def load_frame() -> tuple[RGBDFrame, str]:
    d = realsense_dir()
    if (d / "depth.png").is_file():
        from edgegrasp.data.graspnet import read_frame

        return read_frame(d / "color.png", d / "depth.png", d / "meta.mat", d / "workspace_mask.png"), str(d)
    h, w = 720, 1280  # synthetic fallback: a table at 0.7 m with a 20 cm box at 0.6 m
    k = CameraIntrinsics(927.17, 927.37, 651.32, 349.62, w, h)
    depth = np.full((h, w), 0.7, np.float32)
    depth[200:500, 400:900] = 0.6
    return RGBDFrame(np.full((h, w, 3), 128, np.uint8), depth, k), "synthetic box frame"


def object_mask(points: np.ndarray) -> np.ndarray:
    """(N,) bool stand-in object mask: the nearer :data:`OBJECT_SHARE` of the points."""
    z = points[:, 2]
    return z < np.percentile(z, 100 * OBJECT_SHARE)


def synthetic_sample(frame: RGBDFrame, cfg, rng: np.random.Generator) -> TrainSample:
    """A training sample of the frame with labels of realistic size (objects = points above the table)."""
    prepared = prepare_frame(frame, cfg.model.input, rng)
    objectness = object_mask(prepared.points).astype(np.int64)
    heads = cfg.model.heads
    grid = heads.grid.shape
    on_obj = np.nonzero(objectness)[0]
    pick = rng.choice(on_obj, LABEL_POINTS, replace=len(on_obj) < LABEL_POINTS)
    grasp = rng.random((LABEL_POINTS, *grid)) < GRASP_SHARE
    labels = GraspLabelSet.from_arrays(
        points=prepared.points[pick],
        object_index=np.zeros(LABEL_POINTS, np.int64),
        rotations=np.eye(3, dtype=np.float32)[None],
        friction=np.where(grasp, rng.choice([0.2, 0.4, 0.6], size=grasp.shape), 0).astype(np.float16),
        widths=np.full((LABEL_POINTS, *grid), LABEL_WIDTH_M, np.float16),
        view_graspness=rng.random((LABEL_POINTS, grid[0])).astype(np.float32),
        object_ids=np.zeros(1, np.int64),
    )
    h, w = cfg.model.input.image_height, cfg.model.input.image_width
    return TrainSample(
        prepared,
        objectness,
        rng.random(len(objectness)).astype(np.float32),
        (rng.random((h, w)) < 0.3).astype(np.float32),
        labels,
        0,
        0,
    )


def timed(fn, repeats: int) -> dict[str, float]:
    """Wall time (median, best) and this process's CPU time per run (median; the machine is shared, so
    CPU time / threads estimates the wall time of an otherwise idle machine)."""
    fn()  # warm-up
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return {
        "median_s": statistics.median(wall),
        "best_s": min(wall),
        "cpu_median_s": statistics.median(cpu),
        "runs": repeats,
        "load_average_1min": os.getloadavg()[0],
    }


def bench_training(name: str, frame: RGBDFrame, repeats: int) -> dict[str, float]:
    size = name.rpartition("_")[2]
    cfg = load_train_config(
        size,
        [
            f"model_name={name}",
            "model.heads.seeds_need_objectness=false",
            "model.seeds_on_graspable_map=false",
            "model.heads.graspness_threshold=-1e9",
        ],
    )
    batch = collate_samples([synthetic_sample(frame, cfg, np.random.default_rng(0))])
    task = GraspTask(build_model(cfg.model), cfg).train()
    task.teacher_masks = True  # interior and graspable points = the object mask, as a trained Ĝ gives
    optimizer = torch.optim.Adam([p for p in task.parameters() if p.requires_grad], lr=cfg.optim.lr)

    def step() -> None:
        out = task(batch)
        optimizer.zero_grad(set_to_none=True)
        out["loss"].backward()
        optimizer.step()

    return timed(step, repeats)


def bench_inference(name: str, frame: RGBDFrame, repeats: int, device: str = "cpu") -> dict[str, float]:
    model = (
        create_model(
            name,
            ["heads.seeds_need_objectness=false", "heads.graspness_threshold=-1e9"],
            use_pretrained=False,
        )
        .to(device)
        .eval()
    )
    prepared = prepare_frame(frame, model.cfg.input, np.random.default_rng(0))
    inputs = collate_inputs([prepared]).to(device)
    objects = torch.from_numpy(object_mask(prepared.points))[None].to(device)  # what a trained Ĝ marks

    def infer() -> None:
        with torch.inference_mode():
            seeds = model.forward_seeds(inputs, interior_mask=objects, graspable_mask=objects)
            grasps = model.forward_grasps(seeds, model.predicted_views(seeds))
            decode_grasps(seeds, grasps, model.cfg.heads)
        if device != "cpu":
            torch.cuda.synchronize()

    return timed(infer, repeats)


def parameter_counts(name: str) -> dict[str, int]:
    model = build_model(model_config(name), use_pretrained=False)  # the pretrained architecture, random init
    total = sum(p.numel() for p in model.parameters())
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    image = sum(p.numel() for p in model.image_encoder.parameters()) if model.image_encoder is not None else 0
    return {"total": total, "trainable": trainable, "image_backbone": image}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", default="edgegrasp_small")
    parser.add_argument("--paper", default="edgegrasp_paper")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    frame, source = load_frame()
    result = {
        "model": args.model,
        "input": source,
        "points": model_config(args.model).input.num_points,
        "threads": torch.get_num_threads(),
        "train_iteration": bench_training(args.model, frame, args.repeats),
        "inference": bench_inference(args.model, frame, args.repeats),
        "paper_parameters": parameter_counts(args.paper),
    }
    if torch.cuda.is_available():
        result["paper_inference_cuda"] = bench_inference(args.paper, frame, args.repeats, device="cuda")
        result["cuda_device"] = torch.cuda.get_device_name()
    print(json.dumps(result, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
