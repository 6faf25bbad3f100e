"""What ``--appearance random`` costs per frame, against ``plain``, on the same scenes in one run.

    python benchmarks/bench_appearance.py [--scenes 3] [--views 4] [--resolution 1280x720] [--out J]

Makes the objects of a small dataset once (the ``tiny`` recipe's objects, 64 label points each), then
generates the same scenes (same objects, drop seeds and cameras) twice per round, plain and random,
alternating the order, and reports per frame: the view stage (render + appearance + depth noise +
image pipeline + writing), the whole scene item divided by its views, and the ratios random / plain.
The issue's budget: at most +30 % per frame.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from edgegrasp.synth.appearance import AppearanceConfig
from edgegrasp.synth.objects import build_library
from edgegrasp.synth.pipeline import make_object, make_scene, plan_scenes
from edgegrasp.synth.presets import TINY, SceneCounts

BUDGET = 1.30
"""Issue target: random appearance costs at most 30 % more per frame than plain."""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=3)
    ap.add_argument("--views", type=int, default=16, help="views per scene (16 = the small preset)")
    ap.add_argument("--resolution", default="1280x720")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    w, h = (int(v) for v in args.resolution.split("x"))
    base = replace(
        TINY,
        scenes=SceneCounts(train=args.scenes),
        views=args.views,
        width=w,
        height=h,
        objects_per_scene=(4, 6),
    )
    base = replace(base, library=replace(base.library, num_seen=6))
    library, _ = build_library(base.library, base.seed)
    plans = plan_scenes(base, library)
    rows = {"plain": [], "random": []}
    with tempfile.TemporaryDirectory() as tmp:
        roots = {m: Path(tmp) / m for m in rows}
        t = time.perf_counter()
        for root in roots.values():  # the same objects in both folders (labels do not depend on the look)
            for entry in library:
                make_object(str(root), base.camera, base, entry)
        print(f"objects: {len(library)} x 2 in {time.perf_counter() - t:.1f} s")
        for r in range(args.rounds):
            order = ["plain", "random"] if r % 2 == 0 else ["random", "plain"]
            for mode in order:
                cfg = replace(base, appearance=AppearanceConfig(mode=mode))
                for plan in plans:
                    timings = make_scene(str(roots[mode]), cfg.camera, cfg, library, plan)
                    rows[mode].append(timings)
    summary = {}
    for mode, items in rows.items():
        views = sum(base.views for _ in items)
        summary[mode] = {
            "frames": views,
            "view_stage_s_per_frame": sum(t["views_total_s"] for t in items) / views,
            "scene_item_s_per_frame": sum(t["total_s"] for t in items) / views,
            "render_s_per_frame": sum(t["render_s"] for t in items) / views,
            "appearance_s_per_frame": sum(t.get("appearance_s", 0.0) for t in items) / views,
            "noise_s_per_frame": sum(t["noise_s"] for t in items) / views,
        }
    print(f"{'per frame':28s} {'plain':>9s} {'random':>9s} {'ratio':>7s}")
    for key in summary["plain"]:
        if key == "frames":
            continue
        a, b = summary["plain"][key], summary["random"][key]
        ratio_text = f"{b / a:7.2f}" if a > 1e-3 else "      -"
        print(f"{key:28s} {a:9.3f} {b:9.3f} {ratio_text}")
    ratio = summary["random"]["scene_item_s_per_frame"] / summary["plain"]["scene_item_s_per_frame"]
    verdict = "within" if ratio <= BUDGET else "OVER"
    print(f"random / plain per frame (whole scene item): {ratio:.2f} ({verdict} the {BUDGET:.2f} budget)")
    if args.out:
        args.out.write_text(
            json.dumps(
                {"summary": summary, "ratio": ratio, "args": vars(args) | {"out": str(args.out)}}, indent=1
            )
        )
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
