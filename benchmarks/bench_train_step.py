"""Training step time of ``edgegrasp train`` (steady state), this checkout against a reference checkout.

Runs the real training command twice per code tree, for ``--steps SHORT LONG`` optimiser steps on the
first ``--frames`` training frames of a dataset (few scenes, so the loader's per-scene caches are warm
as they are after the first minutes of a real epoch), and takes

    step time = (wall(LONG) − wall(SHORT)) / (LONG − SHORT),

which removes start-up, model building and the first visits of each scene; where the tree's training
loop logs every step's time (``time/step_s`` in ``scalars.csv``) the median over the long run's steps
after the first SHORT is printed as well. Both trees run on the same
dataset with the same config, one after the other in this process, and the ratio is printed. The
reference tree is any source folder of the package, e.g. a git worktree of an older commit::

    git worktree add /tmp/ref <rev> --detach
    python benchmarks/bench_train_step.py --dataset DATA --reference-src /tmp/ref/src

Defaults: the ``small`` preset with the shipped checkpoint's geometric image channels, one DataLoader
worker, two torch threads, no validation.
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

THIS_SRC = Path(__file__).resolve().parents[1] / "src"
"""The package source of this checkout."""
DEFAULT_OVERRIDES = (
    "model.input.image_channels=rgb_geometry",
    "data.num_workers=1",
    "loop.num_threads=2",
    "data.val_splits=[]",
    "loop.checkpoint_every_steps=100000",
)
"""Config overrides of every timed run (the shipped checkpoint's training setup, without validation)."""


STEP_TIME_TAG = "time/step_s"
"""Per-step time in ``scalars.csv`` (``edgegrasp.train.loop.STEP_TIME_TAG``; older trees lack it)."""


def logged_step_times(scalars_csv: Path, skip: int) -> list[float]:
    """The ``time/step_s`` values of steps after the first ``skip`` (empty if the tree does not log them)."""
    if not scalars_csv.exists():
        return []
    with scalars_csv.open() as f:
        rows = list(csv.DictReader(f))
    return [float(r["value"]) for r in rows if r["tag"] == STEP_TIME_TAG and int(r["step"]) > skip]


def run_training(
    src: Path, dataset: Path, frames: int, steps: int, overrides: list[str], skip: int = 0
) -> tuple[float, list[float]]:
    """(wall-clock seconds, logged step times after the first ``skip``) of one ``edgegrasp train`` run of
    ``steps`` steps with the package in ``src``."""
    with tempfile.TemporaryDirectory(prefix="bench_train_") as tmp:
        cmd = [
            sys.executable,
            "-m",
            "edgegrasp.cli.main",
            "train",
            "--config",
            "small",
            "--dataset",
            str(dataset),
            "--out",
            str(Path(tmp) / "run"),
            "--no-progress",
            f"data.max_train_frames={frames}",
            f"loop.max_steps_per_epoch={steps}",
            "optim.epochs=1",
            *DEFAULT_OVERRIDES,
            *overrides,
        ]
        env = {**os.environ, "PYTHONPATH": str(src)}
        start = time.perf_counter()
        done = subprocess.run(cmd, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if done.returncode != 0:
            raise SystemExit(f"training with {src} failed ({done.returncode}):\n{done.stderr[-3000:]}")
        return wall, logged_step_times(Path(tmp) / "run" / "scalars.csv", skip)


def step_time(src: Path, args: argparse.Namespace) -> tuple[float, float, float, list[float]]:
    """(step seconds, wall of the short run, wall of the long run, the long run's logged step times
    after its first SHORT steps) for the tree ``src``."""
    short, long = args.steps
    t_short, _ = run_training(src, args.dataset, args.frames, short, args.override)
    t_long, logged = run_training(src, args.dataset, args.frames, long, args.override, skip=short)
    return (t_long - t_short) / (long - short), t_short, t_long, logged


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", type=Path, required=True, help="GraspNet-layout dataset with a train split")
    p.add_argument("--reference-src", type=Path, help="source folder of the reference code (omit: none)")
    p.add_argument("--frames", type=int, default=64, help="first N training frames (default 64)")
    p.add_argument("--steps", type=int, nargs=2, default=(10, 40), metavar=("SHORT", "LONG"))
    p.add_argument("--override", action="append", default=[], help="extra key=value config override")
    args = p.parse_args(argv)
    if args.steps[1] <= args.steps[0]:
        p.error("--steps: LONG must exceed SHORT")
    print(f"load before: {os.getloadavg()[0]:.2f} (1-min average), cores: {os.cpu_count()}")
    rows = []
    trees = [("this checkout", THIS_SRC)]
    if args.reference_src:
        trees.append(("reference", args.reference_src.resolve()))
    for name, src in trees:
        per_step, t_short, t_long, logged = step_time(src, args)
        rows.append((name, per_step))
        median = f", logged median {statistics.median(logged):.3f} s of {len(logged)} steps" if logged else ""
        print(
            f"{name:14s} {per_step:6.3f} s/step{median}  (runs of {args.steps[0]} / {args.steps[1]} "
            f"steps: {t_short:.1f} / {t_long:.1f} s; {src})"
        )
    if len(rows) == 2:
        print(
            f"ratio this / reference: {rows[0][1] / rows[1][1]:.2f}  "
            f"(speed-up {rows[1][1] / rows[0][1]:.2f}x)"
        )
    print(f"load after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
