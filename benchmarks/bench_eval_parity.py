#!/usr/bin/env python3
"""Parity and speed of ``edgegrasp eval`` against graspnetAPI's own evaluator, on the same dumps.

For each dump kind (ground-truth label grasps, the same with 2 mm / 2° and 5 mm / 5° noise, random
poses) it writes dumps with the oracle's ``make_label_dump.py``, breaks score ties, scores them with
graspnetAPI (``graspnet_oracle.py``: graspnetAPI 1.2.11 ``eval_grasp``, the body of ``eval_scene``)
and with edgegrasp, both single process, and prints both APs, |ΔAP| and the per-frame speed ratio.

Score ties: label dumps score ``1.1 − μ`` in 0.1 steps, so hundreds of grasps share a score and which
of them survive NMS / top-10 / top-50 depends on the sort algorithm (graspnetAPI's unstable
``argsort`` against edgegrasp's stable sort). To compare the metrics and not the tie order, a seeded
``U(0, 1e-3)`` is added to every score (levels stay 0.1 apart) unless ``--keep-ties``.

Timing: both sides load their object models before the clock starts; a frame's time covers reading
the dump and the poses and evaluating it. Needs the graspnetAPI side environment
(``EDGEGRASP_ORACLE_PYTHON`` or ``--oracle-python``) and the oracle tools (``--oracle-tools``, default
``<repo>/../shared/tools/graspnet_oracle``).

Example::

    EDGEGRASP_ORACLE_PYTHON=/work/gn_oracle_venv/bin/python \\
        python benchmarks/bench_eval_parity.py --dataset /work/data/gn_prim --scenes 0
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from edgegrasp.cli.eval import parse_scene_ids
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.eval.ap import APSummary
from edgegrasp.eval.runner import EvalSettings, FrameEvaluator

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TOOLS = REPO.parent / "shared" / "tools" / "graspnet_oracle"
DUMP_KINDS = {
    "gt": ["--mode", "label", "--seed", "0"],
    "gt+2mm/2deg": ["--mode", "label", "--trans-noise", "0.002", "--rot-noise-deg", "2", "--seed", "1"],
    "gt+5mm/5deg": ["--mode", "label", "--trans-noise", "0.005", "--rot-noise-deg", "5", "--seed", "2"],
    "random": ["--mode", "random", "--seed", "3"],
}
"""make_label_dump.py arguments per dump kind."""
TIE_BREAK = 1e-3
"""Upper bound of the uniform score jitter that breaks ties (label scores are 0.1 apart)."""
TIE_SEED = 0


def run(cmd: list[str]) -> str:
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"command failed ({done.returncode}): {' '.join(cmd)}\n{done.stderr[-3000:]}")
    return done.stdout


def make_dumps(py: str, tools: Path, root: Path, scenes: str, kind: str, out: Path, max_grasps: int) -> None:
    raw = out.with_name(out.name + "_raw")
    shutil.rmtree(raw, ignore_errors=True)
    cmd = [py, str(tools / "make_label_dump.py"), "--root", str(root), "--out", str(raw), "--scenes", scenes]
    run(cmd + ["--max-grasps", str(max_grasps), *DUMP_KINDS[kind]])
    shutil.rmtree(out, ignore_errors=True)
    rng = np.random.default_rng(TIE_SEED)
    for f in sorted(raw.rglob("*.npy")):
        a = np.load(f)
        if TIE_BREAK:
            a[:, 0] += rng.uniform(0.0, TIE_BREAK, len(a)).astype(a.dtype)
        target = out / f.relative_to(raw)
        target.parent.mkdir(parents=True, exist_ok=True)
        np.save(target, a)


def run_oracle(py: str, tools: Path, root: Path, dump: Path, scenes: str, camera: str, out: Path) -> dict:
    cmd = [
        py,
        str(tools / "graspnet_oracle.py"),
        "--root",
        str(root),
        "--dump",
        str(dump),
        "--scenes",
        scenes,
    ]
    run(cmd + ["--camera", camera, "--out", str(out), "--quiet"])
    result = json.loads(out.read_text())
    acc = np.load(out.with_name(out.stem + "_acc.npz"))["acc"]
    times = [f["time_s"] for f in result["frames"]]
    return {"summary": APSummary.from_precision(acc), "acc": acc, "time": float(np.mean(times))}


def run_edgegrasp(dataset: GraspNetDataset, dump: Path, scene_ids: list[int]) -> dict:
    evaluator = FrameEvaluator(dataset, dump, EvalSettings())
    frames = [(s, a) for s in scene_ids for a in dataset.ann_ids(s)]
    for s, a in frames:
        evaluator.ground_truth.scene(s, a)  # load every object first, as the oracle does
    accs, times = [], []
    for s, a in frames:
        start = time.perf_counter()
        result = evaluator(s, a)
        times.append(time.perf_counter() - start)
        accs.append(result.precision)
    acc = np.stack(accs)
    return {"summary": APSummary.from_precision(acc), "acc": acc, "time": float(np.mean(times))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", required=True, type=Path)
    p.add_argument("--scenes", required=True, help="scene ids, e.g. '0,1' or '0-3'")
    p.add_argument("--camera", default="realsense")
    p.add_argument("--kinds", default=",".join(DUMP_KINDS), help=f"dump kinds: {', '.join(DUMP_KINDS)}")
    p.add_argument("--max-grasps", type=int, default=1000, help="grasps per dump frame")
    p.add_argument("--work", type=Path, default=Path("/tmp/edgegrasp_bench_eval_parity"))
    p.add_argument("--oracle-python", default=os.environ.get("EDGEGRASP_ORACLE_PYTHON"))
    p.add_argument(
        "--oracle-tools", type=Path, default=Path(os.environ.get("EDGEGRASP_ORACLE_TOOLS", DEFAULT_TOOLS))
    )
    p.add_argument("--keep-ties", action="store_true", help="do not break score ties")
    p.add_argument("--json", type=Path, default=None, help="write the numbers here")
    a = p.parse_args(argv)
    if not a.oracle_python or not Path(a.oracle_python).exists():
        print("graspnetAPI side environment not found (set EDGEGRASP_ORACLE_PYTHON); nothing to compare")
        return 0
    global TIE_BREAK
    if a.keep_ties:
        TIE_BREAK = 0.0
    scene_ids = parse_scene_ids(a.scenes)
    scenes_arg = ",".join(str(s) for s in scene_ids)
    dataset = GraspNetDataset(a.dataset, a.camera)
    a.work.mkdir(parents=True, exist_ok=True)
    rows = []
    ties = "kept" if a.keep_ties else "broken"
    print(f"dataset {a.dataset}, scenes {scenes_arg}, {a.max_grasps} grasps/frame, ties {ties}")
    header = (
        f"{'dump':<14}{'frames':>7}{'AP ours':>9}{'AP gAPI':>9}{'|dAP|':>7}{'AP0.8 o/g':>14}{'AP0.4 o/g':>14}"
    )
    print(header + f"{'s/frame ours':>14}{'gAPI':>8}{'ratio':>7}")
    for kind in a.kinds.split(","):
        dump = a.work / kind.replace("/", "_").replace("+", "_")
        make_dumps(a.oracle_python, a.oracle_tools, a.dataset, scenes_arg, kind, dump, a.max_grasps)
        oracle = run_oracle(
            a.oracle_python, a.oracle_tools, a.dataset, dump, scenes_arg, a.camera, dump.with_suffix(".json")
        )
        ours = run_edgegrasp(dataset, dump, scene_ids)
        o, g = ours["summary"], oracle["summary"]
        row = {
            "dump": kind,
            "frames": o.num_frames,
            "AP": [o.ap, g.ap],
            "AP0.8": [o.ap08, g.ap08],
            "AP0.4": [o.ap04, g.ap04],
            "abs_dAP": abs(o.ap - g.ap),
            "s_per_frame": [ours["time"], oracle["time"]],
            "speed_ratio": oracle["time"] / ours["time"],
            "max_abs_dprecision": float(np.abs(ours["acc"] - oracle["acc"]).max()),
        }
        rows.append(row)
        print(
            f"{kind:<14}{o.num_frames:>7d}{o.ap:>9.2f}{g.ap:>9.2f}{row['abs_dAP']:>7.2f}"
            f"{o.ap08:>7.2f}/{g.ap08:<6.2f}{o.ap04:>7.2f}/{g.ap04:<6.2f}"
            f"{ours['time']:>14.4f}{oracle['time']:>8.3f}{row['speed_ratio']:>7.1f}"
        )
    total_ours = sum(r["s_per_frame"][0] * r["frames"] for r in rows)
    total_gapi = sum(r["s_per_frame"][1] * r["frames"] for r in rows)
    worst = max(r["abs_dAP"] for r in rows)
    print(f"max |dAP| {worst:.2f} points; all frames: {total_gapi / total_ours:.1f}x faster than graspnetAPI")
    if a.json:
        a.json.write_text(
            json.dumps({"args": {k: str(v) for k, v in vars(a).items()}, "rows": rows}, indent=1)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
