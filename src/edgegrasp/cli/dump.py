"""``edgegrasp dump``: predictions for every frame of a split, in the GraspNet dump layout.

Example::

    edgegrasp dump --dataset /data/graspnet --split test_seen --checkpoint run/best.pt --out dump/
    edgegrasp eval --dataset /data/graspnet --dump dump/ --split test_seen

Resumable: frames already in ``dump/`` are skipped (``--overwrite`` predicts them again).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from edgegrasp.cli.eval import SPLIT_CHOICES, parse_scene_ids
from edgegrasp.cli.predictor_args import ALL_GRASPS, add_predictor_arguments, predictor_from_args
from edgegrasp.cli.runtime_args import add_executor_arguments, executor_from_args
from edgegrasp.utils.outputs import check_output_dir

HELP = "predict every frame of a split (GraspNet dump layout)"
DESCRIPTION = (
    "Predict grasps for every frame of a split into DUMP/scene_XXXX/<camera>/NNNN.npy "
    "(N x 17, camera frame), ready for `edgegrasp eval` and graspnetAPI."
)

DEFAULT_SPLIT = "test"
"""Split dumped when ``--split`` is not given and the dataset has test scenes."""
FALLBACK_SPLIT = "all"
"""Split dumped by default when the dataset has no test scene (e.g. synth data from few meshes)."""
log = logging.getLogger(__name__)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("dump", help=HELP, description=DESCRIPTION)
    p.add_argument("--dataset", required=True, type=Path, help="dataset root (GraspNet-1Billion layout)")
    p.add_argument("--split", default=None, choices=SPLIT_CHOICES,
                   help=f"scenes to predict (default: {DEFAULT_SPLIT}; {FALLBACK_SPLIT} when the dataset has "
                        "no test scene)")
    p.add_argument("--scenes", default=None,
                   help="explicit scene ids instead of the split's, e.g. '100-102,105'")
    p.add_argument("--camera", default="realsense", help="camera folder (realsense or kinect)")
    p.add_argument("--no-workspace", action="store_true",
                   help="use the whole frame instead of GraspNet's workspace mask")
    p.add_argument("--batch-size", type=int, default=1, help="frames per forward pass (default 1)")
    p.add_argument("--overwrite", action="store_true",
                   help="predict frames again even if already dumped; with another checkpoint or settings, "
                        "the folder's other frames (every scene and camera) are deleted first")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_predictor_arguments(p, top_k=ALL_GRASPS)
    add_executor_arguments(p, "batch of frames", workers=False)
    p.add_argument("--out", required=True, type=Path, help="dump folder")
    p.set_defaults(func=run)


def default_split(splits: dict[str, list[int]]) -> str:
    """``test`` when the dataset's splits give it scenes, else ``all`` (with a warning)."""
    if splits.get(DEFAULT_SPLIT):
        return DEFAULT_SPLIT
    log.warning("the dataset has no %s scene (splits: %s); dumping split %r", DEFAULT_SPLIT,
                {name: len(ids) for name, ids in splits.items()}, FALLBACK_SPLIT)
    return FALLBACK_SPLIT


def run(args: argparse.Namespace) -> int:
    from edgegrasp.data.graspnet import GraspNetDataset
    from edgegrasp.predict.dump import dump_split
    from edgegrasp.predict.predictor import run_info

    check_output_dir(args.out, "--out")  # before loading the model (a file in the way: exit 2, no traceback)
    executor = executor_from_args(args)
    scene_ids = parse_scene_ids(args.scenes) if args.scenes else None
    dataset = GraspNetDataset(args.dataset, camera=args.camera)
    split = args.split or (DEFAULT_SPLIT if args.scenes else default_split(dataset.splits()))
    predictor = predictor_from_args(args)
    summary = dump_split(
        predictor,
        dataset,
        args.out,
        split=split,
        scene_ids=scene_ids,
        use_workspace=not args.no_workspace,
        batch_size=args.batch_size,
        overwrite=args.overwrite,
        info=run_info(predictor),
        progress=not args.no_progress,
        executor=executor,
    )
    print(f"dumped {summary.written} frame(s) to {summary.root} ({summary.skipped} already there, "
          f"{summary.empty} without grasps)")
    return 0
