"""``edgegrasp graspness``: cache point-wise graspness maps of a split (GSNet labels, CPU, resumable).

Example::

    edgegrasp graspness --dataset /data/graspnet --split train --workers 4
"""

from __future__ import annotations

import argparse
from pathlib import Path

from edgegrasp.cli.eval import parse_scene_ids
from edgegrasp.cli.runtime_args import add_executor_arguments, executor_from_args
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError
from edgegrasp.labels.graspness import GRASPNESS_DIR, generate_graspness
from edgegrasp.utils.outputs import check_output_dir, output_errors

HELP = "cache point-wise graspness labels"
DESCRIPTION = f"Point-wise graspness per frame -> ROOT/{GRASPNESS_DIR}/scene_XXXX/<camera>/NNNN.npy."


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("graspness", help=HELP, description=DESCRIPTION)
    p.add_argument("--dataset", required=True, type=Path, help="dataset root (GraspNet-1Billion layout)")
    p.add_argument("--split", default="train", help="split whose scenes are processed (default: train)")
    p.add_argument("--scenes", default=None, help="scene ids instead of the split's: '0-9,12'")
    p.add_argument("--camera", default="realsense", help="camera folder (realsense or kinect)")
    p.add_argument("--overwrite", action="store_true", help="recompute frames that already have a map")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_executor_arguments(p, "scene")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    dataset = GraspNetDataset(args.dataset, camera=args.camera)
    if args.scenes:
        scenes = parse_scene_ids(args.scenes)  # asked for by id: a missing one is an error
    else:  # a split: the scenes of it that are on disk (a partly generated dataset trains on those too)
        on_disk = set(dataset.scenes_on_disk())
        listed = dataset.scene_ids(args.split)
        scenes = [s for s in listed if s in on_disk]
        if not scenes:
            raise DatasetError(f"{dataset.root}: no scene of split {args.split!r} on disk")
        if len(scenes) < len(listed):
            print(f"graspness: {len(scenes)} of the {len(listed)} scenes of split {args.split!r} are on disk")
    if sum(len(dataset.ann_ids(s)) for s in scenes) == 0:
        what = f"split {args.split!r}" if not args.scenes else f"--scenes {args.scenes}"
        raise DatasetError(
            f"{dataset.root}: the {len(scenes)} scene(s) of {what} hold no frames for camera "
            f"{args.camera!r} (no meta/*.mat, depth/*.png or rgb/*.png in scenes/scene_XXXX/{args.camera}/)"
        )
    # a read-only dataset, or a file where the cache goes: one named error before any work
    cache = check_output_dir(dataset.root / GRASPNESS_DIR, "the graspness cache")
    with output_errors(cache):
        result = generate_graspness(dataset, scenes, args.workers, args.overwrite, not args.no_progress,
                                    executor=executor_from_args(args))
    print(
        f"graspness: {result.written} frame(s) written, {result.skipped} already cached, "
        f"under {dataset.root / GRASPNESS_DIR}"
    )
    return 0
