"""End-to-end timing of ``GraspPredictor.predict`` on a 1280×720 frame (CPU by default).

    python benchmarks/bench_predict.py [--checkpoint CKPT] [--runs 5] [--device cpu] \
        [--overlay docs/images/predict_realsense_overlay.png] [--json out.json]

* Frame: the real RealSense frame (``EDGEGRASP_REALSENSE_EXAMPLE`` or ``<repo>/../shared/data/
  realsense_example``: color.png, depth.png uint16 mm, meta.mat, workspace_mask.png) when present, else
  a hand-made 1280×720 table with boxes (labelled ``synthetic``).
* Model: ``--checkpoint``, else the shipped ``edgegrasp_small.pt``, else ``edgegrasp_small`` with
  random weights (labelled ``random weights``: the timing is that of the architecture, the grasps are
  meaningless).
* Timed separately: model load (checkpoint → eval-mode network), then ``--runs`` calls of
  ``predict(color.png, depth.png, meta.mat, mask=...)`` from the files (reading, validation, point
  sampling, network, decode, collision filter, NMS, top-k) after ``--warmup`` untimed calls; the stage
  split comes from ``GraspPredictor.last_timings``. The machine's load average is printed with the
  numbers, because these CPUs are shared.
* Old code path (issue 14), timed in the same run and interleaved run by run with the new one (so both
  see the same load): farthest point sampling over every point (``farthest_point_sample_reference``),
  F_ext's last upsampling in NCHW, the voxel grid of the collision detector by ``np.unique``, every
  numpy stage in the calling thread (``PredictorConfig.parallel_numpy=False``). The
  grasps of both paths are compared (``same_grasps``: bit for bit), and FPS alone is timed on the
  frame's own inputs. ``--no-reference`` skips it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import statistics
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from PIL import Image

import edgegrasp.geometry.downsample as downsample
import edgegrasp.models.edgegrasp as edgegrasp_model
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.models.build import create_model
from edgegrasp.models.checkpoint import save_checkpoint
from edgegrasp.models.sampling import farthest_point_sample, farthest_point_sample_reference
from edgegrasp.predict.checkpoint import default_checkpoint_path
from edgegrasp.predict.outputs import OVERLAY_LINE_WIDTH
from edgegrasp.predict.predictor import GraspPredictor, PredictionTimings
from edgegrasp.viz.overlay import draw_grasps

# random weights: no per-run warnings
logging.getLogger("edgegrasp.predict.predictor").setLevel(logging.ERROR)

REPO = Path(__file__).resolve().parents[1]
FALLBACK_MODEL = "edgegrasp_small"
FALLBACK_SEED = 0
FRAME_W, FRAME_H = 1280, 720
DOCS_OVERLAY_SCALE = 0.5
"""Default resize of the overlay PNG written for the docs (keeps it ~0.2 MB)."""
DOCS_OVERLAY_COLORS = 256
"""Palette size of that PNG."""
SYNTHETIC_K = CameraIntrinsics(fx=631.5, fy=631.2, cx=639.5, cy=359.5, width=FRAME_W, height=FRAME_H)
"""RealSense-like intrinsics of the synthetic fallback frame."""
TABLE_MM = 700
"""Table depth of the synthetic frame, millimetres."""
BOXES = ((200, 300, 400, 560, 640), (380, 520, 700, 820, 600), (150, 260, 850, 1000, 660))
"""Synthetic boxes: (row0, row1, col0, col1, top depth in mm)."""


FPS_RUNS = 5
"""Timed calls of each FPS implementation on the frame's own inputs."""


@contextlib.contextmanager
def reference_code_path(predictor: GraspPredictor):
    """The code path before issue 14 (same grasps, slower): FPS over every point, F_ext's upsampling in
    NCHW, the voxel grid by ``np.unique``, all numpy work in the calling thread (``parallel_numpy``)."""
    ext = predictor.model.external_edge
    saved = (
        edgegrasp_model.farthest_point_sample,
        downsample.DENSE_GRID_CELLS_PER_POINT,
        ext.channels_last_output if ext is not None else None,
    )
    config = predictor.config
    edgegrasp_model.farthest_point_sample = farthest_point_sample_reference
    downsample.DENSE_GRID_CELLS_PER_POINT = 0
    predictor.config = replace(config, parallel_numpy=False)
    if ext is not None:
        ext.channels_last_output = False
    try:
        yield
    finally:
        edgegrasp_model.farthest_point_sample, downsample.DENSE_GRID_CELLS_PER_POINT = saved[:2]
        predictor.config = config
        if ext is not None:
            ext.channels_last_output = saved[2]


