"""``edgegrasp predict``: grasps for one RGB-D frame from your camera.

Example::

    edgegrasp predict --rgb color.png --depth depth.png --intrinsics meta.mat --mask workspace_mask.png \
        --out out/

writes ``out/grasps.npy`` (N × 17, graspnetAPI), ``out/grasps.json``, ``out/overlay.png`` and
``out/scene.glb``, all in the camera frame, metres (docs/frames.md: going to a robot base).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from edgegrasp.cli.predictor_args import add_predictor_arguments, predictor_from_args, run_info
from edgegrasp.predictor_config import DEFAULT_DEPTH_SCALE, WorkspaceBox
from edgegrasp.utils.outputs import check_output_dir

log = logging.getLogger(__name__)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "predict",
        help="grasps for one RGB-D frame",
        description="7-DoF grasps for one RGB-D frame (depth aligned to colour), camera frame, metres.",
    )
    p.add_argument("--rgb", required=True, type=Path, help="colour image (PNG/JPEG)")
    p.add_argument("--depth", required=True, type=Path,
                   help="depth aligned to the colour image (16-bit PNG or .npy)")
    p.add_argument("--intrinsics", required=True, type=Path,
                   help="camera intrinsics: K.json (fx, fy, cx, cy, width, height), GraspNet meta.mat "
                        "or camK.npy")
    p.add_argument("--depth-scale", type=float, default=None,
                   help="raw depth units per metre (1000 = millimetres, 1 = metres; default: the "
                        f"factor_depth of a meta.mat --intrinsics, else {DEFAULT_DEPTH_SCALE:g}); with a "
                        "meta.mat it must match its factor_depth")
    p.add_argument("--mask", type=Path, default=None, help="workspace mask image (nonzero = inside)")
    p.add_argument("--box", type=float, nargs=6, default=None, metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
                   help="workspace box in the camera frame, metres (min corner, max corner)")
    add_predictor_arguments(p)
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from edgegrasp.data.meta import resolve_depth_scale
    from edgegrasp.prediction_outputs import format_grasps, write_prediction

    check_output_dir(args.out, "--out")  # before loading the model and predicting
    predictor = predictor_from_args(args)
    box = WorkspaceBox(tuple(args.box[:3]), tuple(args.box[3:])) if args.box else None
    frame = predictor.make_frame(args.rgb, args.depth, args.intrinsics, mask=args.mask, workspace=box,
                                 depth_scale=args.depth_scale)
    grasps = predictor.predict_frame(frame)
    t = predictor.last_timings
    info = {**run_info(predictor), "rgb": str(args.rgb), "depth": str(args.depth),
            "intrinsics_file": str(args.intrinsics),
            "depth_scale": resolve_depth_scale(args.depth_scale, args.intrinsics, DEFAULT_DEPTH_SCALE)}
    files = write_prediction(args.out, frame, grasps, info)
    model = f"{predictor.model.cfg.variant}_{predictor.model.cfg.size}"
    print(f"{len(grasps)} grasps ({model}, {t.total_s:.2f} s: "
          f"prepare {t.prepare_s:.2f}, network {t.forward_s:.2f}, post {t.postprocess_s:.2f})")
    print(format_grasps(grasps))
    print("wrote " + ", ".join(str(f) for f in files.all()))
    return 0
