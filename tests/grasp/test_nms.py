"""Grasp NMS: hand-placed cases, equality with a plain O(N²) greedy reference, graspnetAPI oracle."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.rotations import random_rotations, rotation_angle
from edgegrasp.grasp import nms as nms_module
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.nms import NMS_ROTATION_THRESH, NMS_TRANSLATION_THRESH, grasp_nms, nms_indices


def rot_z(degrees: float) -> np.ndarray:
    c, s = np.cos(np.deg2rad(degrees)), np.sin(np.deg2rad(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_set(scores, translations, rotations) -> GraspSet:
    n = len(scores)
    return GraspSet(
        scores=np.asarray(scores, dtype=np.float64),
        widths=np.full(n, 0.05),
        heights=np.full(n, 0.02),
        depths=np.full(n, 0.02),
        rotations=np.asarray(rotations, dtype=np.float64),
        translations=np.asarray(translations, dtype=np.float64),
        object_ids=np.arange(n),  # object_id = the grasp's name in the drawing below
    )


def reference_nms(
    t: np.ndarray, r: np.ndarray, s: np.ndarray, t_thresh: float, r_thresh: float
) -> np.ndarray:
    """Plain greedy NMS, O(N²): a later grasp goes if a kept one is within t_thresh AND r_thresh."""
    keep: list[int] = []
    for i in np.argsort(-s, kind="stable"):
        if keep:
            dist = np.linalg.norm(t[keep] - t[i], axis=1)
            angle = rotation_angle(r[keep], r[i])
            if np.any((dist < t_thresh) & (angle < r_thresh)):
                continue
        keep.append(int(i))
    return np.array(keep, dtype=np.int64)


def clustered(n: int, seed: int, n_clusters: int = 6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grasps around a few centres (σ 2 cm) and a few base rotations (perturbed by up to ~40°)."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-0.15, 0.15, (n_clusters, 3))
    t = centres[rng.integers(0, n_clusters, n)] + rng.normal(0.0, 0.02, (n, 3))
    base = random_rotations(4, rng)[rng.integers(0, 4, n)]
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0.0, np.deg2rad(40.0), n)
    k = np.zeros((n, 3, 3))  # Rodrigues: exp([axis]x angle)
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - np.swapaxes(k, 1, 2)
    perturb = np.eye(3) + np.sin(angle)[:, None, None] * k + (1 - np.cos(angle))[:, None, None] * (k @ k)
    return t, base @ perturb, rng.uniform(0.0, 1.0, n)


def test_defaults_are_graspnets():
    assert NMS_TRANSLATION_THRESH == 0.03
    assert NMS_ROTATION_THRESH == pytest.approx(np.pi / 6)


def test_hand_placed():
    # Along the x axis (cm), rotations about z (degrees), scores in brackets:
    #
    #   x:   0      1      2      3.5    4.5
    #        G0     G2     G1     G3     G4
    #       0°     45°    10°    50°    12°
    #      [.9]   [.7]   [.8]   [.6]   [.5]
    #
    # G0 kept (best).  G1: 2 cm and 10° from G0 -> dropped.  G2: 1 cm but 45° from G0, 35° from G1 -> kept.
    # G3: 3.5 cm from G0 (too far); 2.5 cm and 5° from G2 -> dropped.
    # G4: 4.5 cm from G0, 3.5 cm from G2; 2.5 cm and 2° from G1, but G1 was dropped and cannot
    #     suppress; 1 cm from G3 (dropped as well, and 38° anyway) -> kept.
    # Kept, by descending score: G0, G2, G4.
    names = [3, 0, 4, 1, 2]  # shuffled input order
    x = {0: 0.0, 1: 0.02, 2: 0.01, 3: 0.035, 4: 0.045}
    deg = {0: 0.0, 1: 10.0, 2: 45.0, 3: 50.0, 4: 12.0}
    score = {0: 0.9, 1: 0.8, 2: 0.7, 3: 0.6, 4: 0.5}
    g = GraspSet(
        scores=np.array([score[i] for i in names]),
        widths=np.full(5, 0.05),
        heights=np.full(5, 0.02),
        depths=np.full(5, 0.02),
        rotations=np.stack([rot_z(deg[i]) for i in names]),
        translations=np.array([[x[i], 0.0, 0.0] for i in names]),
        object_ids=np.array(names),
    )
    kept = grasp_nms(g)
    np.testing.assert_array_equal(kept.object_ids, [0, 2, 4])
    np.testing.assert_array_equal(kept.scores, [0.9, 0.7, 0.5])
    np.testing.assert_array_equal(nms_indices(g.translations, g.rotations, g.scores), [1, 4, 2])
    # A 5 cm radius: G3 is 3.5 cm but 50° from G0, and still falls to G2; G4 now falls to G0 (4.5 cm, 12°).
    np.testing.assert_array_equal(grasp_nms(g, translation_thresh=0.05).object_ids, [0, 2])
    # A 60° threshold: G0 drops G1 (10°) and G2 (45°); G3 is 3.5 cm from G0 -> kept;
    # G4 is 4.5 cm from G0, but 1 cm and 38° from the now kept G3 -> dropped.
    np.testing.assert_array_equal(grasp_nms(g, rotation_thresh=np.deg2rad(60)).object_ids, [0, 3])


def test_thresholds_are_strict():
    g = make_set([0.9, 0.8], [[0, 0, 0], [0.03, 0, 0]], [np.eye(3), np.eye(3)])
    assert len(grasp_nms(g, translation_thresh=0.03)) == 2  # distance == threshold does not suppress
    assert len(grasp_nms(g, translation_thresh=0.0300001)) == 1
    g = make_set([0.9, 0.8], [[0, 0, 0], [0.0, 0, 0]], [np.eye(3), rot_z(30.0)])
    assert len(grasp_nms(g, rotation_thresh=np.deg2rad(29.99))) == 2
    assert len(grasp_nms(g, rotation_thresh=np.deg2rad(30.01))) == 1


def test_no_symmetry_handling():
    # the same grasp flipped by 180° about its approach axis is a different grasp here (as in graspnetAPI)
    flip = np.diag([1.0, -1.0, -1.0])
    g = make_set([0.9, 0.8], np.zeros((2, 3)), [np.eye(3), flip])
    assert len(grasp_nms(g)) == 2


NMS_TIE_MARGIN = 1e-9
"""Metres and radians. The fast path (squared distance, trace) and the reference (norm, arccos) decide a
pair by different float operations, and the random poses themselves round by CPU (sin, cos, matmul), so
survivors are compared exactly only on inputs where no pair sits within this of a threshold (float64
rounding of these quantities is ~1e-16): there no rounding can flip a decision, on any CPU."""


def near_threshold_pairs(t: np.ndarray, r: np.ndarray, t_thresh: float, r_thresh: float) -> int:
    """Pairs whose suppression a change of :data:`NMS_TIE_MARGIN` in distance or angle could flip."""
    from scipy.spatial import cKDTree

    m = NMS_TIE_MARGIN
    i, j = cKDTree(t).query_pairs(t_thresh + m, output_type="ndarray").T  # only these can suppress
    dist = np.linalg.norm(t[i] - t[j], axis=1)
    angle = rotation_angle(r[i], r[j])
    near = (np.abs(dist - t_thresh) < m) & (angle < r_thresh + m)
    near |= (np.abs(angle - r_thresh) < m) & (dist < t_thresh + m)
    return int(near.sum())


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_matches_plain_greedy_reference(seed):
    t, r, s = clustered(1200, seed)
    assert near_threshold_pairs(t, r, NMS_TRANSLATION_THRESH, NMS_ROTATION_THRESH) == 0
    got = nms_indices(t, r, s)
    want = reference_nms(t, r, s, NMS_TRANSLATION_THRESH, NMS_ROTATION_THRESH)
    assert 50 < len(want) < 1100  # the clusters really suppress, and not everything
    np.testing.assert_array_equal(got, want)
    assert np.all(np.diff(s[got]) <= 0)


def test_matches_reference_across_small_blocks(monkeypatch):
    monkeypatch.setattr(nms_module, "NMS_MIN_BLOCK", 3)
    monkeypatch.setattr(nms_module, "NMS_MAX_BLOCK", 7)
    monkeypatch.setattr(nms_module, "NMS_PAIR_BUDGET", 50)
    t, r, s = clustered(400, seed=11, n_clusters=2)
    s[::5] = 0.5  # ties keep input order
    assert near_threshold_pairs(t, r, 0.05, np.pi / 4) == 0
    np.testing.assert_array_equal(
        nms_indices(t, r, s, 0.05, np.deg2rad(45)), reference_nms(t, r, s, 0.05, np.pi / 4)
    )


def test_output_sorted_and_subset():
    t, r, s = clustered(500, seed=5)
    g = make_set(s, t, r)
    kept = grasp_nms(g)
    assert np.all(np.diff(kept.scores) <= 0)
    assert set(kept.object_ids.tolist()) <= set(range(500))
    assert len(grasp_nms(kept)) == len(kept)  # idempotent


def test_empty_and_degenerate():
    assert len(grasp_nms(GraspSet.empty())) == 0
    t, r, s = clustered(50, seed=6)
    np.testing.assert_array_equal(nms_indices(t, r, s, translation_thresh=0.0), np.argsort(-s, kind="stable"))
    assert len(nms_indices(t, r, s, translation_thresh=10.0, rotation_thresh=4.0)) == 1  # one survivor


def test_errors():
    t, r, s = clustered(5, seed=7)
    with pytest.raises(InputError, match="expected translations"):
        nms_indices(t[:4], r, s)
    with pytest.raises(InputError, match="translation_thresh"):
        nms_indices(t, r, s, translation_thresh=-0.01)
    with pytest.raises(InputError, match="rotation_thresh"):
        nms_indices(t, r, s, rotation_thresh=np.nan)


ORACLE_SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from grasp_nms import nms_grasp
    grasps = np.load(sys.argv[1])
    np.save(sys.argv[2], nms_grasp(grasps, float(sys.argv[3]), float(sys.argv[4])))
    """
)


@pytest.mark.oracle
@pytest.mark.parametrize("seed", [0, 1])
def test_matches_graspnetapi_grasp_nms(tmp_path, seed):
    python = os.environ.get("EDGEGRASP_ORACLE_PYTHON")
    if not python:
        pytest.skip("EDGEGRASP_ORACLE_PYTHON is not set (graspnetAPI side environment)")
    t, r, s = clustered(800, seed)
    g = make_set(s, t, r)
    src, dst = tmp_path / "in.npy", tmp_path / "out.npy"
    np.save(src, g.to_array(np.float64))
    args = [
        python,
        "-c",
        ORACLE_SCRIPT,
        str(src),
        str(dst),
        str(NMS_TRANSLATION_THRESH),
        str(NMS_ROTATION_THRESH),
    ]
    subprocess.run(args, check=True, capture_output=True, timeout=120, stdin=subprocess.DEVNULL)
    oracle = np.load(dst)
    mine = grasp_nms(g).to_array(np.float64)
    assert oracle.shape == mine.shape, f"oracle kept {len(oracle)}, edgegrasp kept {len(mine)}"
    np.testing.assert_allclose(mine, oracle, atol=1e-12)
    assert sys.executable != python  # really a different interpreter
