"""edgegrasp's GraspNet reader and writer against graspnetAPI's own ``GraspNet`` (the oracle).

1. ``GraspNetDataset.load_grasps`` vs ``GraspNet.loadGrasp`` row for row on ``EDGEGRASP_ORACLE_DATASET`` (a
   dataset in GraspNet layout with grasp labels, collision labels and XML annotations, e.g. the one written
   by ``shared/tools/graspnet_oracle/make_primitive_dataset.py`` with graspnetAPI's own xmlWriter).
2. graspnetAPI reading a dataset written by ``GraspNetWriter`` (the hand-made one of tiny_graspnet.py):
   images, point cloud and label grasps.

Needs ``EDGEGRASP_ORACLE_PYTHON`` (an interpreter with graspnetAPI).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from edgegrasp.data.graspnet import GraspNetDataset

pytestmark = pytest.mark.oracle

ORACLE_SCRIPT = Path(__file__).with_name("oracle_load_grasp.py")
CAMERA = "realsense"
FRICTION_THRESHOLD = 0.4
EXACT_COLUMNS = [0, 1, 2, 3, 16]
"""score, width, height, depth, object id: from the labels, equal up to float32 rounding."""
EXACT_TOL = 1.2e-7
"""One float32 ulp at 1: graspnetAPI computes ``1.1 − μ`` in float32, edgegrasp in float64."""
KEY_WEIGHT = 1e3
"""Weight of the exact columns in the row-matching KD-tree, so rows only match within equal labels."""
XML_TOL_R, XML_TOL_T = 2e-4, 1e-6
"""Same (XML) poses on both sides (unitless, metres). R: graspnetAPI's ``generate_views`` computes
``2·i·π`` in float32, which moves its views by up to 5e-5 (measured), and its rotations are float32."""
META_TOL_R, META_TOL_T = 1e-3, 1e-3
"""Meta (float32) poses against graspnetAPI's XML poses (rounded to 4 decimals by its xmlWriter)."""


@pytest.fixture(scope="module")
def oracle_python() -> Path:
    python = os.environ.get("EDGEGRASP_ORACLE_PYTHON")
    if not python:
        pytest.skip("set EDGEGRASP_ORACLE_PYTHON to run the graspnetAPI oracle")
    return Path(python)


@pytest.fixture(scope="module")
def oracle(oracle_python):
    root = os.environ.get("EDGEGRASP_ORACLE_DATASET")
    if not root:
        pytest.skip("set EDGEGRASP_ORACLE_DATASET to compare load_grasps with graspnetAPI on labelled data")
    if not Path(root, "grasp_label").is_dir():
        pytest.skip(f"{root} has no grasp_label/ folder (is the oracle dataset complete?)")
    return oracle_python, Path(root)


def _run_oracle(python: Path, root: Path, scene: int, anns: list[int], out: Path, images: bool = False):
    cmd = [str(python), str(ORACLE_SCRIPT), "--root", str(root), "--scene", str(scene), "--camera", CAMERA,
           "--anns", ",".join(map(str, anns)), "--thresh", str(FRICTION_THRESHOLD), "--out", str(out)]
    proc = subprocess.run(cmd + (["--images"] if images else []), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return np.load(out)


def _match_rows(ours: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Index into ``ref`` for every row of ``ours`` (nearest row, exact columns weighted up)."""
    def features(a: np.ndarray) -> np.ndarray:
        f = a.astype(np.float64).copy()
        f[:, EXACT_COLUMNS] *= KEY_WEIGHT
        return f

    _, idx = cKDTree(features(ref)).query(features(ours))
    return idx


def test_load_grasps_matches_graspnetapi(oracle, tmp_path):
    python, root = oracle
    ds = GraspNetDataset(root, CAMERA)
    scene = ds.scenes_on_disk()[0]
    anns = ds.ann_ids(scene)
    ref_all = _run_oracle(python, root, scene, anns, tmp_path / "oracle.npz")
    report = []
    for ann in anns:
        ref = ref_all[f"ann_{ann:04d}"]
        for source, tol_r, tol_t in (("xml", XML_TOL_R, XML_TOL_T), ("meta", META_TOL_R, META_TOL_T)):
            ours = ds.load_grasps(scene, ann, FRICTION_THRESHOLD, pose_source=source).to_array(np.float32)
            assert ours.shape == ref.shape, f"ann {ann} ({source}): {ours.shape} vs graspnetAPI {ref.shape}"
            idx = _match_rows(ours, ref)
            assert np.unique(idx).size == len(idx), f"ann {ann} ({source}): rows do not match one to one"
            diff = np.abs(ours.astype(np.float64) - ref[idx].astype(np.float64))
            exact, d_r, d_t = diff[:, EXACT_COLUMNS].max(), diff[:, 4:13].max(), diff[:, 13:16].max()
            report.append(
                f"ann {ann} {source}: {len(ours)} grasps; max |diff| score/width/height/depth/id "
                f"{diff[:, EXACT_COLUMNS].max(axis=0).tolist()}, R {d_r:.2g}, t {d_t:.2g} m"
            )
            assert exact <= EXACT_TOL, report[-1]
            assert d_r < tol_r and d_t < tol_t, report[-1]
            # the native row order is the same too (objects in list order, labels in C order)
            assert np.array_equal(idx, np.arange(len(idx))), f"ann {ann} ({source}): row order differs"
    print("\n".join(report), file=sys.stderr)


def test_graspnetapi_reads_what_the_writer_wrote(oracle_python, tiny_dataset, tmp_path):
    """graspnetAPI (cv2 / its xmlReader / np.load) reads GraspNetWriter's files as edgegrasp does."""
    ds = GraspNetDataset(tiny_dataset.root, CAMERA)
    scene = ds.scenes_on_disk()[0]
    anns = ds.ann_ids(scene)
    ref = _run_oracle(oracle_python, tiny_dataset.root, scene, anns, tmp_path / "oracle.npz", images=True)
    for ann in anns:
        rgb, depth_mm, label = tiny_dataset.images[ann]
        np.testing.assert_array_equal(ref[f"rgb_{ann:04d}"], rgb)
        assert ref[f"depth_{ann:04d}"].dtype == np.uint16
        np.testing.assert_array_equal(ref[f"depth_{ann:04d}"], depth_mm)
        np.testing.assert_array_equal(ref[f"label_{ann:04d}"], label)
        np.testing.assert_allclose(ref[f"cloud_{ann:04d}"], ds.frame(scene, ann).point_cloud(), atol=1e-6)
        ours = ds.load_grasps(scene, ann, FRICTION_THRESHOLD, pose_source="xml").to_array(np.float32)
        theirs = ref[f"ann_{ann:04d}"]
        assert ours.shape == theirs.shape and len(ours) > 0
        diff = np.abs(ours.astype(np.float64) - theirs)
        exact, d_r, d_t = diff[:, EXACT_COLUMNS].max(), diff[:, 4:13].max(), diff[:, 13:16].max()
        print(f"writer dataset ann {ann}: {len(ours)} grasps; max |diff| exact {exact:.2g}, R {d_r:.2g}, "
              f"t {d_t:.2g} m", file=sys.stderr)
        assert diff[:, EXACT_COLUMNS].max() <= EXACT_TOL
        assert diff[:, 4:13].max() < XML_TOL_R and diff[:, 13:16].max() < XML_TOL_T
