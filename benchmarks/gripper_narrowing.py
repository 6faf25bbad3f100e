"""How many grasps a narrower gripper keeps when wide grasps are narrowed where the object allows
(``PredictorConfig.narrow_clearance``) against dropping them (``narrow_clearance=None``).

    python benchmarks/gripper_narrowing.py [--frame DIR] [--checkpoint CKPT] [--gripper franka_hand]

On one GraspNet-layout frame (default the shared RealSense frame): the decoded grasps wider than the
gripper's opening, then the predictor's output (collision filter, NMS) both ways: all grasps and the
top 50, with how many of them were narrowed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from edgegrasp.grasp.gripper import resolve_gripper
from edgegrasp.predict.predictor import GraspPredictor

SHARED_FRAME = Path(__file__).resolve().parents[2] / "shared" / "data" / "realsense_example"
TOP_K = 50


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frame", type=Path, default=SHARED_FRAME)
    ap.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    ap.add_argument("--gripper", default="franka_hand")
    args = ap.parse_args(argv)
    if not (args.frame / "color.png").is_file():
        raise SystemExit(f"no frame at {args.frame} (color.png, depth.png, meta.mat, workspace_mask.png)")
    gripper = resolve_gripper(args.gripper)
    p = GraspPredictor.from_checkpoint(args.checkpoint)
    files = [str(args.frame / n) for n in ("color.png", "depth.png", "meta.mat")]
    mask = args.frame / "workspace_mask.png"
    kw = {"mask": str(mask)} if mask.is_file() else {}
    decoded = p.with_config(top_k=None, nms=False, collision_thresh=None).predict(*files, **kw)
    wide = int((decoded.widths > gripper.max_width).sum())
    print(f"{args.frame.name}: {len(decoded)} decoded grasps, {wide} wider than the {args.gripper}'s "
          f"{gripper.max_width:g} m")
    for label, clearance in (("narrowed", p.config.narrow_clearance), ("dropped", None)):
        q = p.with_config(gripper=gripper, narrow_clearance=clearance, top_k=None)
        every = q.predict(*files, **kw)
        top = q.with_config(top_k=TOP_K).predict(*files, **kw)
        at_max = [int(np.isclose(g.widths, gripper.max_width, rtol=0, atol=1e-9).sum()) for g in (every, top)]
        print(f"  wide grasps {label:>8}: {len(every)} grasps ({at_max[0]} at the full opening), "
              f"top {TOP_K}: {at_max[1]} at the full opening")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
