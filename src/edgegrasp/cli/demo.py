"""``edgegrasp demo``: the shipped checkpoint on a bundled synthetic frame — the first command to run.

Offline, no arguments needed::

    edgegrasp demo          # writes edgegrasp_demo/{overlay.png, scene.glb, grasps.npy, grasps.json}

prints the best grasps and their GraspNet AP against the sample's ground truth.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from edgegrasp.cli.predictor_args import add_predictor_arguments, predictor_from_args
from edgegrasp.utils.outputs import check_output_dir

HELP = "run the shipped model on a bundled sample frame (start here)"
DESCRIPTION = (
    "Predict grasps on the bundled synthetic sample frame, print them with their GraspNet AP "
    "and write overlay.png, scene.glb, grasps.npy and grasps.json."
)

DEFAULT_OUT = Path("edgegrasp_demo")
"""Output folder when ``--out`` is not given (relative to the working directory)."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("demo", help=HELP, description=DESCRIPTION)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default: ./{DEFAULT_OUT})")
    p.add_argument("--sample", type=Path, default=None,
                   help="another one-frame GraspNet-layout dataset (default: the bundled sample)")
    p.add_argument("--show", type=int, default=None, help="how many of the best grasps to print")
    add_predictor_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from edgegrasp.eval.ap import APSummary
    from edgegrasp.eval.protocol import GRASPNET_PROTOCOL
    from edgegrasp.predict.demo import run_demo
    from edgegrasp.predict.outputs import format_grasps
    from edgegrasp.predict.predictor import run_info

    check_output_dir(args.out, "--out")  # before loading the model and predicting
    predictor = predictor_from_args(args)
    result = run_demo(predictor, args.out, sample_root=args.sample, info=run_info(predictor))
    ev = result.evaluation
    model = f"{predictor.model.cfg.variant}_{predictor.model.cfg.size}"
    print(f"edgegrasp demo: {model} on sample scene {result.scene_id} frame {result.ann_id} "
          f"({result.predict_s:.2f} s to predict, {result.eval_s:.2f} s to evaluate)")
    print(format_grasps(result.grasps) if args.show is None else format_grasps(result.grasps, args.show))
    summary = APSummary.from_precision(ev.precision[None])
    max_mu = GRASPNET_PROTOCOL.friction_coefficients[-1]
    print(f"GraspNet AP of this frame: {summary.ap:.1f} (AP0.8 {summary.ap08:.1f}, "
          f"AP0.4 {summary.ap04:.1f}); {len(ev.grasps)} grasps evaluated: {int(ev.collision.sum())} collide, "
          f"{int(ev.empty.sum())} empty, {int((ev.friction > 0).sum())} in force closure at mu <= {max_mu:g}")
    print("wrote " + ", ".join(str(f) for f in result.files.all()))
    return 0
