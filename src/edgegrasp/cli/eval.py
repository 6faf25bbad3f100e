"""``edgegrasp eval``: GraspNet-1Billion AP / AP0.8 / AP0.4 of a grasp dump folder (paper Table I).

Example::

    edgegrasp eval --dataset /data/graspnet --dump dump/ --split test --workers 4 --out report.json
    edgegrasp eval --dataset /data/graspnet --dump dump/ --split test_seen --edge-only --edge-px 10
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from edgegrasp.cli.runtime_args import add_executor_arguments, executor_from_args
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import InputError
from edgegrasp.eval.edge import EDGE_PX
from edgegrasp.eval.force_closure import NORMAL_METHOD
from edgegrasp.eval.runner import EvalSettings, accuracy_path, evaluate_dump, format_table
from edgegrasp.utils.outputs import check_output_file

HELP = "GraspNet AP of a dump folder"
DESCRIPTION = "GraspNet-1Billion AP (graspnetAPI's protocol) of DUMP/scene_XXXX/<camera>/NNNN.npy."

SPLIT_CHOICES = ("test_seen", "test_similar", "test_novel", "test", "all", "train")
log = logging.getLogger(__name__)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("eval", help=HELP, description=DESCRIPTION)
    p.add_argument("--dataset", required=True, type=Path, help="dataset root (GraspNet-1Billion layout)")
    p.add_argument("--dump", required=True, type=Path, help="scene_XXXX/<camera>/NNNN.npy, N x 17")
    p.add_argument("--split", default="test", choices=SPLIT_CHOICES, help="scenes (default: test)")
    p.add_argument("--scenes", default=None, help="scene ids instead of the split's: '100-102,105'")
    p.add_argument("--camera", default="realsense", help="camera folder (realsense or kinect)")
    p.add_argument("--out", type=Path, default=None, help="JSON (default DUMP/eval_<split>_<camera>.json)")
    p.add_argument("--poses", choices=("meta", "xml"), default="meta", help="object poses: meta .mat or xml")
    p.add_argument(
        "--normals", choices=("probe", "face"), default=NORMAL_METHOD, help="contact normals (default: probe)"
    )
    p.add_argument("--edge-only", action="store_true", help="edge-only AP (paper Table III)")
    p.add_argument("--edge-px", type=float, default=EDGE_PX, help=f"edge band, pixels (default {EDGE_PX:g})")
    p.add_argument("--allow-missing", action="store_true",
                   help="score the frames present when some frames of the scenes have no ground truth "
                        "(default: an error); the report lists the frames left out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_executor_arguments(p, "frame")
    p.set_defaults(func=run)


def parse_scene_ids(text: str, option: str = "--scenes") -> list[int]:
    """``"100-102,105"`` → ``[100, 101, 102, 105]`` (each id once, in the order given).

    Raises:
        InputError: not ids and ranges, a reversed range (``"5-3"``), or no id at all.
    """
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, _, hi = part.partition("-")
        try:
            first, last = int(lo), int(hi or lo)
        except ValueError:
            raise InputError(f"{option}: expected non-negative ids like '100-102,105', "
                             f"got {text!r}") from None
        if first < 0 or last < first:
            raise InputError(f"{option}: the range {part!r} is reversed or negative (write "
                             f"'{min(first, last)}-{max(first, last)}'); got {text!r}")
        out.extend(range(first, last + 1))
    if not out:
        raise InputError(f"{option}: no scene id in {text!r}")
    return list(dict.fromkeys(out))


def run(args: argparse.Namespace) -> int:
    if args.dump.exists() and not args.dump.is_dir():
        raise InputError(
            f"--dump {args.dump} is a file, not a dump folder (scene_XXXX/<camera>/NNNN.npy, as "
            "edgegrasp dump writes)"
        )
    out = args.out or args.dump / f"eval_{args.split}_{args.camera}.json"
    # name the argument the user gave: --out, or --dump whose folder holds the default report
    what = "--out" if args.out else f"the report in --dump {args.dump}"
    check_output_file(out, what)  # before the evaluation, not after it
    check_output_file(accuracy_path(out), f"the per-frame arrays of {what}")
    dataset = GraspNetDataset(args.dataset, camera=args.camera)
    settings = EvalSettings(
        pose_source=args.poses,
        edge_px=args.edge_px if args.edge_only else None,
        normal_method=args.normals,
    )
    scenes = parse_scene_ids(args.scenes) if args.scenes else None
    report = evaluate_dump(
        dataset,
        args.dump,
        split=args.split,
        scene_ids=scenes,
        settings=settings,
        workers=args.workers,
        progress=not args.no_progress,
        allow_missing=args.allow_missing,
        executor=executor_from_args(args),
    )
    print(format_table(report))
    json_path, npz_path = report.save(out)
    print(f"wrote {json_path} and {npz_path}")
    return 0
