"""On a ``tiny`` synthetic dataset: ground-truth label grasps score high, random poses score low."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset, dump_path
from edgegrasp.eval.runner import evaluate_dump
from edgegrasp.geometry.rotations import random_rotations

MAX_GRASPS = 1000
"""Grasps per frame in the dumps (a uniform sample of the label grasps)."""

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("edgegrasp.synth.pipeline") is None, reason="edgegrasp synth is not available"
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth_tiny") / "ds"
    argv = ["synth", str(root), "--preset", "tiny", "--points-per-object", "24", "--resolution", "320x180"]
    assert main([*argv, "--quiet"]) == 0
    return GraspNetDataset(root)


def write_dumps(dataset, out, rng, random_poses):
    for scene in dataset.scenes_on_disk():
        for ann in dataset.ann_ids(scene):
            rows = dataset.load_grasps(scene, ann).to_array(np.float64)
            rows = rows[rng.permutation(len(rows))[:MAX_GRASPS]]
            if random_poses:  # same centres, random rotations / widths / scores: a floor
                rows[:, 4:13] = random_rotations(len(rows), rng).reshape(-1, 9)
                rows[:, 1] = rng.uniform(0.02, 0.10, len(rows))
                rows[:, 0] = rng.uniform(0.0, 1.0, len(rows))
            path = dump_path(out, scene, dataset.camera, ann)
            path.parent.mkdir(parents=True, exist_ok=True)
            np.save(path, rows.astype(np.float32))


def test_label_grasps_score_high_random_poses_low(tiny, tmp_path):
    rng = np.random.default_rng(0)
    scenes = tiny.scenes_on_disk()
    assert len(scenes) >= 2
    write_dumps(tiny, tmp_path / "gt", rng, random_poses=False)
    write_dumps(tiny, tmp_path / "random", rng, random_poses=True)
    gt = evaluate_dump(tiny, tmp_path / "gt", "all", scenes, progress=False).summary()
    rand = evaluate_dump(tiny, tmp_path / "random", "all", scenes, progress=False).summary()
    assert gt.ap > 60.0  # measured 85 (at most 90.2 with 3 objects: 30 of 50 grasps exist)
    assert rand.ap < 10.0  # measured ~1
    assert gt.ap08 >= gt.ap04
