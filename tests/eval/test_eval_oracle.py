"""Parity with graspnetAPI itself (marker ``oracle``): needs EDGEGRASP_ORACLE_PYTHON and the oracle tools.

The primitive scene gets ``textured.obj`` and analytic ``textured.sdf`` files (SDFGen layout, voxel =
longest extent / 100, 5 voxels of padding, 10 µm noise), so both evaluators read the same SDF.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from edgegrasp.data.graspnet import GraspNetDataset, dump_path
from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.eval.runner import evaluate_dump
from edgegrasp.geometry.rotations import random_rotations
from helpers.eval_primitives import (
    BOX,
    BOX_SIZE,
    CYL_HEIGHT,
    CYL_RADIUS,
    SCENE,
    cylinder_offset_grasp,
    empty_grasp,
    good_box_grasp,
    table_collision_grasp,
    to_camera,
)

ORACLE_PYTHON = os.environ.get("EDGEGRASP_ORACLE_PYTHON")
TOOLS = Path(
    os.environ.get(
        "EDGEGRASP_ORACLE_TOOLS", Path(__file__).resolve().parents[3] / "shared/tools/graspnet_oracle"
    )
)
pytestmark = [
    pytest.mark.oracle,
    pytest.mark.skipif(
        not ORACLE_PYTHON or not (TOOLS / "graspnet_oracle.py").is_file(),
        reason="graspnetAPI side environment not configured (EDGEGRASP_ORACLE_PYTHON, oracle tools)",
    ),
]
SDF_DIM, SDF_PADDING, SDF_NOISE = 100, 5, 1e-5


def analytic_sdf(obj: int, extents: np.ndarray, rng: np.random.Generator):
    voxel = float(extents.max()) / SDF_DIM
    lo = -extents / 2 - SDF_PADDING * voxel
    shape = np.ceil(extents / voxel).astype(int) + 2 * SDF_PADDING + 1
    p = lo + voxel * np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1)
    if obj == BOX:
        q = np.abs(p) - np.array(BOX_SIZE) / 2
    else:
        q = np.stack(
            [np.linalg.norm(p[..., :2], axis=-1) - CYL_RADIUS, np.abs(p[..., 2]) - CYL_HEIGHT / 2], -1
        )
    values = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    return values + rng.normal(0.0, SDF_NOISE, values.shape), lo, voxel


def test_same_ap_as_graspnetapi(primitive_scene, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(primitive_scene.root, root)
    writer = GraspNetWriter(root)
    rng = np.random.default_rng(0)
    for obj, mesh in primitive_scene.meshes.items():
        writer.write_model(obj, mesh, textured=mesh)
        writer.write_sdf(obj, *analytic_sdf(obj, mesh.extents, rng))
    dump = tmp_path / "dump"
    base = np.stack(
        [good_box_grasp(), table_collision_grasp(), empty_grasp()]
        + [cylinder_offset_grasp(d) for d in (0.0, 0.01, 0.018, 0.022)]
    )
    for ann in (0, 1):
        rows = base[rng.integers(0, len(base), 300)].copy()
        rows[:, 13:16] += rng.normal(0.0, 0.004, (300, 3))  # 4 mm and random turns about the approach
        spin = rng.normal(0.0, 0.3, 300)
        for i, a in enumerate(spin):
            r = rows[i, 4:13].reshape(3, 3)
            c, s = np.cos(a), np.sin(a)
            rows[i, 4:13] = (r @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])).ravel()
        rows[:, 0] = rng.uniform(0.0, 1.0, 300)
        random_rows = rows[:40].copy()
        random_rows[:, 4:13] = random_rotations(40, rng).reshape(-1, 9)
        random_rows[:, 0] = rng.uniform(0.0, 1.0, 40)  # distinct scores: no tie order to argue about
        array = to_camera(np.vstack([rows, random_rows]), primitive_scene.table_to_camera(ann))
        path = dump_path(dump, SCENE, "realsense", ann)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, array.astype(np.float32))
    out = tmp_path / "oracle.json"
    cmd = [ORACLE_PYTHON, str(TOOLS / "graspnet_oracle.py"), "--root", str(root), "--dump", str(dump)]
    cmd += ["--scenes", str(SCENE), "--out", str(out), "--quiet", "--cache-dir", str(tmp_path / "cache")]
    subprocess.run(cmd, check=True, capture_output=True)
    theirs = np.load(tmp_path / "oracle_acc.npz")["acc"]
    ours = evaluate_dump(GraspNetDataset(root), dump, "all", [SCENE], progress=False).precision
    assert ours.shape == theirs.shape == (2, 50, 6)
    np.testing.assert_allclose(ours, theirs, atol=1e-9)  # frame by frame, k by k, μ by μ
    assert 0 < ours.mean() < 1
