"""``edgegrasp predict``: grasps for one RGB-D frame from your camera, or for every frame that arrives in
a folder (``--watch``, the model loaded once).

Example::

    edgegrasp predict --rgb color.png --depth depth.png --intrinsics meta.mat --mask workspace_mask.png \
        --out out/

writes ``out/grasps.npy`` (N × 17, graspnetAPI), ``out/grasps.json``, ``out/overlay.png`` and
``out/scene.glb``, all in the camera frame, metres (docs/frames.md: going to a robot base).

    edgegrasp predict --watch frames/ --intrinsics meta.mat --out out/

answers each complete frame folder ``frames/NAME/`` (colour, depth, a ``READY`` marker written last;
:mod:`edgegrasp.predict.watch`) with the same four files in ``out/NAME/`` until Ctrl-C.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from edgegrasp.cli.predictor_args import add_predictor_arguments, predictor_from_args
from edgegrasp.errors import InputError
from edgegrasp.predict.config import DEFAULT_DEPTH_SCALE, WorkspaceBox
from edgegrasp.predict.watch import (
    DEFAULT_POLL_S,
    READY_MARKER,
    FrameResult,
    WatchDefaults,
    format_result,
    watch_folder,
)
from edgegrasp.utils.outputs import check_output_dir

HELP = "grasps for one RGB-D frame (or each frame arriving in a folder: --watch)"
DESCRIPTION = (
    "7-DoF grasps for one RGB-D frame (depth aligned to colour), camera frame, metres. "
    "With --watch, every complete frame folder arriving in a folder, the model loaded once."
)

log = logging.getLogger(__name__)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("predict", help=HELP, description=DESCRIPTION)
    _add_frame_arguments(p)
    add_predictor_arguments(p)
    _add_output_arguments(p)
    p.set_defaults(func=run)


def _add_frame_arguments(p: argparse.ArgumentParser) -> None:
    """The frame: ``--rgb``, ``--depth`` (or ``--cloud``), ``--intrinsics``, ``--depth-scale``, ``--mask``,
    ``--box``."""
    p.add_argument("--rgb", type=Path, default=None, help="colour image (PNG/JPEG); required without --watch")
    p.add_argument(
        "--depth",
        type=Path,
        default=None,
        help="depth aligned to the colour image (16-bit PNG or .npy); required without --watch",
    )
    p.add_argument(
        "--intrinsics",
        type=Path,
        default=None,
        help="camera intrinsics: K.json (fx, fy, cx, cy, width, height), GraspNet meta.mat "
        "or camK.npy; required without --watch (with it: for frames without their own)",
    )
    p.add_argument(
        "--depth-scale",
        type=float,
        default=None,
        help="raw depth units per metre (1000 = millimetres, 1 = metres; default: the "
        f"factor_depth of a meta.mat --intrinsics, else {DEFAULT_DEPTH_SCALE:g}); with a "
        "meta.mat it must match its factor_depth",
    )
    p.add_argument(
        "--cloud",
        type=Path,
        default=None,
        metavar="FILE.npy",
        help="an organized (H, W, 3) point cloud, metres, camera frame (NaN or z <= 0 = no reading) instead "
        "of --depth; --rgb gives its colours, --intrinsics are recovered from its grid when not given",
    )
    p.add_argument("--mask", type=Path, default=None, help="workspace mask image (nonzero = inside)")
    p.add_argument("--target-mask", type=Path, default=None,
                   help="mask image of the object to grasp (nonzero = wanted, e.g. a detector's instance "
                        "mask): only grasps on it, checked for collisions against the whole workspace")
    p.add_argument("--rules", choices=("none", "recommended"), default="none",
                   help="recommended: order the grasps as simgrasp --rules recommended chooses them (the "
                        "table and gravity from the workspace's dominant plane: approach within 20 degrees "
                        "of down first, centred copies, a cloud check with 5 mm clearance and hidden space, "
                        "the shipped stability model's P(lifted); --lift-above-plane 0.006 unless given); "
                        "grasps.npy[0] is then the choice, and grasps.json records P(lifted) (fitted for the "
                        "shipped checkpoint). none: by score (default)")
    p.add_argument(
        "--box",
        type=float,
        nargs=6,
        default=None,
        metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
        help="workspace box in the camera frame, metres (min corner, max corner)",
    )


def _add_output_arguments(p: argparse.ArgumentParser) -> None:
    """Where the answers go: ``--out``, ``--html``, and ``--watch`` with ``--max-frames`` and ``--poll``."""
    p.add_argument(
        "--out", required=True, type=Path, help="output folder (with --watch: one subfolder per frame)"
    )
    p.add_argument(
        "--watch",
        type=Path,
        default=None,
        metavar="DIR",
        help="keep the model loaded and answer each frame folder DIR/NAME/ (color.png, depth.png, "
        f"optional meta.mat / K.json / camK.npy and workspace_mask.png, and a {READY_MARKER} "
        "file written last) with OUT/NAME/; until Ctrl-C",
    )
    p.add_argument(
        "--html",
        action="store_true",
        help="also write OUT/viewer.html: one self-contained 3-D page of the scene and the grasps "
        "(edgegrasp view OUT does the same for any output folder)",
    )
    p.add_argument(
        "--max-frames",
        type=int,
        default=None,
        help="with --watch: stop after this many frames (default: run until Ctrl-C)",
    )
    p.add_argument(
        "--poll",
        type=float,
        default=DEFAULT_POLL_S,
        help=f"with --watch: seconds between looks at DIR (default {DEFAULT_POLL_S:g})",
    )


def _with_robot_rules(args: argparse.Namespace):
    """The predictor of the options and the ``RobotRules`` of ``--rules`` (None: by score);
    ``recommended`` also lifts the grasps clear of the table (``--lift-above-plane``, the episode's table
    margin) unless that is given (``predict.robot_rules.predictor_changes``)."""
    from edgegrasp.predict.robot_rules import RobotRules, predictor_changes

    predictor = predictor_from_args(args)
    if getattr(args, "rules", "none") != "recommended":
        return predictor, None
    rules = RobotRules.recommended()
    return predictor.with_config(**predictor_changes(rules, predictor.config)), rules


def _box(args: argparse.Namespace) -> WorkspaceBox | None:
    return WorkspaceBox(tuple(args.box[:3]), tuple(args.box[3:])) if args.box else None


def run(args: argparse.Namespace) -> int:
    if args.watch is not None:
        return run_watch(args)
    if args.cloud is not None:
        given = [f"--{name.replace('_', '-')}" for name in ("depth", "depth_scale")
                 if getattr(args, name) is not None]
        if given:
            raise InputError(f"{' and '.join(given)} cannot be combined with --cloud (its z is the depth, in "
                             "metres)")
    else:
        missing = [f"--{name}" for name in ("rgb", "depth", "intrinsics") if getattr(args, name) is None]
        if missing:
            raise InputError(f"{', '.join(missing)} required (or --cloud FILE.npy, or --watch DIR)")
    from edgegrasp.predict.outputs import format_grasps
    from edgegrasp.predict.single_frame import predict_single_frame

    check_output_dir(args.out, "--out")  # before loading the model and predicting
    predictor, rules = _with_robot_rules(args)
    result = predict_single_frame(predictor, args.out, args.rgb, args.depth, args.intrinsics, mask=args.mask,
                                  workspace=_box(args), depth_scale=args.depth_scale, cloud=args.cloud,
                                  target=args.target_mask, rules=rules)
    frame, grasps, files = result.frame, result.grasps, result.files
    t = predictor.last_timings
    model = f"{predictor.model.cfg.variant}_{predictor.model.cfg.size}"
    print(
        f"{len(grasps)} grasps ({model}, {t.total_s:.2f} s: "
        f"prepare {t.prepare_s:.2f}, network {t.forward_s:.2f}, post {t.postprocess_s:.2f})"
    )
    print(format_grasps(grasps, by_score=result.robot_rules is None))
    if result.robot_rules is not None:
        clear, p = result.robot_rules["clear"], result.robot_rules["p_lifted"]
        first = f"; the first: P(lifted) {p[0]:.2f}" if clear and clear[0] and p[0] is not None else ""
        print(f"rules (recommended): {sum(clear)} grasp(s) pass the cloud check, in the rules' order{first}")
    written = [str(f) for f in files.all()]
    if args.html:
        from edgegrasp.cli.view import VIEWER_HTML
        from edgegrasp.predict.outputs import scene_points
        from edgegrasp.viz.html_viewer import write_viewer

        points, colors = scene_points(frame)
        page = write_viewer(args.out / VIEWER_HTML, points, colors, grasps, predictor.config.gripper,
                            Path(args.out).resolve().name, frame.intrinsics)
        written.append(str(page))
    print("wrote " + ", ".join(written))
    return 0


def run_watch(args: argparse.Namespace) -> int:
    """``--watch DIR``: the model loaded once, then one line per frame until Ctrl-C or ``--max-frames``."""
    given = [f"--{name}" for name in ("rgb", "depth") if getattr(args, name) is not None]
    if args.html:
        raise InputError("--html is for one frame; for a watched frame run: edgegrasp view OUT/NAME")
    if given:
        raise InputError(
            f"{' and '.join(given)} cannot be combined with --watch (each frame folder brings its own images)"
        )
    if not args.watch.is_dir():
        raise InputError(f"--watch {args.watch}: not a folder")
    out = check_output_dir(args.out, "--out")
    from edgegrasp.predict.predictor import run_info

    predictor, rules = _with_robot_rules(args)
    defaults = WatchDefaults(args.intrinsics, args.mask, _box(args), args.depth_scale)
    print(
        f"watching {args.watch} for frame folders with a {READY_MARKER} file; outputs in {out}/NAME/ "
        "(Ctrl-C stops)",
        flush=True,
    )
    answered = []

    def report(result: FrameResult) -> None:
        answered.append(result)
        print(format_result(result), flush=True)

    try:
        watch_folder(
            predictor,
            args.watch,
            out,
            defaults,
            info=run_info(predictor),
            max_frames=args.max_frames,
            poll_s=args.poll,
            on_result=report,
            rules=rules,
        )
    except KeyboardInterrupt:  # the normal way to end a watcher: a summary line, exit code 0
        print(f"stopped (Ctrl-C) after {len(answered)} frame(s)")
        return 0
    print(f"{len(answered)} frame(s) answered")
    return 0