def fps_inputs(predictor: GraspPredictor, call: dict) -> tuple:
    """(xyz, candidates, num_samples) of the frame's own FPS call."""
    seen = []
    original = edgegrasp_model.farthest_point_sample

    def capture(xyz, candidates, num_samples):
        seen.append((xyz.clone(), candidates.clone(), num_samples))
        return original(xyz, candidates, num_samples)

    edgegrasp_model.farthest_point_sample = capture
    try:
        predictor.predict(**call)
    finally:
        edgegrasp_model.farthest_point_sample = original
    return seen[0]


def time_fps(inputs: tuple, runs: int = FPS_RUNS) -> dict:
    """Median seconds of the new and the reference FPS on ``inputs``, and whether they agree."""
    times: dict[str, list[float]] = {"new": [], "reference": []}
    results = {}
    for _ in range(runs):
        for name, fn in (("new", farthest_point_sample), ("reference", farthest_point_sample_reference)):
            t = time.perf_counter()
            results[name] = fn(*inputs)
            times[name].append(time.perf_counter() - t)
    same = all(torch.equal(a, b) for a, b in zip(results["new"], results["reference"]))
    med = {name: statistics.median(ts) for name, ts in times.items()}
    return {
        "fps_s_median": med["new"],
        "fps_reference_s_median": med["reference"],
        "fps_speedup": med["reference"] / med["new"],
        "fps_same_indices_and_valid": same,
        "candidates": int(inputs[1].sum()),
        "points": int(inputs[1].numel()),
    }


@dataclass
class PredictTimes:
    """``predict`` seconds per run on the new path and (when timed) on the reference path."""

    grasps: GraspSet
    totals: list[float]
    stages: list[PredictionTimings]
    ref_totals: list[float]
    ref_stages: list[PredictionTimings]
    same_grasps: bool | None


def time_predict(
    predictor: GraspPredictor, call: dict, runs: int, warmup: int, reference: bool
) -> PredictTimes:
    """``runs`` timed ``predict`` calls after ``warmup``, each followed by one on the reference path."""
    for _ in range(warmup):
        predictor.predict(**call)
        if reference:
            with reference_code_path(predictor):
                predictor.predict(**call)
    out = PredictTimes(GraspSet.empty(), [], [], [], [], None)
    for _ in range(runs):
        t = time.perf_counter()
        out.grasps = predictor.predict(**call)
        out.totals.append(time.perf_counter() - t)
        out.stages.append(predictor.last_timings)
        if reference:  # interleaved: both paths see the same load
            with reference_code_path(predictor):
                t = time.perf_counter()
                ref_grasps = predictor.predict(**call)
                out.ref_totals.append(time.perf_counter() - t)
                out.ref_stages.append(predictor.last_timings)
            same = np.array_equal(out.grasps.to_array(), ref_grasps.to_array())
            out.same_grasps = same if out.same_grasps is None else out.same_grasps and same
    return out


def realsense_dir() -> Path:
    default = REPO.parent / "shared" / "data" / "realsense_example"
    return Path(os.environ.get("EDGEGRASP_REALSENSE_EXAMPLE", default))


def synthetic_frame(folder: Path) -> dict:
    rgb = np.full((FRAME_H, FRAME_W, 3), 110, np.uint8)
    depth = np.full((FRAME_H, FRAME_W), TABLE_MM, np.uint16)
    for r0, r1, c0, c1, top in BOXES:
        depth[r0:r1, c0:c1] = top
        rgb[r0:r1, c0:c1] = (200, 60, 40)
    paths = {"rgb": folder / "color.png", "depth": folder / "depth.png", "intrinsics": folder / "K.json"}
    Image.fromarray(rgb).save(paths["rgb"])
    Image.fromarray(depth).save(paths["depth"])
    SYNTHETIC_K.to_json(paths["intrinsics"])
    return {**paths, "mask": None, "label": "synthetic 1280x720 table with 3 boxes"}


