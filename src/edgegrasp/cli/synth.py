"""``edgegrasp synth OUT_DIR --preset {tiny,small,benchmark}``: write a labelled GraspNet-format dataset.

Parses options into a ``SynthConfig`` (preset ⊕ overrides) and calls ``synth.pipeline.run_synth``.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from pathlib import Path

from edgegrasp.cli.runtime_args import add_executor_arguments, executor_from_args
from edgegrasp.utils.outputs import check_output_dir, check_output_file

HELP = "generate a synthetic GraspNet-1Billion-format dataset"
DESCRIPTION = (
    "Physics-settled tabletop scenes of packaged (or your own, --mesh-dir) meshes, rendered RGB-D "
    "views with RealSense-like depth noise, and grasp + collision labels in GraspNet-1Billion's "
    "layout. Seeded and resumable: rerun the same command to continue an interrupted run (Ctrl-C "
    "exits with 130; temporary files of a killed run are removed at the next start)."
)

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


def parse_mesh_scale(text: str) -> float:
    """A positive, finite unit factor (0.001 for millimetres)."""
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"mesh scale must be a number, got {text!r}") from exc
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"mesh scale must be positive (0.001 for millimetres), got {text!r}")
    return value


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("synth", help=HELP, description=DESCRIPTION)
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
        "--mesh-dir",
        type=Path,
        help="your meshes INSTEAD of the packaged objects: OBJ(+MTL+texture)/PLY/STL/GLB/glTF files, or one "
        "folder per object. Files directly in DIR (or in DIR/seen/) are seen objects (train and test_seen "
        "scenes); DIR/similar/ and DIR/novel/ hold the test_similar and test_novel objects. Unreadable, "
        "mis-sized or unrepairable meshes are skipped; a table at the end lists every mesh",
    )
    p.add_argument(
        "--mesh-scale",
        type=parse_mesh_scale,
        help="unit scale of --mesh-dir meshes to metres, > 0 (0.001 for millimetres; default 1)",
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
    add_executor_arguments(p, "object or scene")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from edgegrasp.synth.pipeline import run_synth
    from edgegrasp.synth.presets import get_preset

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
    check_output_dir(args.out_dir, "OUT_DIR")
    if args.preview not in (True, False):
        check_output_file(args.preview, "--preview")
    try:
        summary = run_synth(
            args.out_dir, config, scene_range=args.scene_range, workers=args.workers, progress=not args.quiet,
            executor=executor_from_args(args),
        )
    except KeyboardInterrupt as stop:  # Ctrl-C 130, SIGTERM 143
        from edgegrasp.runtime import exit_code

        print(
            "edgegrasp synth: interrupted; finished objects and scenes are kept, rerun the same command "
            "to resume",
            file=sys.stderr,
        )
        return exit_code(stop)
    if summary.meshes:
        print(format_mesh_table(summary.meshes))
    for warning in summary.warnings:
        print(f"edgegrasp synth: warning: {warning}", file=sys.stderr)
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


def format_mesh_table(meshes) -> str:
    """The end-of-run table of user / household meshes (``synth.objects.MeshReport``): used, repaired or
    skipped, and why."""
    counts = {k: sum(m.status == k for m in meshes) for k in ("used", "repaired", "skipped")}
    rows = [("split", "mesh", "status", "why")]
    for m in meshes:
        why = m.note
        for prefix in (f"{m.name} ({m.path}): ", f"{m.path}: "):
            if why.startswith(prefix):
                why = why[len(prefix) :]
        rows.append((m.split, m.name, m.status, why))
    widths = [max(len(r[k]) for r in rows) for k in range(3)]
    lines = [
        f"meshes: {counts['used']} used, {counts['repaired']} repaired, {counts['skipped']} skipped "
        f"(of {len(meshes)})"
    ]
    lines += ["  " + "  ".join(c.ljust(w) for c, w in zip(r[:3], widths)) + "  " + r[3] for r in rows]
    return "\n".join(line.rstrip() for line in lines)
