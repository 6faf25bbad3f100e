"""In-process ``GraspPredictor.predict`` of two source trees, interleaved call by call (issue 24's speed-up).

    python benchmarks/bench_predict_vs.py --base /path/to/old/checkout [--new .] [--calls 21] [--threads 2] \
        [--json out.json]

* Each tree (its ``src`` on ``PYTHONPATH``) gets one long-lived worker process that loads the shipped
  checkpoint of *that* tree once and warms up (``--warmup`` calls); then the parent asks the two workers
  for one timed ``predict`` each, in turn (base, new, base, new, …), ``--calls`` times. Only one worker
  computes at a time, so both see the same machine, and a drift in its speed hits both alike.
* Frame: the shared real RealSense frame from its files (``color.png``, ``depth.png``, ``meta.mat``,
  ``workspace_mask.png``: what a user's call reads), as ``bench_predict.py`` finds it.
* Reported: each tree's median, the ratio of the medians, the median of the call-by-call ratios, and
  whether the two trees' grasps are the same: the same count and order, identical rotations,
  translations, heights, depths and object ids, and scores / widths within :data:`SAME_GRASP_TOLERANCE`
  (a changed order of float additions moves them by ~1e-7; a different grasp moves them by far more).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from bench_real_frame import realsense_dir

REPO = Path(__file__).resolve().parents[1]
SAME_GRASP_TOLERANCE = 1e-6
"""Largest score / width difference between two trees' grasps that still counts as the same grasps."""
FLOAT_COLUMNS = (0, 1)
"""graspnetAPI columns compared with the tolerance (score, width); the other 15 must be identical."""

WORKER = r"""
import sys, time, logging
import numpy as np, torch
torch.set_num_threads(int(sys.argv[1]))
logging.disable(logging.WARNING)
try:
    from edgegrasp.predict.predictor import GraspPredictor
    from edgegrasp.predict.checkpoint import default_checkpoint_path
except ImportError:  # a tree from before edgegrasp/predict/ (issue 23): the root modules
    from edgegrasp.predictor import GraspPredictor, default_checkpoint_path
root, warmup, out, preference = sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
call = dict(rgb=f"{root}/color.png", depth=f"{root}/depth.png", intrinsics=f"{root}/meta.mat",
            mask=f"{root}/workspace_mask.png")
p = GraspPredictor.from_checkpoint(default_checkpoint_path())
if preference != "default":
    from dataclasses import replace
    p.config = replace(p.config, depth_preference=float(preference))
for _ in range(warmup):
    p.predict(**call)
print("ready", flush=True)
for line in sys.stdin:
    t = time.perf_counter()
    g = p.predict(**call)
    print(f"{time.perf_counter() - t:.6f}", flush=True)
np.save(out, g.to_array())
"""


def start(tree: Path, threads: int, frame: Path, warmup: int, out: Path, preference: float | None
          ) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(tree / "src"), "OMP_NUM_THREADS": str(threads)}
    pref = "default" if preference is None else repr(preference)
    argv = [sys.executable, "-c", WORKER, str(threads), str(frame), str(warmup), str(out), pref]
    proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=tree)
    if proc.stdout.readline().strip() != "ready":
        raise SystemExit(f"worker of {tree} did not start")
    return proc


def timed_call(proc: subprocess.Popen) -> float:
    proc.stdin.write("go\n")
    proc.stdin.flush()
    return float(proc.stdout.readline())


def same_grasps(a: np.ndarray, b: np.ndarray) -> dict:
    if a.shape != b.shape:
        return {"same": False, "why": f"{len(a)} vs {len(b)} grasps"}
    exact = [c for c in range(a.shape[1]) if c not in FLOAT_COLUMNS]
    float_diff = float(np.abs(a[:, FLOAT_COLUMNS] - b[:, FLOAT_COLUMNS]).max()) if len(a) else 0.0
    identical = bool(np.array_equal(a[:, exact], b[:, exact]))
    return {"same": identical and float_diff <= SAME_GRASP_TOLERANCE,
            "bit_identical": bool(np.array_equal(a, b)), "other_columns_identical": identical,
            "max_score_width_diff": float_diff, "grasps": len(a)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", type=Path, required=True, help="the old source tree (a git worktree)")
    ap.add_argument("--new", type=Path, default=REPO, help="the new source tree (default: this one)")
    ap.add_argument("--calls", type=int, default=21, help="timed calls per tree, interleaved")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--depth-preference", type=float, default=None,
                    help="decode both trees with this PredictorConfig.depth_preference (default: each "
                         "tree's own default; trees whose defaults differ give other grasps)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    frame = realsense_dir()
    if not (frame / "color.png").is_file():
        raise SystemExit(f"the shared real frame is not at {frame} (set EDGEGRASP_REALSENSE_EXAMPLE)")
    with tempfile.TemporaryDirectory() as tmp:
        outs = {name: Path(tmp) / f"{name}.npy" for name in ("base", "new")}
        trees = {"base": args.base, "new": args.new}
        pref = args.depth_preference
        procs = {name: start(tree.resolve(), args.threads, frame, args.warmup, outs[name], pref)
                 for name, tree in trees.items()}
        times: dict[str, list[float]] = {"base": [], "new": []}
        for _ in range(args.calls):
            for name in ("base", "new"):
                times[name].append(timed_call(procs[name]))
        for proc in procs.values():
            proc.stdin.close()
            proc.wait(timeout=120)
        grasps = same_grasps(np.load(outs["base"]), np.load(outs["new"]))
    med = {name: statistics.median(ts) for name, ts in times.items()}
    result = {
        "threads": args.threads, "calls": args.calls, "load_average": os.getloadavg()[0],
        "depth_preference": args.depth_preference,
        "base_median_s": med["base"], "new_median_s": med["new"],
        "ratio_of_medians": med["new"] / med["base"],
        "median_pair_ratio": statistics.median(n / b for n, b in zip(times["new"], times["base"])),
        "base_s": times["base"], "new_s": times["new"], "grasps": grasps,
    }
    print(f"base {med['base']:.3f} s, new {med['new']:.3f} s (medians of {args.calls} interleaved calls, "
          f"{args.threads} threads): new / base {result['ratio_of_medians']:.3f} "
          f"(median pair ratio {result['median_pair_ratio']:.3f}); same grasps: {grasps}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
