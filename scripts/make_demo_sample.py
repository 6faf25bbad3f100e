"""Build the demo's bundled sample, ``src/edgegrasp/assets/demo_sample/``, with ``edgegrasp synth``.

    python scripts/make_demo_sample.py [--seed 0] [--keep-synth DIR]

1. ``edgegrasp synth TMP --preset tiny --scenes 1 --views 1 --seed SEED`` (one scene, one frame);
2. a minimal GraspNet-1Billion dataset is written from it (``GraspNetWriter``): the scene folder as
   synth wrote it (RGB, depth, label, meta, annotations, camera poses), each object's
   ``nontextured.ply`` as its dense surface points voxel-averaged at 2 mm (vertices only: the metric
   voxel-samples them at 8 mm for its collision / empty checks, so they must stay dense) plus
   ``textured.obj`` (the mesh, for force closure), and grasp / collision labels subsampled to
   ``--label-points`` points per object (SDF files are left out: nothing in the demo reads them);
3. the sample is checked: it loads, its workspace is non-empty, and its own label grasps
   (``load_grasps``) are scored with the GraspNet AP — an upper reference for the demo's number —
   which goes into ``provenance.json`` with the recipe.

The library never imports this script (code anchors: one-off conversions live in ``scripts/``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.eval.ap import evaluate_frame
from edgegrasp.eval.runner import EvalSettings, FrameGroundTruth
from edgegrasp.geometry.downsample import voxel_downsample

REPO = Path(__file__).resolve().parents[1]
SAMPLE_DIR = REPO / "src" / "edgegrasp" / "assets" / "demo_sample"
CAMERA = "realsense"
SYNTH_PRESET = "tiny"
"""Synth recipe of the sample (640×360, 2–3 of 3 seen objects)."""
DEFAULT_SEED = 0
"""Synth master seed of the shipped sample."""
MODEL_POINT_VOXEL_M = 0.002
"""Voxel of the stored surface points, metres: the synth's dense mesh spacing (≤ 2 mm), 4× finer than
the metric's 8 mm model voxel, so the metric's model points barely move."""
LABEL_POINTS = 16
"""Grasp-label points kept per object (synth's tiny preset makes 64)."""
LABEL_SEED = 0
"""Seed of the label subsampling."""
MAX_SAMPLE_BYTES = 3_000_000
"""Size budget of the whole sample (it ships inside the package)."""


def run_synth(out: Path, seed: int) -> None:
    cmd = [sys.executable, "-m", "edgegrasp.cli.main", "synth", str(out), "--preset", SYNTH_PRESET,
           "--scenes", "1", "--views", "1", "--seed", str(seed), "--quiet"]
    print("+", " ".join(cmd[2:]))
    subprocess.run(cmd, check=True)


def copy_models(src: GraspNetDataset, writer: GraspNetWriter, obj_ids: list[int]) -> None:
    for obj_id in obj_ids:
        mesh = trimesh.load(src.layout.model_obj(obj_id), force="mesh", process=False)
        points = voxel_downsample(src.model_points(obj_id), MODEL_POINT_VOXEL_M)
        cloud = trimesh.Trimesh(vertices=points, faces=np.zeros((0, 3), np.int64), process=False)
        writer.write_model(obj_id, cloud, textured=mesh)


def copy_labels(src: GraspNetDataset, writer: GraspNetWriter, scene_id: int, obj_ids: list[int]) -> None:
    rng = np.random.default_rng(LABEL_SEED)
    collisions = src.collision_labels(scene_id)
    kept_collisions = []
    for obj_id, collision in zip(obj_ids, collisions):
        labels = src.grasp_labels(obj_id)
        n = len(labels.points)
        keep = np.sort(rng.choice(n, min(n, LABEL_POINTS), replace=False))
        writer.write_grasp_label(obj_id, labels.points[keep], labels.offsets[keep], labels.scores[keep],
                                 labels.collision[keep])
        kept_collisions.append(collision[keep])
    writer.write_collision_label(scene_id, kept_collisions)


def folder_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def check_sample(root: Path) -> dict:
    """Load the sample back, and score its own label grasps with the GraspNet AP."""
    dataset = GraspNetDataset(root, camera=CAMERA)
    scene_id = dataset.scenes_on_disk()[0]
    ann_id = dataset.ann_ids(scene_id)[0]
    mask = dataset.workspace_mask(scene_id, ann_id)
    assert mask.any(), "the sample's workspace is empty"
    labels = dataset.load_grasps(scene_id, ann_id)
    scene = FrameGroundTruth(dataset, EvalSettings()).scene(scene_id, ann_id)
    evaluation = evaluate_frame(labels, scene)
    return {"scene": scene_id, "ann": ann_id, "workspace_pixels": int(mask.sum()),
            "label_grasps": len(labels), "label_grasps_ap": evaluation.ap}


def build(seed: int, keep_synth: Path | None) -> dict:
    with tempfile.TemporaryDirectory(prefix="edgegrasp_demo_synth_") as tmp:
        synth_root = keep_synth or Path(tmp) / "synth"
        run_synth(synth_root, seed)
        src = GraspNetDataset(synth_root, camera=CAMERA)
        scene_id = src.scenes_on_disk()[0]
        obj_ids = src.object_ids(scene_id)
        staging = SAMPLE_DIR.with_name(SAMPLE_DIR.name + ".tmp")
        shutil.rmtree(staging, ignore_errors=True)
        writer = GraspNetWriter(staging, camera=CAMERA)
        scene_dir = src.layout.scene_dir(scene_id)
        shutil.copytree(scene_dir, staging / "scenes" / scene_dir.name)
        copy_models(src, writer, obj_ids)
        copy_labels(src, writer, scene_id, obj_ids)
        writer.write_splits({"demo": [scene_id], "all": [scene_id]})
        report = check_sample(staging)
        size = folder_bytes(staging)
        if size > MAX_SAMPLE_BYTES:
            raise SystemExit(f"sample is {size} bytes, over the budget of {MAX_SAMPLE_BYTES}")
        provenance = {
            "made_by": "scripts/make_demo_sample.py",
            "synth": f"edgegrasp synth DIR --preset {SYNTH_PRESET} --scenes 1 --views 1 --seed {seed}",
            "object_ids": obj_ids,
            "model_point_voxel_m": MODEL_POINT_VOXEL_M,
            "label_points_per_object": LABEL_POINTS,
            "bytes": size,
            **report,
        }
        (staging / "provenance.json").write_text(json.dumps(provenance, indent=1) + "\n")
        shutil.rmtree(SAMPLE_DIR, ignore_errors=True)
        staging.rename(SAMPLE_DIR)
    return provenance


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"synth seed (default {DEFAULT_SEED})")
    parser.add_argument("--keep-synth", type=Path, default=None, help="keep the synth dataset in this folder")
    args = parser.parse_args()
    provenance = build(args.seed, args.keep_synth)
    print(json.dumps(provenance, indent=1))
    print(f"wrote {SAMPLE_DIR}")


if __name__ == "__main__":
    main()
