"""``edgegrasp synth OUT_DIR --preset {tiny,small,benchmark}``: write a labelled GraspNet-format dataset.

Parses options into a ``SynthConfig`` (preset ⊕ overrides) and calls ``synth.pipeline.run_synth``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from edgegrasp.errors import InputError

log = logging.getLogger(__name__)


def parse_resolution(text: str) -> tuple[int, int]:
    """``"1280x720"`` → (1280, 720)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"resolution must look like 1280x720, got {text!r}") from exc
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"resolution must be positive, got {text!r}")
    return w, h


def parse_scene_range(text: str) -> tuple[int, int]:
    """``"A:B"`` → (A, B): scene ids A ≤ id < B."""
    try:
        a, b = (int(v) for v in text.split(":"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"scene range must look like 0:50, got {text!r}") from exc
    if not 0 <= a < b:
        raise argparse.ArgumentTypeError(f"scene range needs 0 <= A < B, got {text!r}")
    return a, b


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "synth",
        help="generate a synthetic GraspNet-1Billion-format dataset",
        description=(
            "Physics-settled tabletop scenes of packaged (or your own) meshes, rendered RGB-D views with "
            "RealSense-like depth noise, and grasp + collision labels in GraspNet-1Billion's layout. "
            "Seeded and resumable: rerun the same command to continue an interrupted run."
        ),
    )
    p.add_argument("out_dir", type=Path, help="dataset root to create or resume")
    p.add_argument(
        "--preset", choices=("tiny", "small", "benchmark"), default="tiny", help="recipe (default: tiny)"
    )
    p.add_argument("--scenes", type=int, help="total scenes (split proportions of the preset kept)")
    p.add_argument("--views", type=int, help="camera views per scene")
    p.add_argument(
        "--resolution", type=parse_resolution, help="image size WxH (default of presets: see docs)"
    )
    p.add_argument("--points-per-object", type=int, help="grasp label points per object")
    p.add_argument("--objects", type=int, help="seen objects in the library (similar / novel scale with it)")
    p.add_argument(
        "--mesh-dir", type=Path, help="folder of OBJ/PLY/STL meshes (optionally seen/ similar/ novel/)"
    )
    p.add_argument(
        "--mesh-scale", type=float, help="unit scale of --mesh-dir meshes to metres (0.001 for mm)"
    )
    p.add_argument(
        "--household-dir",
        type=Path,
        help="folder of household meshes (e.g. YCB, one folder per object, metres) added beside the "
        "packaged shapes, dealt into seen/similar/novel",
    )
    p.add_argument(
        "--appearance",
        choices=("plain", "random"),
        help="plain: one brown table, one colour per object, clean images; random: randomised tables, "
        "textures, light, camera, image noise, fixtures and bins (default of small/benchmark)",
    )
    p.add_argument("--no-noise", action="store_true", help="write clean rendered depth (no RealSense noise)")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    p.add_argument("--seed", type=int, help="master seed (default: the preset's, 0)")
    p.add_argument("--scene-range", type=parse_scene_range, help="make only scenes A <= id < B (sharding)")
    p.add_argument(
        "--preview",
        nargs="?",
        const=True,
        default=False,
        metavar="PNG",
        help="write a contact sheet PNG (default OUT_DIR/preview.png)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from edgegrasp.synth.pipeline import run_synth
    from edgegrasp.synth.presets import get_preset

    if args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    config = get_preset(args.preset).with_overrides(
        scenes=args.scenes,
        views=args.views,
        resolution=args.resolution,
        points_per_object=args.points_per_object,
        objects=args.objects,
        mesh_dir=str(args.mesh_dir) if args.mesh_dir else None,
        mesh_scale=args.mesh_scale,
        seed=args.seed,
        noise=False if args.no_noise else None,
        appearance=args.appearance,
        household_dir=str(args.household_dir) if args.household_dir else None,
    )
    summary = run_synth(
        args.out_dir, config, scene_range=args.scene_range, workers=args.workers, progress=not args.quiet
    )
    print(
        f"synth {args.preset} -> {args.out_dir}: objects made {summary.objects_made} "
        f"(already done {summary.objects_skipped}) in {summary.object_time_s:.1f} s; scenes made "
        f"{summary.scenes_made} (already done {summary.scenes_skipped}) in {summary.scene_time_s:.1f} s"
    )
    if args.preview:
        from edgegrasp.synth.preview import write_preview

        out = args.out_dir / "preview.png" if args.preview is True else Path(args.preview)
        print(f"preview: {write_preview(args.out_dir, out)}")
    return 0
