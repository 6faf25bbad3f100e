"""Throughput of the synthetic data engine (CPU, one process).

    python benchmarks/bench_synth.py [--label-objects 3] [--scene-objects 6] [--scene-points 300] [--out J]

Measures, single-threaded:
  * **labels at full density**: every 5 mm label point of a few objects (random_urdfs 0 and 6, the duck)
    × 300 views × 12 angles × 4 depths; time per object, ms per point and configurations per second,
    against the target of ≤ 60 s per object (≈ 1000 points × 14,400 configurations) per core;
  * **labels at the small preset's 300 points per object**;
  * **one scene** of ``--scene-objects`` random_urdfs labelled at ``--scene-points``: SDF grid, physics
    drop, scene collision labels, and per view the TinyRenderer render at 640×360 and 1280×720, the
    depth noise and the GraspNet file writing.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.geometry.rotations import invert_transform
from edgegrasp.labels.antipodal import AntipodalConfig, label_object
from edgegrasp.labels.collision_labels import scene_collision_labels
from edgegrasp.labels.eval_points import voxel_average
from edgegrasp.synth.depth_noise import add_depth_noise
from edgegrasp.synth.objects import NAMED_MESHES, clean_mesh, dense_mesh, named_source, random_urdf_source
from edgegrasp.synth.render import GRASPNET_REALSENSE, SceneRenderer, sample_camera_poses
from edgegrasp.synth.scene import drop_and_settle, physics_object_for
from edgegrasp.synth.sdf import signed_distance_grid

LABEL_TARGET_S = 60.0
"""Issue target: full-density labels of one object in at most this many seconds per core."""
CONFIGS_PER_POINT = 300 * 12 * 4
SCENE_URDFS = (0, 1, 2, 6, 8, 16, 3, 4, 5, 7)
"""random_urdfs used for the scene benchmark (blocky and blob)."""
VIEWS = 4
"""Views rendered per resolution."""


def bench_labels(sources, max_points: int | None) -> list[dict]:
    rows = []
    for src in sources:
        clean = clean_mesh(src)
        eval_points = voxel_average(dense_mesh(clean.mesh).vertices)
        t = time.perf_counter()
        labels = label_object(clean.mesh, eval_points, AntipodalConfig(max_points=max_points))
        dt = time.perf_counter() - t
        n = len(labels.points)
        rows.append(
            {
                "object": src.name,
                "points": n,
                "seconds": dt,
                "ms_per_point": 1e3 * dt / n,
                "configs_per_s": n * CONFIGS_PER_POINT / dt,
                "good_fraction": float(labels.good.mean()),
            }
        )
        print(
            f"  {src.name:18s} {n:5d} points  {dt:6.1f} s  {1e3 * dt / n:5.1f} ms/point  "
            f"{n * CONFIGS_PER_POINT / dt / 1e6:5.2f} M configs/s  good {labels.good.mean():.3f}",
            flush=True,
        )
    return rows


def bench_scene(n_objects: int, points: int, seed: int) -> dict:
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        writer = GraspNetWriter(tmp)
        cleans, physics, labels = {}, [], []
        t_sdf = 0.0
        for obj_id, index in enumerate(SCENE_URDFS[:n_objects]):
            clean = clean_mesh(random_urdf_source(index))
            cleans[obj_id] = clean
            dense = dense_mesh(clean.mesh)
            writer.write_model(obj_id, dense, textured=clean.mesh)
            t = time.perf_counter()
            signed_distance_grid(clean.mesh)
            t_sdf += time.perf_counter() - t
            physics.append(physics_object_for(clean, obj_id, writer.layout.model_obj(obj_id), tmp))
            labels.append(
                label_object(clean.mesh, voxel_average(dense.vertices), AntipodalConfig(max_points=points))
            )
        out["sdf_s_per_object"] = t_sdf / n_objects
        t = time.perf_counter()
        settled = drop_and_settle(physics, seed=seed)
        out["physics_s"] = time.perf_counter() - t
        out["objects_kept"] = len(settled.object_ids)
        kept = [physics[i] for i in settled.object_ids]
        scene_mesh = trimesh.util.concatenate(
            [cleans[i].mesh.copy().apply_transform(p) for i, p in zip(settled.object_ids, settled.poses)]
        )
        t = time.perf_counter()
        coll = scene_collision_labels([labels[i] for i in settled.object_ids], settled.poses, scene_mesh)
        out["collision_s"] = time.perf_counter() - t
        out["collision_configs"] = int(sum(c.size for c in coll))
        out["collision_candidates"] = int(sum(labels[i].good.sum() for i in settled.object_ids))
        cams = sample_camera_poses(VIEWS, np.random.default_rng(seed))
        writer.write_scene(
            0, settled.object_ids, GRASPNET_REALSENSE.matrix, invert_transform(cams[0]) @ cams, cams[0]
        )
        with SceneRenderer(kept, settled.poses) as renderer:
            for w, h in ((640, 360), (1280, 720)):
                intr = GRASPNET_REALSENSE.scaled(w, h)
                t_r = t_n = t_w = 0.0
                for v, cam in enumerate(cams):
                    rng = np.random.default_rng(v)
                    t = time.perf_counter()
                    shot = renderer.render(cam, intr, rng)
                    t_r += time.perf_counter() - t
                    t = time.perf_counter()
                    depth = add_depth_noise(shot.depth, intr, rng)
                    t_n += time.perf_counter() - t
                    t = time.perf_counter()
                    poses = {i: invert_transform(cam) @ p for i, p in zip(settled.object_ids, settled.poses)}
                    writer.write_frame(
                        0, v, shot.rgb, np.round(depth * 1000).astype(np.uint16), shot.label, poses, intr
                    )
                    t_w += time.perf_counter() - t
                out[f"render_{w}x{h}_s"] = t_r / VIEWS
                out[f"noise_{w}x{h}_s"] = t_n / VIEWS
                out[f"write_{w}x{h}_s"] = t_w / VIEWS
    for k, v in out.items():
        print(f"  {k:24s} {v:.3f}" if isinstance(v, float) else f"  {k:24s} {v}", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--label-objects", type=int, default=3, help="objects labelled at full density")
    ap.add_argument("--scene-objects", type=int, default=6)
    ap.add_argument("--scene-points", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, help="write the results as JSON")
    args = ap.parse_args()
    duck = next(n for n in NAMED_MESHES if n.name == "duck")
    sources = [random_urdf_source(0), random_urdf_source(6), named_source(duck)][: args.label_objects]
    print("labels, full density (5 mm spacing, no cap):", flush=True)
    full = bench_labels(sources, None)
    print(f"  target <= {LABEL_TARGET_S:.0f} s per object; worst {max(r['seconds'] for r in full):.1f} s")
    print(f"labels, {args.scene_points} points per object:", flush=True)
    small = bench_labels(sources, args.scene_points)
    print(
        f"scene of {args.scene_objects} objects at {args.scene_points} points, {VIEWS} views per resolution:"
    )
    scene = bench_scene(args.scene_objects, args.scene_points, args.seed)
    if args.out:
        args.out.write_text(
            json.dumps({"labels_full": full, "labels_small": small, "scene": scene}, indent=1)
        )


if __name__ == "__main__":
    main()
