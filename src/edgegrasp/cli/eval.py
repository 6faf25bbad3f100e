"""``edgegrasp eval``: GraspNet-1Billion AP / AP0.8 / AP0.4 of a grasp dump folder (paper Table I).

Example::

    edgegrasp eval --dataset /data/graspnet --dump dump/ --split test --workers 4 --out report.json
    edgegrasp eval --dataset /data/graspnet --dump dump/ --split test_seen --edge-only --edge-px 10
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.eval.edge import EDGE_PX
from edgegrasp.eval.force_closure import NORMAL_METHOD
from edgegrasp.eval.runner import EvalReport, EvalSettings, evaluate_dump

SPLIT_CHOICES = ("test_seen", "test_similar", "test_novel", "test", "all", "train")
log = logging.getLogger(__name__)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "eval",
        help="GraspNet AP of a dump folder",
        description="GraspNet-1Billion AP (graspnetAPI's protocol) of DUMP/scene_XXXX/<camera>/NNNN.npy.",
    )
    p.add_argument("--dataset", required=True, type=Path, help="dataset root (GraspNet-1Billion layout)")
    p.add_argument("--dump", required=True, type=Path, help="scene_XXXX/<camera>/NNNN.npy, N x 17")
    p.add_argument("--split", default="test", choices=SPLIT_CHOICES, help="scenes (default: test)")
    p.add_argument("--scenes", default=None, help="scene ids instead of the split's: '100-102,105'")
    p.add_argument("--camera", default="realsense", help="camera folder (realsense or kinect)")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    p.add_argument("--out", type=Path, default=None, help="JSON (default DUMP/eval_<split>_<camera>.json)")
    p.add_argument("--poses", choices=("meta", "xml"), default="meta", help="object poses: meta .mat or xml")
    p.add_argument(
        "--normals", choices=("probe", "face"), default=NORMAL_METHOD, help="contact normals (default: probe)"
    )
    p.add_argument("--edge-only", action="store_true", help="edge-only AP (paper Table III)")
    p.add_argument("--edge-px", type=float, default=EDGE_PX, help=f"edge band, pixels (default {EDGE_PX:g})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def parse_scene_ids(text: str) -> list[int]:
    """``"100-102,105"`` → ``[100, 101, 102, 105]``."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, _, hi = part.partition("-")
        try:
            out.extend(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            raise ValueError(f"--scenes: expected ids like '100-102,105', got {text!r}") from None
    return out


def format_table(report: EvalReport) -> str:
    """Rows per split: frames, AP, AP0.8, AP0.4 (percent), like the paper's Table I."""
    title = "edge-only AP" if report.settings.edge_px is not None else "AP"
    lines = [f"{'split':<14}{'frames':>8}{title:>14}{'AP0.8':>9}{'AP0.4':>9}"]
    for name, s in report.split_summaries().items():
        lines.append(f"{name:<14}{s.num_frames:>8d}{s.ap:>14.2f}{s.ap08:>9.2f}{s.ap04:>9.2f}")
    missing = sum(f.status == "missing" for f in report.frames)
    if missing:
        lines.append(f"({missing} frame(s) had no dump file and count as zero)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.workers < 1:
        raise ValueError(f"--workers must be ≥ 1, got {args.workers}")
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
    )
    print(format_table(report))
    out = args.out or args.dump / f"eval_{args.split}_{args.camera}.json"
    json_path, npz_path = report.save(out)
    print(f"wrote {json_path} and {npz_path}")
    return 0