def frame_files(folder: Path) -> dict:
    root = realsense_dir()
    files = {
        "rgb": root / "color.png",
        "depth": root / "depth.png",
        "intrinsics": root / "meta.mat",
        "mask": root / "workspace_mask.png",
    }
    if all(p.is_file() for p in files.values()):
        return {**files, "label": f"real RealSense frame ({root})"}
    return synthetic_frame(folder)


def checkpoint(arg: Path | None, folder: Path) -> tuple[Path, str]:
    if arg is not None:
        return arg, f"checkpoint {arg}"
    if default_checkpoint_path().is_file():
        return default_checkpoint_path(), "shipped edgegrasp_small.pt"
    torch.manual_seed(FALLBACK_SEED)
    path = save_checkpoint(folder / "random_small.pt", create_model(FALLBACK_MODEL, use_pretrained=False))
    return path, f"{FALLBACK_MODEL} with RANDOM weights (no trained checkpoint yet; timing only)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, default=None)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--overlay", type=Path, default=None, help="write the last run's overlay PNG here")
    parser.add_argument(
        "--overlay-scale",
        type=float,
        default=DOCS_OVERLAY_SCALE,
        help=f"resize factor of that PNG (default {DOCS_OVERLAY_SCALE:g}: small, for docs)",
    )
    parser.add_argument("--json", type=Path, default=None, help="write the numbers here")
    parser.add_argument(
        "--no-reference",
        action="store_true",
        help="do not time the code path before issue 14 beside the new one",
    )
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    with tempfile.TemporaryDirectory() as tmp:
        files = frame_files(Path(tmp))
        ckpt, model_label = checkpoint(args.checkpoint, Path(tmp))
        t0 = time.perf_counter()
        predictor = GraspPredictor.from_checkpoint(ckpt, device=args.device)
        load_s = time.perf_counter() - t0
        call = {key: files[key] for key in ("rgb", "depth", "intrinsics", "mask")}
        load_before = os.getloadavg()[0]
        timed = time_predict(predictor, call, args.runs, args.warmup, reference=not args.no_reference)
        grasps, totals, stages = timed.grasps, timed.totals, timed.stages
        fps = None if args.no_reference else time_fps(fps_inputs(predictor, call))
        if args.overlay:
            shown = grasps
            if not len(shown) and "RANDOM" in model_label:  # random widths always collide: show the plumbing
                shown = predictor.with_config(collision_thresh=None).predict(**call)
            frame = predictor.make_frame(**call)
            args.overlay.parent.mkdir(parents=True, exist_ok=True)
            image = draw_grasps(frame.rgb, shown, frame.intrinsics, line_width=OVERLAY_LINE_WIDTH)
            size = (round(image.width * args.overlay_scale), round(image.height * args.overlay_scale))
            image.resize(size, Image.Resampling.LANCZOS).quantize(DOCS_OVERLAY_COLORS).save(
                args.overlay, optimize=True
            )

    cfg = predictor.model.cfg
    result = {
        "frame": files["label"],
        "model": model_label,
        "architecture": f"{cfg.variant}_{cfg.size}: {cfg.input.num_points} points, {cfg.input.image_width}x"
        f"{cfg.input.image_height} network image, {cfg.heads.num_seeds} seeds",
        "parameters": sum(p.numel() for p in predictor.model.parameters()),
        "device": str(predictor.device),
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "model_load_s": load_s,
        "runs": args.runs,
        "predict_s_min": min(totals),
        "predict_s_median": statistics.median(totals),
        "stages_median_s": {
            "read_validate": statistics.median(t - s.total_s for t, s in zip(totals, stages)),
            "prepare": statistics.median(s.prepare_s for s in stages),
            "network": statistics.median(s.forward_s for s in stages),
            "postprocess": statistics.median(s.postprocess_s for s in stages),
        },
        "grasps": len(grasps),
        "load_average_1min_before": load_before,
    }
    if timed.ref_totals:
        ref_totals, ref_stages, same_grasps = timed.ref_totals, timed.ref_stages, timed.same_grasps
        ref_median = statistics.median(ref_totals)
        result["reference_code_path"] = {
            "predict_s_min": min(ref_totals),
            "predict_s_median": ref_median,
            "network_s_median": statistics.median(s.forward_s for s in ref_stages),
            "postprocess_s_median": statistics.median(s.postprocess_s for s in ref_stages),
            "speedup_median": ref_median / result["predict_s_median"],
            "same_grasps": same_grasps,
            **(fps or {}),
        }
    print(json.dumps(result, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
