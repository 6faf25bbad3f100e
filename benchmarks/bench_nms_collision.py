"""Timing of grasp NMS and the model-free collision detector on synthetic inputs (CPU).

    python benchmarks/bench_nms_collision.py [--repeats 3] [--seed 0]

Prints, per size, the best wall time over ``--repeats`` runs:
  * NMS (3 cm, 30°) on N random grasps: "uniform" (centres uniform in a 30 cm cube, uniform
    rotations) and "clustered" (centres around 10 objects, σ 2 cm; approaches within ~40° of a
    few directions) — the second is closer to a network's output;
  * collision detection (voxel 1 cm) of random grasps near the objects of a 20k-point tabletop cloud.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from edgegrasp.geometry.rotations import random_rotations
from edgegrasp.grasp.collision import ModelFreeCollisionDetector
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.nms import grasp_nms

NMS_SIZES = (1_000, 10_000, 50_000)
COLLISION_GRASPS = (1_024, 10_000)
CLOUD_POINTS = 20_000
WORKSPACE_SIDE = 0.3
"""Edge of the cube that uniform grasp centres are drawn from, metres."""
N_OBJECTS = 10
OBJECT_SPREAD = 0.02
"""Standard deviation of clustered grasp centres around their object, metres."""
MAX_PERTURBATION = np.deg2rad(40.0)
"""Largest rotation of a clustered grasp away from its object's base rotation, radians."""


def make_grasps(translations: np.ndarray, rotations: np.ndarray, rng: np.random.Generator) -> GraspSet:
    n = len(translations)
    return GraspSet(
        scores=rng.uniform(size=n),
        widths=rng.uniform(0.0, 0.1, n),
        heights=np.full(n, 0.02),
        depths=rng.choice([0.01, 0.02, 0.03, 0.04], n),
        rotations=rotations,
        translations=translations,
        object_ids=np.full(n, -1),
    )


def uniform_grasps(n: int, rng: np.random.Generator) -> GraspSet:
    return make_grasps(rng.uniform(0.0, WORKSPACE_SIDE, (n, 3)), random_rotations(n, rng), rng)


def clustered_grasps(n: int, rng: np.random.Generator) -> GraspSet:
    centres = rng.uniform(0.0, WORKSPACE_SIDE, (N_OBJECTS, 3))
    obj = rng.integers(0, N_OBJECTS, n)
    base = random_rotations(N_OBJECTS, rng)[obj]
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    small = Rotation.from_rotvec(axes * rng.uniform(0.0, MAX_PERTURBATION, (n, 1))).as_matrix()
    return make_grasps(centres[obj] + rng.normal(0.0, OBJECT_SPREAD, (n, 3)), base @ small, rng)


def tabletop_cloud(n_points: int, rng: np.random.Generator) -> np.ndarray:
    """A 50 × 50 cm table (z = 0) with boxes on it, (n_points, 3) metres."""
    n_table = n_points // 2
    table = np.c_[rng.uniform(-0.25, 0.25, (n_table, 2)), np.zeros(n_table)]
    lo = np.c_[rng.uniform(-0.2, 0.15, (N_OBJECTS, 2)), np.zeros(N_OBJECTS)]
    hi = lo + rng.uniform(0.03, 0.08, (N_OBJECTS, 3))
    which = rng.integers(0, N_OBJECTS, n_points - n_table)
    objects = rng.uniform(lo[which], hi[which])
    return np.concatenate([table, objects])


def best_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=3, help="runs per measurement; the best is shown")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)

    print(f"grasp NMS (3 cm, 30 deg), best of {args.repeats}")
    for kind, make in (("uniform", uniform_grasps), ("clustered", clustered_grasps)):
        for n in NMS_SIZES:
            grasps = make(n, rng)
            kept = len(grasp_nms(grasps))
            seconds = best_time(lambda g=grasps: grasp_nms(g), args.repeats)
            print(f"  {kind:9s} N={n:6d}: {seconds * 1e3:8.1f} ms   kept {kept}")

    cloud = tabletop_cloud(CLOUD_POINTS, rng)
    start = time.perf_counter()
    detector = ModelFreeCollisionDetector(cloud)
    build = time.perf_counter() - start
    print(
        f"collision detector: {CLOUD_POINTS} points -> {len(detector.points)} after the 1 cm voxel grid "
        f"(build {build * 1e3:.1f} ms), best of {args.repeats}"
    )
    for n in COLLISION_GRASPS:
        centres = cloud[rng.integers(CLOUD_POINTS // 2, CLOUD_POINTS, n)]  # on the objects
        grasps = make_grasps(centres, random_rotations(n, rng), rng)
        result = detector.detect(grasps)
        seconds = best_time(lambda g=grasps: detector.detect(g), args.repeats)
        print(
            f"  N={n:6d}: {seconds * 1e3:8.1f} ms = {n / seconds:8.0f} grasps/s   "
            f"colliding {result.collision.mean():.2f}, empty {result.empty.mean():.2f}"
        )


if __name__ == "__main__":
    main()
