"""On-object share of the top-k grasps on real frames (no object meshes needed).

    python benchmarks/bench_real_frame.py [--checkpoint A.pt --checkpoint B.pt] [--frame DIR ...] \
        [--top-k 20] [--threads 1] [--exclude-polygon "u,v u,v u,v ..." | none] [--out DIR]

* Frames: ``--frame DIR`` (repeatable), folders in GraspNet layout: color.png, depth.png (uint16,
  ``factor_depth`` units per metre), meta.mat (``intrinsic_matrix``, ``factor_depth``), optional
  workspace_mask.png. Default: the shared RealSense frame (``EDGEGRASP_REALSENSE_EXAMPLE`` or
  ``<repo>/../shared/data/realsense_example``).
* Models: ``--checkpoint`` (repeatable), default the shipped ``edgegrasp_small.pt``.
* What is object (``edgegrasp.eval.real_frame.segment_objects``): the depth inside the workspace mask is
  back-projected, the table plane fitted by a seeded RANSAC (normal towards the camera), and the points
  more than ``OBJECT_MIN_HEIGHT_M`` (1 cm) above it are object points, except inside an excluded image
  polygon. For the shared frame that polygon defaults to the robot's base plate at the upper right
  (``REALSENSE_EXAMPLE_BASE_PLATE``); ``--exclude-polygon`` sets one for every frame (``none``: no polygon).
* Metric: of the ``--top-k`` best grasps after the predictor's normal post-processing (collision filter,
  NMS, sorted by score), the share whose centre lies within ``ON_OBJECT_RADIUS_M`` (1.5 cm) of an object
  point; grasps whose centre projects into the polygon are counted as "on the base plate". The predict
  time is one timed ``predict(color, depth, meta, mask=...)`` from the files after ``--warmup`` calls.
* ``--out DIR``: ``real_frame.json`` and one ``<checkpoint>__<frame>.png`` per pair: object pixels
  tinted green, the polygon magenta, grasps by score, a circle at each centre (green on an object, red
  off, magenta on the plate).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path

import numpy as np
import torch

from edgegrasp.eval.real_frame import (
    OBJECT_MIN_HEIGHT_M,
    ON_OBJECT_RADIUS_M,
    PLANE_INLIER_THRESHOLD_M,
    PLANE_RANSAC_ITERATIONS,
    PLANE_RANSAC_SEED,
    REALSENSE_EXAMPLE_BASE_PLATE,
    TOP_K,
    Polygon,
    RealFrameFiles,
    draw_score,
    score_grasps,
    segment_objects,
)
from edgegrasp.predict.checkpoint import default_checkpoint_path
from edgegrasp.predict.config import DEFAULT_TOP_K
from edgegrasp.predict.outputs import OVERLAY_LINE_WIDTH
from edgegrasp.predict.predictor import GraspPredictor
from edgegrasp.predict.robot_rules import RobotRules, predictor_changes, rules_applied

logging.getLogger("edgegrasp.predict.predictor").setLevel(logging.ERROR)

REPO = Path(__file__).resolve().parents[1]
SHARED_FRAME = REPO.parent / "shared" / "data" / "realsense_example"
"""The shared frame, the only one with a default excluded polygon."""
JSON_NAME = "real_frame.json"
NO_POLYGON = "none"


def realsense_dir() -> Path:
    return Path(os.environ.get("EDGEGRASP_REALSENSE_EXAMPLE", SHARED_FRAME))


def parse_polygon(text: str) -> Polygon | None:
    """``"u,v u,v u,v ..."`` (pixels) → vertices; ``none`` → None."""
    if text.strip().lower() == NO_POLYGON:
        return None
    try:
        vertices = [tuple(float(x) for x in pair.split(",")) for pair in text.split()]
    except ValueError:
        vertices = []
    if len(vertices) < 3 or any(len(v) != 2 for v in vertices):
        raise ValueError(
            f"--exclude-polygon: expected at least 3 'u,v' pixel vertices or 'none', got {text!r}"
        )
    return vertices


def frame_polygon(folder: Path, given: str | None) -> Polygon | None:
    """The polygon of one frame: ``--exclude-polygon`` when given, else the base plate of the shared frame."""
    if given is not None:
        return parse_polygon(given)
    return REALSENSE_EXAMPLE_BASE_PLATE if folder.resolve() == SHARED_FRAME.resolve() else None


def unique_names(paths: list[Path]) -> list[str]:
    names = []
    for i, path in enumerate(paths):
        name = path.stem if path.suffix == ".pt" else path.name or "frame"
        names.append(name if name not in names else f"{name}_{i}")
    return names


def percent(x: float) -> str:
    return "n/a" if np.isnan(x) else f"{100 * x:.1f} %"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--checkpoint",
        type=Path,
        action="append",
        default=None,
        help="repeatable (default: the shipped edgegrasp_small.pt)",
    )
    parser.add_argument(
        "--frame",
        type=Path,
        action="append",
        default=None,
        help="repeatable GraspNet-layout folder (default: the shared RealSense frame)",
    )
    parser.add_argument("--top-k", type=int, default=TOP_K)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--warmup", type=int, default=0, help="untimed predict calls before the timed one")
    parser.add_argument(
        "--exclude-polygon",
        default=None,
        help="'u,v u,v u,v ...' pixels for every frame, or 'none' (default: the base plate "
        "of the shared frame, nothing for other frames)",
    )
    parser.add_argument("--depth-preference", type=float, default=None, metavar="R",
                        help="decode option of the predictor (default: the predictor's default)")
    parser.add_argument("--rules", choices=("none", "recommended"), default="none",
                        help="recommended: score the first --top-k grasps in the order predict --rules "
                             "recommended gives them (predict.robot_rules; the table lift on), not by score")
    parser.add_argument("--out", type=Path, default=None, help="folder for the JSON and the overlay PNGs")
    args = parser.parse_args(argv)
    if args.exclude_polygon is not None:
        try:
            parse_polygon(args.exclude_polygon)
        except ValueError as exc:
            parser.error(str(exc))
    return args


def load_frames(folders: list[Path], names: list[str], exclude_polygon: str | None) -> list[tuple]:
    """(name, files, frame, polygon, segmentation) per frame folder, with one printed line each."""
    frames = []
    for folder, name in zip(folders, names):
        files = RealFrameFiles.from_folder(folder)
        frame = files.read()
        polygon = frame_polygon(folder, exclude_polygon)
        t = time.perf_counter()
        segmentation = segment_objects(frame, polygon)
        seg_s = time.perf_counter() - t
        frames.append((name, files, frame, polygon, segmentation))
        print(
            f"frame {name} ({folder}): {int(segmentation.valid.sum())} valid pixels, "
            f"{percent(segmentation.object_share)} object, {int(segmentation.excluded.sum())} excluded, "
            f"plane normal {np.round(segmentation.plane.normal, 3).tolist()} offset "
            f"{segmentation.plane.offset:.3f} m ({seg_s:.2f} s)"
        )
    return frames


def score_row(ckpt: Path, ckpt_name: str, frame_name: str, score, predict_s: float) -> dict:
    """One result row: the on-object counts and every top-k grasp."""
    return {
        "checkpoint": str(ckpt),
        "checkpoint_name": ckpt_name,
        "frame": frame_name,
        "grasps": len(score.grasps),
        "on_object": int(score.on_object.sum()),
        "on_object_share": score.on_object_share,
        "on_base_plate": int(score.on_plate.sum()),
        "median_score": score.median_score,
        "predict_s": predict_s,
        "per_grasp": [
            {
                "score": float(s),
                "centre_m": [round(float(x), 5) for x in c],
                "object_distance_m": round(float(d), 5),
                "on_object": bool(o),
                "on_base_plate": bool(p),
            }
            for s, c, d, o, p in zip(
                score.grasps.scores,
                score.grasps.translations,
                score.distance,
                score.on_object,
                score.on_plate,
            )
        ],
    }


def evaluate(
    args: argparse.Namespace, checkpoints: list[Path], ckpt_names: list[str], frames: list[tuple]
) -> list[dict]:
    """Every checkpoint on every frame: a row each, and the overlay PNGs under ``--out``."""
    rows = []
    for ckpt, ckpt_name in zip(checkpoints, ckpt_names):
        predictor = GraspPredictor.from_checkpoint(ckpt, device=args.device).with_config(top_k=args.top_k)
        rules = None
        if args.rules == "recommended":  # the rules examine the predictor's default 50, as predict does
            rules = RobotRules.recommended()
            changes = predictor_changes(rules, predictor.config)  # the table lift, as predict's
            predictor = predictor.with_config(top_k=DEFAULT_TOP_K, **changes)
        if args.depth_preference is not None:
            predictor = predictor.with_config(depth_preference=args.depth_preference)
        for name, files, frame, polygon, segmentation in frames:
            call = dict(
                rgb=files.color,
                depth=files.depth,
                intrinsics=files.meta,
                mask=files.mask,
                depth_scale=files.depth_scale,
            )
            for _ in range(args.warmup):
                predictor.predict(**call)
            t = time.perf_counter()
            grasps = predictor.predict(**call)
            predict_s = time.perf_counter() - t
            if rules is not None:
                grasps, _ = rules_applied(grasps, frame, rules, predictor.config)
            score = score_grasps(grasps, segmentation, frame.intrinsics, args.top_k, by_score=rules is None)
            row = score_row(ckpt, ckpt_name, name, score, predict_s)
            rows.append(row)
            if args.out:
                caption = (
                    f"{ckpt_name} on {name}: {row['on_object']}/{row['grasps']} on objects, "
                    f"{row['on_base_plate']} on plate"
                )
                image = draw_score(frame, segmentation, score, polygon, OVERLAY_LINE_WIDTH, caption)
                image.save(args.out / f"{ckpt_name}__{name}.png", optimize=True)
    return rows


def print_table(rows: list[dict]) -> None:
    header = (
        f"{'checkpoint':<24} {'frame':<22} {'grasps':>6} {'on-object':>16} {'on plate':>8} "
        f"{'median score':>12} {'predict s':>9}"
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        on = f"{percent(r['on_object_share'])} ({r['on_object']}/{r['grasps']})"
        print(
            f"{r['checkpoint_name']:<24} {r['frame']:<22} {r['grasps']:>6} {on:>16} "
            f"{r['on_base_plate']:>8} {r['median_score']:>12.3f} {r['predict_s']:>9.2f}"
        )
    print(
        f"(torch threads {torch.get_num_threads()}, load average {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} CPUs)"
    )


def write_json(args: argparse.Namespace, frames: list[tuple], rows: list[dict]) -> None:
    """``--out/real_frame.json``: the settings, each frame's segmentation and every row."""
    result = {
        "settings": {
            "top_k": args.top_k,
            "on_object_radius_m": ON_OBJECT_RADIUS_M,
            "object_min_height_m": OBJECT_MIN_HEIGHT_M,
            "plane_ransac_iterations": PLANE_RANSAC_ITERATIONS,
            "plane_inlier_threshold_m": PLANE_INLIER_THRESHOLD_M,
            "plane_ransac_seed": PLANE_RANSAC_SEED,
            "device": args.device,
            "torch_threads": torch.get_num_threads(),
            "load_average_1min": os.getloadavg()[0],
        },
        "frames": [
            {
                "name": name,
                "folder": str(files.color.parent),
                "exclude_polygon": None if polygon is None else [list(v) for v in polygon],
                "valid_pixels": int(seg.valid.sum()),
                "object_pixels": int(seg.objects.sum()),
                "excluded_pixels": int((seg.excluded & seg.valid).sum()),
                "object_share": seg.object_share,
                "plane_normal": seg.plane.normal.tolist(),
                "plane_offset_m": seg.plane.offset,
            }
            for name, files, _, polygon, seg in frames
        ],
        "results": rows,
    }
    (args.out / JSON_NAME).write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out / JSON_NAME} and {len(rows)} PNG(s)")


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    checkpoints = args.checkpoint or [default_checkpoint_path()]
    folders = args.frame or [realsense_dir()]
    ckpt_names, frame_names = unique_names(checkpoints), unique_names(folders)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
    frames = load_frames(folders, frame_names, args.exclude_polygon)
    rows = evaluate(args, checkpoints, ckpt_names, frames)
    print_table(rows)
    if args.out:
        write_json(args, frames, rows)


if __name__ == "__main__":
    main()
